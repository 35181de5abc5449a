"""LeRobot 0.4.4's own DiffusionPolicy holding one of our state-only Diffusion Policy runs (the
network settings from `RUN/policy.json`, the weights from `RUN/checkpoints/last/model.safetensors`
by LeRobot's names, loaded strictly), for the scripts that check our DP against LeRobot's."""

import json
import os

from safetensors.torch import load_file

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy


def load(run, sampler="ddim"):
    """(policy in eval mode, the run's policy.json); `sampler` `ddpm` (all training steps) or
    `ddim` (the run's steps)."""
    pf = json.load(open(os.path.join(run, "policy.json")))
    if pf["policy"] != "diffusion" or pf["spec"]["n_cameras"]:
        raise SystemExit(f"{run}: expected a state-only Diffusion Policy")
    c, spec = pf["config"], pf["spec"]
    inputs = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(spec["state_dim"],))}
    if spec["env_state_dim"]:
        inputs["observation.environment_state"] = PolicyFeature(
            type=FeatureType.ENV, shape=(spec["env_state_dim"],))
    steps = c["num_train_timesteps"] if sampler == "ddpm" else c["sampler"].get("steps", 10)
    cfg = DiffusionConfig(
        input_features=inputs,
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(spec["action_dim"],))},
        n_obs_steps=1, horizon=c["horizon"], n_action_steps=c["horizon"], drop_n_last_frames=0,
        down_dims=tuple(c["down_dims"]), kernel_size=c["kernel_size"], n_groups=c["n_groups"],
        diffusion_step_embed_dim=c["diffusion_step_embed_dim"],
        use_film_scale_modulation=c["use_film_scale_modulation"],
        noise_scheduler_type=sampler.upper(), num_train_timesteps=c["num_train_timesteps"],
        num_inference_steps=steps, clip_sample=True, clip_sample_range=c["clip_sample_range"] or 1.0,
    )
    policy = DiffusionPolicy(cfg)
    policy.load_state_dict(load_file(os.path.join(run, "checkpoints/last/model.safetensors")))
    policy.eval()
    return policy, pf
