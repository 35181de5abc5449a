//! Batched N-sample prediction for labelling: every frame of a recorded episode, N latents from
//! the CVAE prior z ~ N(0, I), all decoded in batches of frames × samples (the official code
//! queries one frame at a time). Samples stay in the policy's normalised action units.

use demospeedup_core::ChunkSamples;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::Tensor;

use crate::act::Act;
use crate::error::PolicyError;
use crate::train::{normals, TrainingData};

/// The latent generator of (episode, frame): a frame's samples do not depend on how frames are
/// batched.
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
    if n == 0 || frames_per_batch == 0 {
        return Err(PolicyError::Input(format!(
            "samples per frame and frames per batch must be ≥ 1, found {n} and {frames_per_batch}"
        )));
    }
    let len = data.episode_len(e);
    let (k, a, l) = (
        act.config().chunk_size,
        act.spec().action_dim,
        act.config().latent_dim,
    );
    let mut out = Vec::with_capacity(len * n * k * a);
    let _g = tch::no_grad_guard();
    let mut t0 = 0;
    while t0 < len {
        let t1 = (t0 + frames_per_batch).min(len);
        let f = (t1 - t0) as i64;
        let o = data.observations(e, t0..t1);
        let kind = act.kind();
        let cast = |x: Option<&Tensor>| x.map(|x| x.to_kind(kind));
        // The observation tokens (backbone included) once per frame, shared by its N latents.
        let tokens = act.observe(
            &o.state.to_kind(kind),
            cast(o.env_state.as_ref()).as_ref(),
            cast(o.images.as_ref()).as_ref(),
        );
        let z: Vec<Tensor> = (t0..t1)
            .map(|t| normals(&mut frame_rng(seed, e, t), n, l))
            .collect();
        let chunk = act
            .decode_observed(&tokens, &Tensor::cat(&z, 0).to_kind(kind), false)
            .to_kind(tch::Kind::Float);
        debug_assert_eq!(chunk.size()[0], f * n as i64);
        out.extend(Vec::<f32>::try_from(chunk.flatten(0, -1))?);
        t0 = t1;
    }
    Ok(ChunkSamples::new(out, len, n, k, a)?)
}
