#!/usr/bin/env python3
"""The gripper guard's screen and first experiment (BENCHMARKS.md "Training variance, and the
gripper guard"): a labelled run's precision labels OR'ed with a window before every gripper
closing. The tool has it as `label --gripper-guard W` (and `segment`, `run`, `compare`), whose
labels equal `write`'s (checked on transfer seed 2's run); this script screens windows on
existing runs without re-labelling, and made the experiment's label folders.

    python3 scripts/gripper_guard.py screen RUN [RUN …] [--windows 0,10,20,30,40]
    python3 scripts/gripper_guard.py write RUN OUT [--window 30]

A closing is a maximal run of frames in which a gripper command (action dimensions 6 and 13,
ALOHA's; the command falls as the gripper closes) falls by more than 1e-3 per frame; the guard
labels precision every frame from `window` frames before its first frame to its last. RUN is a
`demospeedup run` folder (its `label/` and `demos/`).

`screen` prints, per window, the precision F1 against the recorded phases pooled over frames,
the precision share, the first recorded precision segment's (the grasp's) coverage and the
episodes whose grasp is < 20 % labelled — the screen that chose the window on selection data.
`write` copies RUN/label (without plots, plan.json and metrics.json) to OUT/label with the
guarded labels, for `demospeedup plan --run OUT/label`, `train --plan OUT/label` and `eval`.

On this benchmark the recorder's grasp phase ends where its gripper closes, so the guard
matches the recorded phases partly by construction; its F1 gain overstates what it would do on
a teleoperated dataset. Needs numpy and h5py.
"""
import argparse
import json
import os
import pathlib
import shutil

import h5py
import numpy as np

DIMS = (6, 13)
STEP = 1e-3


def closings(command):
    """(first, last + 1) frame ranges over which the command falls by more than STEP a frame."""
    d = np.diff(command)
    out, t = [], 0
    while t < len(d):
        if d[t] < -STEP:
            u = t
            while u < len(d) and d[u] < -STEP:
                u += 1
            out.append((t, u + 1))
            t = u
        else:
            t += 1
    return out


def guard(precision, actions, window):
    g = precision.copy()
    for dim in DIMS:
        for first, end in closings(actions[:, dim]):
            g[max(0, first - window) : end] = True
    return g


def episodes(run):
    """Per labelled episode: (its labels.json entry, precision labels, recorded precision, actions)."""
    labels = json.loads((run / "label" / "labels.json").read_text())
    for e in labels["episodes"]:
        with h5py.File(run / "demos" / f"episode_{e['episode']}.hdf5") as f:
            truth = f["phase"][()] == 0
            actions = f["action"][()]
        # labels.json codes precision as 0 (`Phase::Precision`), as the recorder's /phase does.
        yield e, np.array(e["labels"]) == 0, truth, actions


def first_segment(truth):
    start = int(np.argmax(truth))
    end = start
    while end < len(truth) and truth[end]:
        end += 1
    return start, end


def f1(p, t):
    tp, fp, fn = (p & t).sum(), (p & ~t).sum(), (~p & t).sum()
    return 2 * tp / (2 * tp + fp + fn) if tp else 0.0


def screen(runs, windows):
    for run in runs:
        eps = list(episodes(run))
        print(f"{run}:")
        for w in [None] + windows:
            preds, truths, cover = [], [], []
            for _, p, t, a in eps:
                g = p if w is None else guard(p, a, w)
                s, e = first_segment(t)
                cover.append(g[s:e].mean())
                preds.append(g)
                truths.append(t)
            p, t, c = np.concatenate(preds), np.concatenate(truths), np.array(cover)
            name = "labels" if w is None else f"guard {w}"
            print(f"  {name:<9} F1 {f1(p, t):.3f}  precision {p.mean():.3f}  grasp {c.mean():.2f}  grasps < 20 %: {(c < 0.2).sum()} of {len(c)}")


def write(run, out, window):
    if (out / "label").exists():
        raise SystemExit(f"{out / 'label'}: exists; give a new folder")
    os.makedirs(out, exist_ok=True)
    shutil.copytree(run / "label", out / "label", ignore=shutil.ignore_patterns("plots", "plan.json", "metrics.json"))
    labels = json.loads((out / "label" / "labels.json").read_text())
    by_id = {e["episode"]: e for e in labels["episodes"]}
    for e, p, _, a in episodes(run):
        by_id[e["episode"]]["labels"] = [0 if x else 1 for x in guard(p, a, window)]
    labels["gripper_guard"] = {"window": window, "dims": list(DIMS), "step": STEP, "from": str(run / "label"), "script": "scripts/gripper_guard.py"}
    (out / "label" / "labels.json").write_text(json.dumps(labels))


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("screen")
    s.add_argument("runs", nargs="+", type=pathlib.Path)
    s.add_argument("--windows", default="0,10,20,30,40")
    w = sub.add_parser("write")
    w.add_argument("run", type=pathlib.Path)
    w.add_argument("out", type=pathlib.Path)
    w.add_argument("--window", type=int, default=30)
    a = ap.parse_args()
    if a.cmd == "screen":
        screen(a.runs, [int(x) for x in a.windows.split(",")])
    else:
        write(a.run, a.out, a.window)


if __name__ == "__main__":
    main()
