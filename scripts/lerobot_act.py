"""Our trained ACT run as LeRobot 0.4.4's `ACTPolicy` (for the comparison scripts, not a test).

Our checkpoints use LeRobot's parameter names, so `model.safetensors` loads with `strict=True`;
the config is rebuilt from `policy.json` and the normalisation from `normalization.json`
(`scale` is the standard deviation LeRobot's MEAN_STD normaliser divides by).
"""

import json
import os

import torch
from safetensors.torch import load_file

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy


def build_act(run, checkpoint="best", **overrides):
    """-> (ACTPolicy in eval mode, its ACTConfig, our normalization.json as a dict)."""
    pf = json.load(open(os.path.join(run, "policy.json")))
    c, s = pf["config"], pf["spec"]
    inputs = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(s["state_dim"],))}
    if s["env_state_dim"]:
        inputs["observation.environment_state"] = PolicyFeature(type=FeatureType.ENV, shape=(s["env_state_dim"],))
    if s["n_cameras"]:
        if s["n_cameras"] != 1:
            raise SystemExit(f"{run}/policy.json: spec.n_cameras: expected 0 or 1 (the `top` camera), got {s['n_cameras']}")
        inputs["observation.images.top"] = PolicyFeature(type=FeatureType.VISUAL, shape=(3, s["image_height"], s["image_width"]))
    settings = dict(
        input_features=inputs,
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(s["action_dim"],))},
        chunk_size=c["chunk_size"], n_action_steps=c["chunk_size"], dim_model=c["dim_model"], n_heads=c["n_heads"],
        dim_feedforward=c["dim_feedforward"], n_encoder_layers=c["n_encoder_layers"],
        n_decoder_layers=c["n_decoder_layers"], n_vae_encoder_layers=c["n_vae_encoder_layers"],
        latent_dim=c["latent_dim"], dropout=c["dropout"], kl_weight=c["kl_weight"],
        pretrained_backbone_weights=None, device="cpu",
    )
    cfg = ACTConfig(**{**settings, **overrides})
    policy = ACTPolicy(cfg)
    policy.load_state_dict(load_file(os.path.join(run, f"checkpoints/{checkpoint}/model.safetensors")), strict=True)
    policy.eval()
    norm = json.load(open(os.path.join(run, "normalization.json")))
    return policy, cfg, norm


def dataset_stats(cfg, norm):
    """Our normalisation as LeRobot's `dataset_stats` (mean/std per feature)."""
    t = lambda v: torch.tensor(v, dtype=torch.float32)  # noqa: E731
    stats = {
        "observation.state": {"mean": t(norm["state"]["mean"]), "std": t(norm["state"]["scale"])},
        "action": {"mean": t(norm["action"]["mean"]), "std": t(norm["action"]["scale"])},
    }
    if norm.get("env_state"):
        stats["observation.environment_state"] = {"mean": t(norm["env_state"]["mean"]), "std": t(norm["env_state"]["scale"])}
    if norm.get("images"):
        # The per-channel statistics the run's images are normalised with (ImageNet's).
        img = norm["images"]
        stats["observation.images.top"] = {"mean": t(img["mean"]).view(3, 1, 1), "std": t(img["std"]).view(3, 1, 1)}
    return stats
