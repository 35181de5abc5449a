"""Diffusion Policy labelling frames/s as the official DemoSpeedup code runs it, for comparison
with `demospeedup label` on the same weights (not a test).

    .venv-lerobot/bin/python scripts/bench_dp_label.py --proxy RUN [--frames 20] [--samples 10] [--sampler ddpm|ddim]

The official ALOHA labelling queries one frame at a time: the observation tiled N times into a
batch, then a whole reverse diffusion (DDPM over all T training steps in the released code). This
re-creates that loop with LeRobot 0.4.4's own DiffusionPolicy holding our proxy's weights
(`RUN/checkpoints/last/model.safetensors`, LeRobot's names, loaded strictly), the proxy's
network settings from `RUN/policy.json`, the dataset's real normalised states are not needed for
timing (random ones are used), all CPU threads. Prints frames/s over `--frames` frames after one
warm-up frame.
"""

import argparse
import json
import os
import time

import torch
from safetensors.torch import load_file

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--proxy", required=True)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--samples", type=int, default=10)
    ap.add_argument("--sampler", default="ddpm", choices=["ddpm", "ddim"])
    a = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    torch.manual_seed(0)
    pf = json.load(open(os.path.join(a.proxy, "policy.json")))
    if pf["policy"] != "diffusion" or pf["spec"]["n_cameras"]:
        raise SystemExit(f"{a.proxy}: expected a state-only Diffusion Policy")
    c, spec = pf["config"], pf["spec"]
    inputs = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(spec["state_dim"],))}
    if spec["env_state_dim"]:
        inputs["observation.environment_state"] = PolicyFeature(
            type=FeatureType.ENV, shape=(spec["env_state_dim"],))
    steps = c["num_train_timesteps"] if a.sampler == "ddpm" else c["sampler"].get("steps", 10)
    cfg = DiffusionConfig(
        input_features=inputs,
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(spec["action_dim"],))},
        n_obs_steps=1, horizon=c["horizon"], n_action_steps=c["horizon"], drop_n_last_frames=0,
        down_dims=tuple(c["down_dims"]), kernel_size=c["kernel_size"], n_groups=c["n_groups"],
        diffusion_step_embed_dim=c["diffusion_step_embed_dim"],
        use_film_scale_modulation=c["use_film_scale_modulation"],
        noise_scheduler_type=a.sampler.upper(), num_train_timesteps=c["num_train_timesteps"],
        num_inference_steps=steps, clip_sample=True, clip_sample_range=c["clip_sample_range"] or 1.0,
    )
    policy = DiffusionPolicy(cfg)
    policy.load_state_dict(load_file(os.path.join(a.proxy, "checkpoints/last/model.safetensors")))
    policy.eval()
    n = a.samples

    def one_frame():
        obs = {"observation.state": torch.randn(1, 1, spec["state_dim"])}
        if spec["env_state_dim"]:
            obs["observation.environment_state"] = torch.randn(1, 1, spec["env_state_dim"])
        tiled = {k: v.repeat(n, 1, 1) for k, v in obs.items()}  # the official code's N copies
        with torch.no_grad():
            cond = policy.diffusion._prepare_global_conditioning(tiled)
            return policy.diffusion.conditional_sample(n, global_cond=cond)

    one_frame()
    t0 = time.perf_counter()
    for _ in range(a.frames):
        one_frame()
    dt = time.perf_counter() - t0
    print(json.dumps({
        "implementation": f"official loop (LeRobot {a.sampler.upper()} {steps} steps, one frame at a time)",
        "torch": torch.__version__, "threads": torch.get_num_threads(), "frames": a.frames,
        "samples": n, "seconds": dt, "frames_per_s": a.frames / dt,
    }))


if __name__ == "__main__":
    main()
