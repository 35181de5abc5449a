"""The offline screen that chose `--smoothing auto` (10,30 with `relative`): for BENCHMARKS.md only.

    python3 scripts/smoothing_screen.py [--bin target/release/demospeedup] STUDY_DIR ...

Each STUDY_DIR is one `study labels` output (one task, one seed: runs/study/w-<task>-<seed>).
For each, the script takes its label cell's saved samples (the first 10 of each frame, as the
study's N = 10 variants), computes the `relative` entropy with the CLI (`entropy --estimator
relative --entropy-dims 0-5,7-12 --pool-chunks 10`) and the default segmentation without
smoothing (`segment --min-cluster-size 10 --seed SEED`; its F1 equals the study's
`relative-arms-window10` / `paper-mcs10` row), all in a temporary folder, then applies
`core::segment::smooth` (re-stated below: close casual gaps of <= GAP frames between precision
frames, then drop precision runs shorter than MIN) over a grid and prints, per (GAP, MIN), the
mean precision F1 per task and the precision pieces per episode, best first. The grid point
chosen is checked against the CLI (`segment --smoothing GAP,MIN`) on the first folder.
Needs numpy and h5py.
"""
import argparse
import glob
import json
import os
import re
import subprocess
import tempfile

import h5py
import numpy as np

GAPS = [0, 3, 5, 10, 15, 20, 30]
MINS = [0, 10, 15, 20, 25, 30, 40]


def runs_of(x):
    out, t = [], 0
    while t < len(x):
        u = t
        while u < len(x) and x[u] == x[t]:
            u += 1
        out.append((bool(x[t]), t, u))
        t = u
    return out


def smooth(lab, gap, min_precision):
    lab = lab.copy()
    for v, a, b in runs_of(lab):
        if not v and a > 0 and b < len(lab) and b - a <= gap:
            lab[a:b] = True
    for v, a, b in runs_of(lab):
        if v and b - a < min_precision:
            lab[a:b] = False
    return lab


def f1(p, t):
    tp, fp, fn = (p & t).sum(), (p & ~t).sum(), (~p & t).sum()
    if tp == 0:
        return 1.0 if fp == 0 and fn == 0 else 0.0
    return 2 * tp / (2 * tp + fp + fn)


def cell(binary, study, work):
    task, seed = re.match(r".*w-(.+)-(\d+)$", study.rstrip("/")).groups()
    label = glob.glob(os.path.join(study, "cells", "label-*"))[0]
    demos = glob.glob(os.path.join(study, "cells", "demos-*"))[0]
    s10 = os.path.join(work, "s10")
    os.makedirs(s10, exist_ok=True)
    for f in glob.glob(os.path.join(label, "samples", "*.npy")):
        a = np.load(f, mmap_mode="r")
        np.save(os.path.join(s10, os.path.basename(f)), np.ascontiguousarray(a[:, :10]))
    run = os.path.join(work, "run")
    subprocess.run([binary, "entropy", "--samples", s10, "--out", run, "--estimator", "relative",
                    "--entropy-dims", "0-5,7-12", "--pool-chunks", "10"],
                   check=True, capture_output=True)
    subprocess.run([binary, "segment", "--run", run, "--min-cluster-size", "10", "--seed", seed,
                    "--truth", demos], check=True, capture_output=True)
    eps = []
    for e in json.load(open(os.path.join(run, "labels.json")))["episodes"]:
        with h5py.File(os.path.join(demos, f"episode_{e['episode']}.hdf5"), "r") as h:
            truth = h["phase"][:] == 0
        eps.append((np.array(e["labels"]) == 0, truth))
    return task, seed, demos, run, eps


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/demospeedup")
    ap.add_argument("studies", nargs="+")
    a = ap.parse_args()
    cells = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, study in enumerate(a.studies):
            cells.append(cell(a.bin, study, os.path.join(tmp, str(i))))
        rows = []
        for g in GAPS:
            for m in MINS:
                per_task, pieces = {}, []
                for task, _, _, _, eps in cells:
                    per_task.setdefault(task, []).append(
                        np.mean([f1(smooth(l, g, m), t) for l, t in eps]))
                    pieces += [sum(v for v, _, _ in runs_of(smooth(l, g, m))) for l, _ in eps]
                means = {k: np.mean(v) for k, v in per_task.items()}
                rows.append((np.mean(list(means.values())), g, m, means, np.mean(pieces)))
        rows.sort(key=lambda r: (-round(r[0], 6), r[1], r[2]))
        for mean, g, m, means, pieces in rows[:12] + [r for r in rows if r[1] == r[2] == 0]:
            tasks = ", ".join(f"{k} {v:.3f}" for k, v in sorted(means.items()))
            print(f"gap {g:2d} min {m:2d}: mean F1 {mean:.3f} ({tasks}), "
                  f"{pieces:.1f} precision pieces per episode")
        # The CLI's smoothing gives the same labels as the re-statement above.
        task, seed, demos, run, eps = cells[0]
        g, m = 10, 30
        out = subprocess.run([a.bin, "segment", "--run", run, "--min-cluster-size", "10",
                              "--seed", seed, "--smoothing", f"{g},{m}", "--truth", demos],
                             check=True, capture_output=True, text=True).stdout
        cli = json.load(open(os.path.join(run, "labels.json")))["episodes"]
        same = all((np.array(e["labels"]) == 0).tolist() == smooth(l, g, m).tolist()
                   for e, (l, _) in zip(cli, eps))
        print(f"CLI check ({task} {seed}, --smoothing {g},{m}): labels "
              f"{'identical' if same else 'DIFFER'}; {out.strip().splitlines()[0]}")


if __name__ == "__main__":
    main()
