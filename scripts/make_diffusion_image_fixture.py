"""Regenerates fixtures/diffusion_lerobot_image/ with LeRobot's own Diffusion Policy on cameras
(the image parity test of crates/policy/tests/diffusion.rs).

    .venv-lerobot/bin/python scripts/make_diffusion_image_fixture.py     # lerobot==0.4.4

A tiny DiffusionPolicy: state 14, two 52×75 cameras (`top`, `left`) through LeRobot's one shared
`DiffusionRgbEncoder` (ResNet18 from scratch with GroupNorm, a 45×70 crop — centred in eval
mode, 2.5 columns each side, which Python's round takes to 2 —, a spatial soft-argmax over 4
keypoints, Linear → ReLU), the environment state 7, action 14, horizon 8, U-Net 16/32. ResNet18
is 45 MB, so its tensors are overwritten with hashed values the Rust test recomputes
(`fixture_hash.py`); every other tensor is in `rest.safetensors`, every name and shape in
`names.json`. `io.safetensors`: inputs (images already normalised, as the model sees them) and
LeRobot's outputs in eval mode — the encoder's features, the global condition, `unet(x, t, cond)`,
the loss with the noise and timesteps fixed, a full 10-step DDIM generation.
"""

import json
import os

import torch
from safetensors.torch import save_file

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

from fixture_hash import hash_backbone

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "fixtures", "diffusion_lerobot_image")
os.makedirs(OUT, exist_ok=True)
B, K, A, S, E, H, W = 2, 8, 14, 14, 7, 52, 75
CAMERAS = ["observation.images.top", "observation.images.left"]

torch.manual_seed(0)
cfg = DiffusionConfig(
    input_features={
        "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(S,)),
        **{c: PolicyFeature(type=FeatureType.VISUAL, shape=(3, H, W)) for c in CAMERAS},
        "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(E,)),
    },
    output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(A,))},
    n_obs_steps=1, horizon=K, n_action_steps=K, drop_n_last_frames=0,
    crop_shape=(45, 70), crop_is_random=True, spatial_softmax_num_keypoints=4,
    down_dims=(16, 32), kernel_size=5, n_groups=8, diffusion_step_embed_dim=16,
    use_film_scale_modulation=True, noise_scheduler_type="DDIM", num_train_timesteps=100,
    num_inference_steps=10, clip_sample=True, clip_sample_range=1.0, do_mask_loss_for_padding=False,
)
policy = DiffusionPolicy(cfg)
hash_backbone(policy.diffusion.rgb_encoder.backbone)
policy.eval()

PREFIX = "diffusion.rgb_encoder.backbone."
sd = policy.state_dict()
with open(os.path.join(OUT, "names.json"), "w") as f:
    json.dump({k: list(v.shape) for k, v in sorted(sd.items())}, f, indent=0)
save_file(
    {k: v.contiguous() for k, v in sd.items() if not k.startswith(PREFIX)},
    os.path.join(OUT, "rest.safetensors"),
)

g = torch.Generator().manual_seed(1)
state = torch.randn(B, S, generator=g)
env = torch.randn(B, E, generator=g)
images = torch.randn(B, len(CAMERAS), 3, H, W, generator=g)
action = torch.randn(B, K, A, generator=g).clamp(-1, 1)
batch = {
    "observation.state": state.unsqueeze(1),
    "observation.environment_state": env.unsqueeze(1),
    **{c: images[:, i].unsqueeze(1) for i, c in enumerate(CAMERAS)},
    "action": action,
    "action_is_pad": torch.zeros(B, K, dtype=torch.bool),
}

with torch.no_grad():
    features = policy.diffusion.rgb_encoder(images.flatten(0, 1))
    stacked = dict(batch, **{"observation.images": torch.stack([batch[c] for c in CAMERAS], dim=-4)})
    cond = policy.diffusion._prepare_global_conditioning(stacked)
    unet_x = torch.randn(B, K, A, generator=g)
    unet_t = torch.tensor([5, 71])
    unet_out = policy.diffusion.unet(unet_x, unet_t, global_cond=cond)

    loss_eps = torch.randn(B, K, A, generator=g)
    loss_t = torch.tensor([12, 88])
    real_randn, real_randint = torch.randn, torch.randint
    torch.randn = lambda *a, **k: loss_eps.clone()
    torch.randint = lambda *a, **k: loss_t.clone()
    try:
        loss, _ = policy.forward(batch)
    finally:
        torch.randn, torch.randint = real_randn, real_randint

    ddim_xT = torch.randn(B, K, A, generator=g)
    ddim_out = policy.diffusion.conditional_sample(B, global_cond=cond, noise=ddim_xT)

save_file(
    {k: v.contiguous() for k, v in {
        "state": state, "env_state": env, "images": images, "action": action,
        "features": features, "cond": cond, "unet_x": unet_x, "unet_t": unet_t, "unet_out": unet_out,
        "loss_eps": loss_eps, "loss_t": loss_t, "loss": loss.reshape(1),
        "ddim_xT": ddim_xT, "ddim_out": ddim_out,
    }.items()},
    os.path.join(OUT, "io.safetensors"),
)
print("wrote", OUT, len(sd), "tensors; features", tuple(features.shape), "cond", tuple(cond.shape))
