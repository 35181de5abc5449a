//! Batched N-sample prediction for labelling: every frame of a recorded episode, N latents from
//! the CVAE prior z ~ N(0, I), all decoded in batches of frames × samples (the official code
//! queries one frame at a time). Samples stay in the policy's normalised action units.

use demospeedup_core::ChunkSamples;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::Tensor;

use crate::act::Act;
use crate::diffusion::vision::Crop;
use crate::diffusion::Diffusion;
use crate::error::PolicyError;
use crate::model::Model;
use crate::train::{normals, TrainingData};

/// The latent generator of (episode, frame): a frame's latents do not depend on how frames are
/// batched (its samples then agree across batchings to float rounding: on some CPUs libtorch's
/// GEMM kernels round differently by batch size).
fn frame_rng(seed: u64, episode: usize, t: usize) -> ChaCha8Rng {
    let mut r =
        ChaCha8Rng::seed_from_u64(seed ^ (episode as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    r.set_stream(t as u64);
    r
}

/// `[T, N, K, A]` samples for episode `e` of `data`, decoding `frames_per_batch` frames × `n`
/// samples per forward pass, in the model's precision ([`Act::kind`]: f32, or bf16 for a proxy
/// cast with `VarStore::bfloat16`); the samples are returned as f32 either way.
pub fn sample_episode(
    act: &Act,
    data: &TrainingData,
    e: usize,
    n: usize,
    frames_per_batch: usize,
    seed: u64,
) -> Result<ChunkSamples, PolicyError> {
    let (k, a, l) = (
        act.config().chunk_size,
        act.spec().action_dim,
        act.config().latent_dim,
    );
    let kind = act.kind();
    let _g = tch::no_grad_guard();
    in_batches(
        data,
        e,
        n,
        frames_per_batch,
        (k, a),
        |frames, mut window| {
            let o = window.pop().expect("the current step");
            let cast = |x: Option<&Tensor>| x.map(|x| x.to_kind(kind));
            // The observation tokens (backbone included) once per frame, shared by its N latents.
            let tokens = act.observe(
                &o.state.to_kind(kind),
                cast(o.env_state.as_ref()).as_ref(),
                cast(o.images.as_ref()).as_ref(),
            );
            let z: Vec<Tensor> = frames
                .map(|t| normals(&mut frame_rng(seed, e, t), n, l))
                .collect();
            act.decode_observed(&tokens, &Tensor::cat(&z, 0).to_kind(kind), false)
                .to_kind(tch::Kind::Float)
        },
    )
}

/// The sampling loop every family shares: episode `e`'s frames `frames_per_batch` at a time,
/// `chunks(frames, observation window)` giving `[frames × n, K, A]` chunks (frame-major),
/// gathered on the host as `[T, N, K, A]`. The window is the data's history steps, oldest
/// first, then the frames' own observations ([`TrainingData::observation_window`]).
fn in_batches(
    data: &TrainingData,
    e: usize,
    n: usize,
    frames_per_batch: usize,
    (k, a): (usize, usize),
    mut chunks: impl FnMut(std::ops::Range<usize>, Vec<crate::train::Obs>) -> Tensor,
) -> Result<ChunkSamples, PolicyError> {
    if n == 0 || frames_per_batch == 0 {
        return Err(PolicyError::Input(format!(
            "samples per frame and frames per batch must be ≥ 1, found {n} and {frames_per_batch}"
        )));
    }
    let len = data.episode_len(e);
    let mut out = Vec::with_capacity(len * n * k * a);
    let mut t0 = 0;
    while t0 < len {
        let t1 = (t0 + frames_per_batch).min(len);
        let chunk = chunks(t0..t1, data.observation_window(e, t0..t1));
        debug_assert_eq!(chunk.size()[0], ((t1 - t0) * n) as i64);
        out.extend(Vec::<f32>::try_from(
            chunk.flatten(0, -1).to_device(tch::Device::Cpu),
        )?);
        t0 = t1;
    }
    Ok(ChunkSamples::new(out, len, n, k, a)?)
}

/// The noise generator of sample `s` of frame `t` of episode `e` (Diffusion Policy: the initial
/// noise and, for DDPM, every step's): a sample's noise does not depend on batching (its values
/// agree across batchings to float rounding: libtorch picks convolution kernels by batch size).
fn sample_rng(seed: u64, episode: usize, t: usize, s: usize) -> ChaCha8Rng {
    let mut r = frame_rng(seed, episode, t);
    r.set_stream(((t as u64) << 20) | s as u64);
    r
}

/// `[T, N, K, A]` samples of a Diffusion Policy for episode `e` (K = [`DiffusionConfig::chunk`],
/// from each frame on): each frame's observation condition (its `n_obs_steps` window from
/// `data`, which must hold that history; cameras encoded once, centre-cropped) repeated for its
/// N samples, `frames_per_batch` frames per sampling run.
///
/// [`DiffusionConfig::chunk`]: crate::diffusion::DiffusionConfig::chunk
pub fn sample_diffusion_episode(
    dp: &Diffusion,
    data: &TrainingData,
    e: usize,
    n: usize,
    frames_per_batch: usize,
    seed: u64,
) -> Result<ChunkSamples, PolicyError> {
    let (k, a) = (dp.config().chunk(), dp.action_dim());
    let horizon = dp.config().horizon;
    if data.history() != dp.config().history() {
        return Err(PolicyError::Input(format!(
            "the policy sees {} observation steps, the labelling data holds {} (TrainingData::with_history)",
            dp.config().n_obs_steps,
            data.history() + 1
        )));
    }
    in_batches(data, e, n, frames_per_batch, (k, a), |frames, steps| {
        let steps: Vec<&crate::train::Obs> = steps.iter().collect();
        let cond = tch::no_grad(|| dp.condition_window(&steps, Crop::Centre))
            .repeat_interleave_self_int(n as i64, 0, None);
        let mut rngs: Vec<ChaCha8Rng> = frames
            .flat_map(|t| (0..n).map(move |s| sample_rng(seed, e, t, s)))
            .collect();
        // Each row draws its K·A normals from its own stream, call after call.
        let mut noise = |shape: &[i64]| {
            let rows: Vec<Tensor> = rngs
                .iter_mut()
                .map(|r| normals(r, horizon, a).unsqueeze(0))
                .collect();
            Tensor::cat(&rows, 0).view(shape)
        };
        dp.sample(&cond, &mut noise)
    })
}

/// [`sample_episode`] for any family.
pub fn sample_model_episode(
    model: &Model,
    data: &TrainingData,
    e: usize,
    n: usize,
    frames_per_batch: usize,
    seed: u64,
) -> Result<ChunkSamples, PolicyError> {
    match model {
        Model::Act(act) => sample_episode(act, data, e, n, frames_per_batch, seed),
        Model::Diffusion(dp) => sample_diffusion_episode(dp, data, e, n, frames_per_batch, seed),
    }
}
