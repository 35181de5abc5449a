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

import lerobot_dp


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--proxy", required=True)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--samples", type=int, default=10)
    ap.add_argument("--sampler", default="ddpm", choices=["ddpm", "ddim"])
    a = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    torch.manual_seed(0)
    policy, pf = lerobot_dp.load(a.proxy, a.sampler)
    spec = pf["spec"]
    steps = policy.config.num_inference_steps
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
