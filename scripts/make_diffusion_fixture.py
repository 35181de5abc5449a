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

It also writes fixtures/diffusion_lerobot_obs2/, the same network with `n_obs_steps` 2 (its
condition sees two steps, its window of 8 actions starts one step back): `state`/`env_state`
`[B, 2, ·]`, `cond` (`_prepare_global_conditioning`), `unet_out`, the masked loss (padding
before frame 0 included) and a DDIM generation, whole (`ddim_out`) and as `generate_actions`
keeps it (`ddim_actions`, from the current step on).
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


def config(scheduler, steps, mask, n_obs=1):
    return DiffusionConfig(
        input_features={
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(S,)),
            "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(E,)),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(A,))},
        n_obs_steps=n_obs, horizon=K, n_action_steps=K - n_obs + 1, drop_n_last_frames=0,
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


def fixed_noise_loss(p, batch, eps, t):
    """`p.forward(batch)`'s loss with its noise and timesteps (torch.randn / torch.randint)
    replaced by `eps` and `t`."""
    real_randn, real_randint = torch.randn, torch.randint
    torch.randn = lambda *a, **k: eps.clone()
    torch.randint = lambda *a, **k: t.clone()
    try:
        loss, _ = p.forward(batch)
    finally:
        torch.randn, torch.randint = real_randn, real_randint
    return loss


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
    loss_unmasked = fixed_noise_loss(policy, batch, loss_eps, loss_t)
    loss_masked = fixed_noise_loss(same_weights(config("DDIM", 10, True)), batch, loss_eps, loss_t)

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


# n_obs_steps 2, its own weights and inputs.
OUT2 = OUT + "_obs2"
os.makedirs(OUT2, exist_ok=True)
torch.manual_seed(2)
policy2 = DiffusionPolicy(config("DDIM", 10, True, n_obs=2))
weights2 = {k: v.contiguous() for k, v in policy2.state_dict().items()}
save_file(weights2, os.path.join(OUT2, "model.safetensors"))
policy2.eval()
g = torch.Generator().manual_seed(3)
state2 = torch.randn(B, 2, S, generator=g)
env2 = torch.randn(B, 2, E, generator=g)
action2 = torch.randn(B, K, A, generator=g).clamp(-1, 1)
pad2 = torch.zeros(B, K, dtype=torch.bool)
pad2[0, 0] = True  # a first frame: the step before it is padding
pad2[2, 6:] = True
batch2 = {
    "observation.state": state2,
    "observation.environment_state": env2,
    "action": action2,
    "action_is_pad": pad2,
}
with torch.no_grad():
    cond2 = policy2.diffusion._prepare_global_conditioning(batch2)
    unet_x2 = torch.randn(B, K, A, generator=g)
    unet_out2 = policy2.diffusion.unet(unet_x2, unet_t, global_cond=cond2)
    loss_eps2 = torch.randn(B, K, A, generator=g)
    loss_masked2 = fixed_noise_loss(policy2, batch2, loss_eps2, loss_t)
    ddim_xT2 = torch.randn(B, K, A, generator=g)
    ddim_out2 = policy2.diffusion.conditional_sample(B, global_cond=cond2, noise=ddim_xT2)
    ddim_actions2 = policy2.diffusion.generate_actions(batch2, noise=ddim_xT2)
save_file(
    {k: v.contiguous() for k, v in {
        "state": state2, "env_state": env2, "action": action2, "action_is_pad": pad2.to(torch.uint8),
        "cond": cond2, "unet_x": unet_x2, "unet_t": unet_t, "unet_out": unet_out2,
        "loss_eps": loss_eps2, "loss_t": loss_t, "loss_masked": loss_masked2.reshape(1),
        "ddim_xT": ddim_xT2, "ddim_out": ddim_out2, "ddim_actions": ddim_actions2,
    }.items()},
    os.path.join(OUT2, "io.safetensors"),
)
print("wrote", OUT2, len(weights2), "tensors")
