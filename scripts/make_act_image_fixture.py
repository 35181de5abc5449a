"""Regenerates fixtures/act_lerobot_image/ with LeRobot's own ACT on a camera input (the image
parity test of crates/policy).

    .venv-lerobot/bin/python scripts/make_act_image_fixture.py     # lerobot==0.4.4

A tiny ACT with one 64×96 camera (ResNet18 backbone from scratch, FrozenBatchNorm2d) and a robot
state. ResNet18 alone is 45 MB, too much to commit, so its 100 tensors are overwritten with values
from an integer hash that the Rust test recomputes exactly (`fixture_hash.py`); every other tensor
is saved in `rest.safetensors`, the full state-dict names and shapes in `names.json`, and inputs
with LeRobot's outputs in `io.safetensors` (eval chunk with latent 0; in training mode with dropout
0, the CVAE posterior, the chunk and the loss terms from a given latent noise).
"""

import json
import os

import torch
from safetensors.torch import save_file

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy

from fixture_hash import hash_backbone

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "fixtures", "act_lerobot_image")
os.makedirs(OUT, exist_ok=True)
H, W, K, LATENT = 64, 96, 5, 8


torch.manual_seed(0)
cfg = ACTConfig(
    input_features={
        "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(14,)),
        "observation.images.top": PolicyFeature(type=FeatureType.VISUAL, shape=(3, H, W)),
    },
    output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(14,))},
    dim_model=32, n_heads=4, dim_feedforward=64, n_encoder_layers=1, n_decoder_layers=1,
    n_vae_encoder_layers=1, latent_dim=LATENT, chunk_size=K, n_action_steps=K, dropout=0.0,
    pretrained_backbone_weights=None,
)
policy = ACTPolicy(cfg)
hash_backbone(policy.model.backbone)

sd = policy.state_dict()
with open(os.path.join(OUT, "names.json"), "w") as f:
    json.dump({k: list(v.shape) for k, v in sorted(sd.items())}, f, indent=0)
save_file(
    {k: v.contiguous() for k, v in sd.items() if not k.startswith("model.backbone.")},
    os.path.join(OUT, "rest.safetensors"),
)

g = torch.Generator().manual_seed(1)
B = 2
state = torch.randn(B, 14, generator=g)
image = torch.randn(B, 3, H, W, generator=g)  # already normalised, as LeRobot's model sees it
action = torch.randn(B, K, 14, generator=g)
is_pad = torch.zeros(B, K, dtype=torch.bool)
is_pad[1, 3:] = True
batch = {"observation.state": state, "observation.images.top": image, "action": action,
         "action_is_pad": is_pad}

policy.eval()
with torch.no_grad():
    chunk_eval, _ = policy.model({**batch, "observation.images": [image]})

policy.train()
eps = torch.randn(B, LATENT, generator=g)
orig = torch.randn_like
torch.randn_like = lambda t, *a, **k: eps.clone()  # the reparameterisation noise, made explicit
try:
    with torch.no_grad():
        chunk_train, (mu, log_sigma_x2) = policy.model({**batch, "observation.images": [image]})
        loss, losses = policy.forward(dict(batch))
finally:
    torch.randn_like = orig

save_file(
    {k: v.contiguous() for k, v in {
        "state": state, "image": image.unsqueeze(1), "action": action,
        "action_is_pad": is_pad.to(torch.uint8), "eps": eps, "chunk_eval": chunk_eval,
        "chunk_train": chunk_train, "mu": mu, "log_sigma_x2": log_sigma_x2, "loss": loss.reshape(1),
        "l1_loss": torch.tensor([losses["l1_loss"]]), "kld_loss": torch.tensor([losses["kld_loss"]]),
    }.items()},
    os.path.join(OUT, "io.safetensors"),
)
print({k: v for k, v in losses.items()}, float(loss), float(chunk_eval.abs().mean()))
