"""How far a proxy's N samples spread, per recorded phase: for BENCHMARKS.md only.

    python3 scripts/sample_spread.py --samples LABEL/shards/0-of-5/samples --demos DEMOS [--out F.json]

Reads `label --save-samples` (or a shard's) `episode_<i>.npy` ([T, N, K, A], the proxy's
normalised units) and the demonstrations' recorded `phase` (ACT HDF5, 0 = precision). Reports,
per action dimension and in total, the standard deviation over the N samples of the first action
of the chunk predicted at t and of the whole chunk (mean over K), its mean over precision and
over casual frames, and the ROC AUC of −spread for precision frames (0.5 = chance).
"""

import argparse
import glob
import json
import os

import h5py
import numpy as np


def auc(score, y):
    """Mann–Whitney AUC of `score` for y == 1 (ties get mid-ranks)."""
    order = np.argsort(score, kind="mergesort")
    ranks = np.empty(len(score))
    s = score[order]
    i = 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2 + 1
        i = j + 1
    n1 = int(y.sum())
    n0 = len(y) - n1
    return float((ranks[y == 1].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", required=True)
    ap.add_argument("--demos", required=True)
    ap.add_argument("--out")
    args = ap.parse_args()
    first, chunk, prec = [], [], []
    files = sorted(glob.glob(os.path.join(args.samples, "episode_*.npy")))
    for path in files:
        e = int(os.path.basename(path)[len("episode_"):-len(".npy")])
        s = np.load(path, mmap_mode="r")
        with h5py.File(os.path.join(args.demos, f"episode_{e}.hdf5"), "r") as h:
            phase = h["phase"][:]
        first.append(s[:, :, 0, :].std(axis=1))
        chunk.append(s.std(axis=1).mean(axis=1))
        prec.append(phase == 0)
    y = np.concatenate(prec).astype(int)
    out = {"episodes": len(files), "frames": int(len(y)), "precision_share": float(y.mean())}
    for name, parts in [("first_action", first), ("chunk", chunk)]:
        v = np.concatenate(parts)
        out[name] = {
            "auc_total": auc(-v.sum(axis=1), y),
            "auc_per_dim": [round(auc(-v[:, a], y), 3) for a in range(v.shape[1])],
            "mean_spread_precision": float(v[y == 1].mean()),
            "mean_spread_casual": float(v[y == 0].mean()),
            "per_dim_precision": [round(float(x), 4) for x in v[y == 1].mean(axis=0)],
            "per_dim_casual": [round(float(x), 4) for x in v[y == 0].mean(axis=0)],
        }
    text = json.dumps(out, indent=1)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
