"""How far apart do the demonstrations themselves act, per recorded phase? A check, not a test.

    .venv-lerobot/bin/python scripts/demo_spread.py --demos DEMOS [--k 10] [--chunk 50] [--no-gripper] [--out FILE]

A proxy's samples can only spread as much as the demonstrations disagree where it looks. This
measures that disagreement without any model: for every frame, the `--k` nearest frames of the
*other* episodes in the observation (qpos and, where recorded, the object state; each dimension
z-scored over the dataset), and the spread (std over those neighbours, mean over the chunk and
the action dimensions, actions z-scored) of what each did over the next `--chunk` steps —
relative to its own current action (`delta`), or as recorded (`absolute`). A frame's chunk past
its episode's end repeats the last action, as ACT's padded targets do. `--no-gripper` leaves the
two gripper dimensions (ALOHA's 6 and 13) out of the actions scored.

Scored per episode as `study labels` scores an entropy curve (low spread = precision): ROC AUC
of −spread for the recorded precision frames and the best F1 a threshold on the episode reaches;
means over episodes. Also scored: the demonstrator's speed (‖a[t+1] − a[t]‖, z-scored actions),
a labeller that needs neither a proxy nor neighbours.

If even the neighbours' spread ranks frames no better than the proxies do, the ceiling of the
labels is in the demonstrations, not in the proxy or the estimator.
"""

import argparse
import glob
import json
import os

import h5py
import numpy as np

from sample_spread import auc


def best_f1(score, positive):
    """The best F1 of "the highest scores are positive" over every threshold (ties kept)."""
    order = np.argsort(-score, kind="mergesort")
    s, p = score[order], positive[order]
    n_pos = positive.sum()
    tp = np.cumsum(p)
    k = np.arange(1, len(s) + 1)
    last = np.r_[s[1:] != s[:-1], True]  # only cut between distinct scores
    return float((2 * tp[last] / (k[last] + n_pos)).max())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--demos", required=True)
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--chunk", type=int, default=50)
    ap.add_argument("--no-gripper", action="store_true")
    ap.add_argument("--out")
    a = ap.parse_args()
    files = sorted(glob.glob(os.path.join(a.demos, "episode_*.hdf5")),
                   key=lambda p: int(p.rsplit("_", 1)[1].split(".")[0]))
    obs, act, phase = [], [], []
    for path in files:
        with h5py.File(path) as f:
            o = [f["observations/qpos"][:]]
            if "observations/env_state" in f:
                o.append(f["observations/env_state"][:])
            obs.append(np.concatenate(o, axis=1).astype(np.float64))
            x = f["action"][:].astype(np.float64)
            act.append(np.delete(x, [6, 13], axis=1) if a.no_gripper else x)
            phase.append(f["phase"][:] == 0)  # 0 = precision
    cat = np.concatenate
    o_mu, o_sd = cat(obs).mean(0), cat(obs).std(0) + 1e-8
    a_mu, a_sd = cat(act).mean(0), cat(act).std(0) + 1e-8
    obs = [(o - o_mu) / o_sd for o in obs]
    act = [(x - a_mu) / a_sd for x in act]
    # Each frame's next `chunk` actions (padded with the last), absolute and relative to now.
    chunks = []
    for x in act:
        idx = np.minimum(np.arange(len(x))[:, None] + np.arange(a.chunk)[None, :], len(x) - 1)
        chunks.append(x[idx])  # T × K × A
    all_obs, all_chunks = cat(obs), cat(chunks)
    owner = cat([np.full(len(o), e) for e, o in enumerate(obs)])
    rows = {"delta": [], "absolute": [], "speed": []}
    for e, (o, c, x, p) in enumerate(zip(obs, chunks, act, phase)):
        others = np.flatnonzero(owner != e)
        d = ((o[:, None, :] - all_obs[None, others, :]) ** 2).sum(-1)  # T × others
        nn = others[np.argpartition(d, a.k, axis=1)[:, : a.k]]
        neigh = all_chunks[nn]  # T × k × K × A, without copying every other episode's chunks
        spread_abs = neigh.std(axis=1).mean(axis=(1, 2))
        rel = neigh - neigh[:, :, :1, :]
        spread_rel = rel.std(axis=1).mean(axis=(1, 2))
        speed = np.r_[np.linalg.norm(np.diff(x, axis=0), axis=1), 0.0]
        for name, s in [("delta", spread_rel), ("absolute", spread_abs), ("speed", speed)]:
            if p.any() and (~p).any():
                # Low score = precision, as an entropy: score the negated curve.
                rows[name].append({
                    "auc": auc(-s, p.astype(int)),
                    "best_threshold_f1": best_f1(-s, p),
                    "precision": float(s[p].mean()),
                    "casual": float(s[~p].mean()),
                })
    out = {
        "demos": a.demos, "k": a.k, "chunk": a.chunk, "no_gripper": a.no_gripper,
        "episodes": len(files),
        "frames": int(len(all_obs)), "observation_dims": int(all_obs.shape[1]),
        "mean": {n: {f: float(np.mean([r[f] for r in v])) for f in v[0]} for n, v in rows.items()},
    }
    text = json.dumps(out, indent=1)
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
