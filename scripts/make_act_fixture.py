"""Regenerates fixtures/act_lerobot/ with LeRobot's own ACT (the parity test of crates/policy).

    .venv-lerobot/bin/python scripts/make_act_fixture.py     # lerobot==0.4.4, torch 2.13 (CPU)

A tiny ACT (state + environment state, no cameras) is built by LeRobot with seed 0 and saved as
`model.safetensors` exactly as `ACTPolicy.state_dict()` names it; `io.safetensors` holds inputs and
LeRobot's outputs: the eval-mode chunk (latent 0), and, in training mode with dropout 0, the VAE
encoder's (mu, log_sigma_x2) and the loss terms computed from a given latent noise.
"""

import os

import torch
from safetensors.torch import save_file

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "fixtures", "act_lerobot")
os.makedirs(OUT, exist_ok=True)
torch.manual_seed(0)
cfg = ACTConfig(
    input_features={
        "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(14,)),
        "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(7,)),
    },
    output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(14,))},
    dim_model=32, n_heads=4, dim_feedforward=64, n_encoder_layers=2, n_decoder_layers=2,
    n_vae_encoder_layers=2, latent_dim=8, chunk_size=6, n_action_steps=6, dropout=0.0,
)
policy = ACTPolicy(cfg)
save_file({k: v.contiguous() for k, v in policy.state_dict().items()}, os.path.join(OUT, "model.safetensors"))

g = torch.Generator().manual_seed(1)
B = 3
state = torch.randn(B, 14, generator=g)
env = torch.randn(B, 7, generator=g)
action = torch.randn(B, 6, 14, generator=g)
is_pad = torch.zeros(B, 6, dtype=torch.bool)
is_pad[1, 4:] = True
is_pad[2, 2:] = True
batch = {"observation.state": state, "observation.environment_state": env, "action": action, "action_is_pad": is_pad}

policy.eval()
with torch.no_grad():
    chunk_eval, _ = policy.model(batch)

policy.train()
eps = torch.randn(B, 8, generator=g)
torch.manual_seed(5)
orig = torch.randn_like
torch.randn_like = lambda t, *a, **k: eps.clone()  # the reparameterisation noise, made explicit
try:
    with torch.no_grad():
        chunk_train, (mu, log_sigma_x2) = policy.model(batch)
        loss, losses = policy.forward(batch)
finally:
    torch.randn_like = orig

save_file(
    {k: v.contiguous() for k, v in {
        "state": state, "env_state": env, "action": action, "action_is_pad": is_pad.to(torch.uint8),
        "eps": eps, "chunk_eval": chunk_eval, "chunk_train": chunk_train, "mu": mu,
        "log_sigma_x2": log_sigma_x2, "loss": loss.reshape(1),
        "l1_loss": torch.tensor([losses["l1_loss"]]), "kld_loss": torch.tensor([losses["kld_loss"]]),
    }.items()},
    os.path.join(OUT, "io.safetensors"),
)
print({k: v for k, v in losses.items()}, float(loss))
