"""Training steps/s of LeRobot's Diffusion Policy in PyTorch, for comparison with ours (not a test).

    .venv-lerobot/bin/python scripts/bench_dp_torch.py [--preset cpu|paper] [--batch 32] [--steps 30]
    cargo run --release -p demospeedup-policy --example bench_train -- --policy diffusion --preset cpu --batch 32 --steps 30

Same network (LeRobot's DiffusionPolicy with our preset's widths: state 14, env state 7, action 14,
horizon 48, kernel 5, 8 groups, step embedding 128, FiLM scale), same loss (ε-MSE at a random
timestep of 100, padding mask on), AdamW (lr 1e-4, betas 0.95/0.999, weight decay 1e-6) with
LeRobot's cosine schedule (500 warm-up steps), grad-norm clip 10, and, as our trainer does, a
Chi-style EMA of the weights after every step (LeRobot itself keeps none), random normalised
data, all CPU threads. Reports the median of 3 timed rounds after 3 warm-up steps.
"""

import argparse
import os
import statistics
import time

import torch
from diffusers.optimization import get_cosine_schedule_with_warmup

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

PRESETS = {"cpu": (64, 128, 256), "paper": (512, 1024, 2048)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="cpu", choices=PRESETS)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--no-ema", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    torch.manual_seed(0)
    b, k = a.batch, 48
    cfg = DiffusionConfig(
        input_features={
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(14,)),
            "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(7,)),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(14,))},
        n_obs_steps=1, horizon=k, n_action_steps=k, drop_n_last_frames=0,
        down_dims=PRESETS[a.preset], kernel_size=5, n_groups=8, diffusion_step_embed_dim=128,
        use_film_scale_modulation=True, num_train_timesteps=100, do_mask_loss_for_padding=True,
    )
    policy = DiffusionPolicy(cfg)
    policy.train()
    params = [p for p in policy.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=1e-4, betas=(0.95, 0.999), weight_decay=1e-6)
    sched = get_cosine_schedule_with_warmup(opt, 500, 100_000)
    ema = [p.detach().clone() for p in params]
    updates = 0
    batch = {
        "observation.state": torch.randn(b, 1, 14),
        "observation.environment_state": torch.randn(b, 1, 7),
        "action": torch.randn(b, k, 14).clamp(-1, 1),
        "action_is_pad": torch.zeros(b, k, dtype=torch.bool),
    }

    def step():
        nonlocal updates
        loss, _ = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 10.0)
        opt.step()
        sched.step()
        if not a.no_ema:
            d = 0.0 if updates < 2 else min(1 - updates ** -0.75, 0.9999)
            with torch.no_grad():
                torch._foreach_mul_(ema, d)
                torch._foreach_add_(ema, [p.detach() for p in params], alpha=1 - d)
        updates += 1

    for _ in range(3):
        step()
    rates = []
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(a.steps):
            step()
        rates.append(a.steps / (time.perf_counter() - t))
    n = sum(p.numel() for p in params)
    print(f"pytorch {torch.__version__} ({torch.get_num_threads()} threads) DiffusionPolicy {a.preset}"
          f"{' no EMA' if a.no_ema else ''}: {n} parameters, batch {b}: "
          f"{statistics.median(rates):.2f} steps/s (rounds {', '.join(f'{r:.2f}' for r in rates)})")


if __name__ == "__main__":
    main()
