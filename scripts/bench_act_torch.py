"""Training steps/s of LeRobot's ACT in PyTorch, for comparison with ours (not a test).

    .venv-lerobot/bin/python scripts/bench_act_torch.py [--preset cpu|paper] [--batch 32] [--steps 30] [--image 96x128]
    cargo run --release -p demospeedup-policy --example bench_train -- --preset cpu --batch 32 --steps 30 [--image 96x128]

Same network (LeRobot's ACTPolicy with our preset's sizes: state 14, env state 7, action 14,
K 50), same loss (L1 + 10·KL), AdamW (lr 1e-4, weight decay 1e-4), grad-norm clip 10, dropout 0.1,
random normalised data, all CPU threads. With `--image HxW`, one `top` camera of that size through
ResNet18 (from scratch, FrozenBatchNorm2d) and no environment state. Reports the median of 3 timed rounds after 3 warm-up steps.
"""

import argparse
import os
import statistics
import time

import torch

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy

PRESETS = {
    "cpu": dict(dim_model=128, n_heads=8, dim_feedforward=512, n_encoder_layers=4, n_decoder_layers=1, n_vae_encoder_layers=1),
    "paper": dict(dim_model=512, n_heads=8, dim_feedforward=3200, n_encoder_layers=4, n_decoder_layers=7, n_vae_encoder_layers=4),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="cpu", choices=PRESETS)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--image", default=None, help="HxW: train on one camera of this size")
    a = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    torch.manual_seed(0)
    b = a.batch
    features = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(14,))}
    batch = {"observation.state": torch.randn(b, 14)}
    if a.image:
        h, w = (int(v) for v in a.image.split("x"))
        features["observation.images.top"] = PolicyFeature(type=FeatureType.VISUAL, shape=(3, h, w))
        batch["observation.images.top"] = torch.randn(b, 3, h, w)
    else:
        features["observation.environment_state"] = PolicyFeature(type=FeatureType.ENV, shape=(7,))
        batch["observation.environment_state"] = torch.randn(b, 7)
    batch["action"] = torch.randn(b, 50, 14)
    batch["action_is_pad"] = torch.zeros(b, 50, dtype=torch.bool)
    cfg = ACTConfig(
        input_features=features,
        pretrained_backbone_weights=None,
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(14,))},
        chunk_size=50, n_action_steps=50, latent_dim=32, dropout=0.1, kl_weight=10.0, **PRESETS[a.preset],
    )
    policy = ACTPolicy(cfg)
    policy.train()
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-4, weight_decay=1e-4)

    def step():
        loss, _ = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
        opt.step()

    for _ in range(3):
        step()
    rates = []
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(a.steps):
            step()
        rates.append(a.steps / (time.perf_counter() - t))
    n = sum(p.numel() for p in policy.parameters())
    print(f"pytorch {torch.__version__} ({torch.get_num_threads()} threads) ACT {a.preset}{' image ' + a.image if a.image else ''}: {n} parameters, batch {b}: "
          f"{statistics.median(rates):.2f} steps/s (rounds {', '.join(f'{r:.2f}' for r in rates)})")


if __name__ == "__main__":
    main()
