"""The official DemoSpeedup entropy loop, re-created in PyTorch for comparison only (not a test).

Follows `aloha/act/imitate_episodes.py::label_entropy` and `entropy_utils.KDE.kde_entropy` as
described in shared/reference/official-code.md §2.1: per frame t, the chunk predicted at t is
written into buffers S[t, t:t+K]; the pool of frame t is every populated row of column t; the
entropy is -(1/M) Σ_i ln((1/M) Σ_j exp(-||x_i - x_j||² / 2) + 1e-8), one frame at a time.

    python scripts/bench_official_entropy.py SAMPLES_DIR [--episodes E] [--compare ENTROPY_JSON]

SAMPLES_DIR holds episode_<i>.npy, float32 [T, N, K, A] (what `demospeedup entropy` reads).
With --compare, prints the largest difference to our `--estimator official` values.
"""

import argparse
import json
import os
import time

import numpy as np
import torch


def kde_entropy(x, h=1.0):
    d2 = ((x.unsqueeze(1) - x.unsqueeze(0)) ** 2).sum(-1)
    k = torch.exp(-d2 / (2 * h * h))
    p = k.mean(dim=1)
    return -torch.log(p + 1e-8).mean()


def episode_entropy(samples):
    t_len, n, k, a = samples.shape
    s = torch.from_numpy(samples)
    # The official buffers: S[j, j:j+K] = samples of chunk j (sample axis kept), filled frame by frame.
    buf = torch.zeros((t_len, t_len + k, n, a), dtype=torch.float32)
    filled = torch.zeros((t_len, t_len + k), dtype=torch.bool)
    out = []
    for t in range(t_len):
        buf[t, t:t + k] = s[t].permute(1, 0, 2)  # (K, N, A)
        filled[t, t:t + k] = True
        rows = filled[:, t].nonzero().flatten()
        pool = buf[rows, t].reshape(-1, a)
        out.append(float(kde_entropy(pool)))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("samples")
    ap.add_argument("--episodes", type=int, default=None)
    ap.add_argument("--compare", default=None)
    args = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    files = sorted((int(f[len("episode_"):-4]), f) for f in os.listdir(args.samples) if f.startswith("episode_") and f.endswith(".npy"))
    if args.episodes:
        files = files[:args.episodes]
    ours = None
    if args.compare:
        ours = {e["episode"]: e["entropy"] for e in json.load(open(args.compare))["episodes"]}
    total_t, frames, worst = 0.0, 0, 0.0
    for i, f in files:
        x = np.load(os.path.join(args.samples, f)).astype(np.float32)
        t0 = time.perf_counter()
        h = episode_entropy(x)
        total_t += time.perf_counter() - t0
        frames += len(h)
        if ours is not None:
            worst = max(worst, float(np.max(np.abs(np.array(h) - np.array(ours[i])))))
    print(f"official loop (torch {torch.__version__}, {torch.get_num_threads()} threads): {len(files)} episodes, {frames} frames, "
          f"{total_t:.2f} s, {1e3 * total_t / frames:.2f} ms/frame")
    if ours is not None:
        print(f"max |official torch - demospeedup --estimator official| = {worst:.3e}")


if __name__ == "__main__":
    main()
