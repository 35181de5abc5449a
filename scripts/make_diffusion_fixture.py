"""Regenerates fixtures/diffusion_lerobot/ with LeRobot's own Diffusion Policy (the parity test
crates/policy/tests/diffusion.rs).

    .venv-lerobot/bin/python scripts/make_diffusion_fixture.py     # lerobot==0.4.4 (its diffusers)

A tiny DiffusionPolicy (state 14 + environment state 7, action 14, n_obs_steps 1, horizon 8,
down_dims 16/32) is built by LeRobot with seed 0 and saved as `model.safetensors` exactly as
`DiffusionPolicy.state_dict()` names it. `io.safetensors` holds inputs and LeRobot's outputs:
- `unet_x`, `unet_t`, `unet_out`: `unet(x, t, global_cond)` with one timestep per row (0, 37, 99);
- `loss_eps`, `loss_t`, `loss_unmasked`, `loss_masked`: `DiffusionPolicy.forward` on `action`
  with the noise and timesteps fixed (torch.randn / torch.randint replaced), without and with
  LeRobot's padding mask (its masked mean divides by every element);
- `ddim_xT`, `ddim_out`: a full DDIM generation (10 steps, LeRobot's `conditional_sample`);
- `ddpm_xT`, `ddpm_noise`, `ddpm_out`: a full DDPM generation (100 steps) whose per-step noise
  is recorded (diffusers' `randn_tensor` replaced by the recorded draws, in order);
- `alphas_cumprod`: the scheduler's ᾱ (float32, as diffusers keeps it).
"""

import os

import torch
from safetensors.torch import save_file

import diffusers.schedulers.scheduling_ddpm as ddpm_module
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "fixtures", "diffusion_lerobot")
os.makedirs(OUT, exist_ok=True)
B, K, A, S, E = 3, 8, 14, 14, 7


def config(scheduler, steps, mask):
    return DiffusionConfig(
        input_features={
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(S,)),
            "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(E,)),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(A,))},
        n_obs_steps=1, horizon=K, n_action_steps=K, drop_n_last_frames=0,
        down_dims=(16, 32), kernel_size=5, n_groups=8, diffusion_step_embed_dim=16,
        use_film_scale_modulation=True, noise_scheduler_type=scheduler, num_train_timesteps=100,
        num_inference_steps=steps, clip_sample=True, clip_sample_range=1.0,
        do_mask_loss_for_padding=mask,
    )


torch.manual_seed(0)
policy = DiffusionPolicy(config("DDIM", 10, False))
weights = {k: v.contiguous() for k, v in policy.state_dict().items()}
save_file(weights, os.path.join(OUT, "model.safetensors"))
policy.eval()


def same_weights(cfg):
    p = DiffusionPolicy(cfg)
    p.load_state_dict(weights)
    p.eval()
    return p


g = torch.Generator().manual_seed(1)
state = torch.randn(B, S, generator=g)
env = torch.randn(B, E, generator=g)
action = torch.randn(B, K, A, generator=g).clamp(-1, 1)
is_pad = torch.zeros(B, K, dtype=torch.bool)
is_pad[1, 5:] = True
is_pad[2, 2:] = True
batch = {
    "observation.state": state.unsqueeze(1),
    "observation.environment_state": env.unsqueeze(1),
    "action": action,
    "action_is_pad": is_pad,
}

with torch.no_grad():
    cond = policy.diffusion._prepare_global_conditioning(batch)
    unet_x = torch.randn(B, K, A, generator=g)
    unet_t = torch.tensor([0, 37, 99])
    unet_out = policy.diffusion.unet(unet_x, unet_t, global_cond=cond)

    loss_eps = torch.randn(B, K, A, generator=g)
    loss_t = torch.tensor([3, 50, 96])
    real_randn, real_randint = torch.randn, torch.randint
    torch.randn = lambda *a, **k: loss_eps.clone()
    torch.randint = lambda *a, **k: loss_t.clone()
    try:
        loss_unmasked, _ = policy.forward(batch)
        loss_masked, _ = same_weights(config("DDIM", 10, True)).forward(batch)
    finally:
        torch.randn, torch.randint = real_randn, real_randint

    ddim_xT = torch.randn(B, K, A, generator=g)
    ddim_out = policy.diffusion.conditional_sample(B, global_cond=cond, noise=ddim_xT)

    ddpm = same_weights(config("DDPM", None, False))
    ddpm_xT = torch.randn(B, K, A, generator=g)
    ddpm_noise = torch.randn(100, B, K, A, generator=g)
    draws = iter(ddpm_noise)
    real = ddpm_module.randn_tensor
    ddpm_module.randn_tensor = lambda *a, **k: next(draws).clone()
    try:
        ddpm_out = ddpm.diffusion.conditional_sample(B, global_cond=cond, noise=ddpm_xT)
    finally:
        ddpm_module.randn_tensor = real
    # diffusers draws no noise at t = 0: 99 of the 100 recorded draws were used.
    assert sum(1 for _ in draws) == 1

save_file(
    {k: v.contiguous() for k, v in {
        "state": state, "env_state": env, "action": action, "action_is_pad": is_pad.to(torch.uint8),
        "unet_x": unet_x, "unet_t": unet_t, "unet_out": unet_out,
        "loss_eps": loss_eps, "loss_t": loss_t,
        "loss_unmasked": loss_unmasked.reshape(1), "loss_masked": loss_masked.reshape(1),
        "ddim_xT": ddim_xT, "ddim_out": ddim_out,
        "ddpm_xT": ddpm_xT, "ddpm_noise": ddpm_noise, "ddpm_out": ddpm_out,
        "alphas_cumprod": policy.diffusion.noise_scheduler.alphas_cumprod.to(torch.float32),
    }.items()},
    os.path.join(OUT, "io.safetensors"),
)
print("wrote", OUT, {k: tuple(v.shape) for k, v in weights.items()} if os.environ.get("VERBOSE") else len(weights), "tensors")
