"""The offline screen that chose `relative`'s speed horizon and floor: for BENCHMARKS.md only.

    python3 scripts/relative_screen.py LABEL_CELL DEMOS

LABEL_CELL is a study label cell with `samples/episode_<i>.npy` ([T, N, K, A], normalised
units; its first 10 samples are used), DEMOS the demonstrations (ACT HDF5, `phase` 0 =
precision). On the arm joints (ALOHA's 0-5, 7-12) and the 10-chunk window it scores
Σ_a [ln σ_a − ln(v_a + c·median v_a)], v_a the speed of chunk t's mean over H steps, for
H ∈ {1, 5, 10} and c ∈ {0.03, 0.1, 0.3, 1}, with the median over the dataset (`ds`) or the
episode (`ep`); per-episode z-scores, frames pooled. Prints the ROC AUC of −z for precision
frames, for the first precision phase (the grasp) and for the later ones against casual frames,
and the mean z over grasp / later precision / casual frames. Needs numpy and h5py.
"""
import glob
import os
import sys

import h5py
import numpy as np

from sample_spread import auc

ARMS = [0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12]
WINDOW = 10


def episode(path, demos):
    e = int(os.path.basename(path)[len("episode_"):-len(".npy")])
    s = np.asarray(np.load(path, mmap_mode="r")[:, :10][..., ARMS], dtype=np.float64)
    with h5py.File(os.path.join(demos, f"episode_{e}.hdf5"), "r") as h:
        phase = h["phase"][:]
    t_len = s.shape[0]
    spread = np.zeros((t_len, len(ARMS)))
    for t in range(t_len):
        pool = np.stack([s[j, :, t - j, :] for j in range(max(0, t - WINDOW + 1), t + 1)])
        spread[t] = np.sqrt(((pool - pool.mean(axis=1, keepdims=True)) ** 2).mean(axis=(0, 1)))
    mean = s.mean(axis=1)
    speeds = {h: np.abs(mean[:, h] - mean[:, 0]) / h for h in (1, 5, 10)}
    # 0 casual, 1 the first precision phase (the grasp), 2 the later ones.
    prec = phase == 0
    lab = np.where(prec, 2, 0)
    starts = [t for t in range(t_len) if prec[t] and (t == 0 or not prec[t - 1])]
    if starts:
        b = starts[0]
        while b < t_len and prec[b]:
            b += 1
        lab[starts[0]:b] = 1
    return spread, speeds, lab


def main():
    cell, demos = sys.argv[1], sys.argv[2]
    data = [episode(p, demos) for p in sorted(glob.glob(os.path.join(cell, "samples", "episode_*.npy")))]
    for mode in ("ds", "ep"):
        for h in (1, 5, 10):
            ds_median = np.median(np.concatenate([d[1][h] for d in data]), axis=0)
            for c in (0.03, 0.1, 0.3, 1.0):
                zs, labs = [], []
                for spread, speeds, lab in data:
                    median = ds_median if mode == "ds" else np.median(speeds[h], axis=0)
                    f = (np.log(spread) - np.log(speeds[h] + c * median)).sum(axis=1)
                    zs.append((f - f.mean()) / f.std())
                    labs.append(lab)
                z, lab = np.concatenate(zs), np.concatenate(labs)
                g, i = lab != 2, lab != 1
                print(
                    f"{mode} H{h:<2} c{c:<5} auc {auc(-z, (lab > 0).astype(int)):.3f}"
                    f" grasp {auc(-z[g], (lab[g] == 1).astype(int)):.3f}"
                    f" later {auc(-z[i], (lab[i] == 2).astype(int)):.3f}"
                    f"  z grasp/later/casual {z[lab == 1].mean():+.2f} {z[lab == 2].mean():+.2f} {z[lab == 0].mean():+.2f}"
                )


if __name__ == "__main__":
    main()
