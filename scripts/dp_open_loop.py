"""Has a Diffusion Policy proxy learnt the demonstrations? An open-loop check, not a test.

    .venv-lerobot/bin/python scripts/dp_open_loop.py --proxy RUN --demos DEMOS [--episodes 5] [--every 15] [--samples 10] [--out FILE]

For frames of the first `--episodes` demonstrations (every `--every`-th), it draws `--samples`
chunks from the proxy with LeRobot 0.4.4's own `DiffusionPolicy` holding our weights
(`RUN/checkpoints/last/model.safetensors`, LeRobot's names, loaded strictly; its DDIM with the
proxy's steps) on the recorded, normalised observation, and reports in the proxy's action units
(min–max: ±1 = the demonstrations' range):

- the error of the samples' mean against the recorded chunk,
- the same for "hold the current action for the whole chunk" (a policy that learnt nothing
  about motion),
- the spread of the samples (std over samples, mean over the chunk),
- the ε-MSE of the weights on those frames (LeRobot's `compute_loss`, random noise and steps).

A proxy whose samples miss the recorded chunk by more than holding still does has not learnt the
demonstrations, whatever its ε-MSE, and its spread measures that, not the demonstrator's
precision. State-only proxies (qpos, optionally the object state), n_obs_steps 1.
"""

import argparse
import glob
import json
import os

import h5py
import numpy as np
import torch

import lerobot_dp


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--proxy", required=True)
    ap.add_argument("--demos", required=True)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--every", type=int, default=15)
    ap.add_argument("--samples", type=int, default=10)
    ap.add_argument("--out")
    a = ap.parse_args()
    torch.manual_seed(0)
    policy, pf = lerobot_dp.load(a.proxy)
    norm = json.load(open(os.path.join(a.proxy, "normalization.json")))
    horizon, env = pf["config"]["horizon"], pf["spec"]["env_state_dim"] > 0

    def scaled(x, k):
        return ((x - np.array(norm[k]["mean"])) / np.array(norm[k]["scale"])).astype(np.float32)

    files = sorted(glob.glob(os.path.join(a.demos, "episode_*.hdf5")),
                   key=lambda p: int(p.rsplit("_", 1)[1].split(".")[0]))[: a.episodes]
    rows = []
    for path in files:
        with h5py.File(path) as f:
            act = scaled(f["action"][:], "action")
            qpos = scaled(f["observations/qpos"][:], "state")
            es = scaled(f["observations/env_state"][:], "env_state") if env else None
            phase = f["phase"][:] if "phase" in f else None
        for t in range(0, len(act) - horizon, a.every):
            obs = {"observation.state": torch.from_numpy(qpos[t:t + 1])[:, None]}
            if env:
                obs["observation.environment_state"] = torch.from_numpy(es[t:t + 1])[:, None]
            tiled = {k: v.repeat(a.samples, 1, 1) for k, v in obs.items()}
            target = act[t:t + horizon]
            batch = dict(obs, action=torch.from_numpy(target)[None],
                         action_is_pad=torch.zeros(1, horizon, dtype=torch.bool))
            with torch.no_grad():
                s = policy.diffusion.conditional_sample(
                    a.samples, global_cond=policy.diffusion._prepare_global_conditioning(tiled)).numpy()
                loss = policy.diffusion.compute_loss(batch).item()
            rows.append({
                "episode": os.path.basename(path), "frame": t,
                "phase": None if phase is None else int(phase[t]),
                "error": float(np.abs(s.mean(0) - target).mean()),
                "hold_error": float(np.abs(act[t] - target).mean()),
                "spread": float(s.std(0).mean()),
                "eps_mse": loss,
            })
    mean = {k: float(np.mean([r[k] for r in rows])) for k in ["error", "hold_error", "spread", "eps_mse"]}
    out = {"proxy": a.proxy, "demos": a.demos, "samples": a.samples, "frames": len(rows),
           "units": norm.get("action_norm"), "torch": torch.__version__, "mean": mean, "rows": rows}
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}))
    if a.out:
        json.dump(out, open(a.out, "w"), indent=1)


if __name__ == "__main__":
    main()
