#!/usr/bin/env python3
"""A `demospeedup run` folder → the small file kept under results/run/ (no rollouts, no weights).

    python3 scripts/trim_run.py RUN OUT.json --command "demospeedup run …" --commit SHA [--note "…"]

Keeps the run's metrics.json with each evaluation's per-episode rollouts replaced by their
maximum reward and steps to success, the label stage's segment / plan / auto scores, and the
proxy's and fast policy's training metrics.

A run with several trainings of its fast policy (`run --fast-seeds`) gives one file per
training: `--fast-seed S` keeps that training's evaluation and training metrics as the
DemoSpeedup row (the layout of a one-training run, so run_table.py pairs it pose by pose and
`--pool` pools the trainings).

RUN may instead be a folder holding `label/` (a plan), `fast/` (`train --plan`) and `eval/`
(`eval --policy RUN/fast`): a fast policy trained on its own, such as the phase oracle. Its file
has no Origin row; scripts/run_table.py pairs it with the first arm's Origin of the same seed.
"""
import argparse
import datetime
import json
import pathlib


def trim_eval(m: dict) -> dict:
    out = {k: v for k, v in m.items() if k != "per_episode"}
    episodes = m.get("per_episode", [])
    out["max_reward"] = [e.get("max_reward") for e in episodes]
    out["steps_to_success"] = [e.get("steps_to_success") for e in episodes]
    return out


def read(path: pathlib.Path) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("run", type=pathlib.Path)
    p.add_argument("out", type=pathlib.Path)
    p.add_argument("--command", required=True)
    p.add_argument("--commit", required=True)
    p.add_argument("--note", default="")
    p.add_argument("--fast-seed", type=int, help="one training of a `run --fast-seeds` run")
    a = p.parse_args()
    m = read(a.run / "metrics.json")
    if not m and (a.run / "eval" / "metrics.json").is_file():
        write(a, own_fast_policy(a))
        return
    if "origin" not in m or "demospeedup" not in m:
        raise SystemExit(f"{a.run / 'metrics.json'}: field `origin`/`demospeedup`: expected a finished `demospeedup run`")
    ours, fast, speedup = m["demospeedup"], "fast", m.get("speedup")
    trainings = m.get("demospeedup_trainings")
    if trainings and a.fast_seed is None:
        raise SystemExit(f"{a.run / 'metrics.json'}: field `demospeedup_trainings`: {len(trainings)} trainings; give --fast-seed S for one of them")
    if a.fast_seed is not None:
        t = next((t for t in trainings or [] if t["seed"] == a.fast_seed), None)
        if t is None:
            if trainings:
                raise SystemExit(f"{a.run / 'metrics.json'}: field `demospeedup_trainings`: no training with seed {a.fast_seed}")
            raise SystemExit(f"{a.run / 'metrics.json'}: --fast-seed: this run has one training (no `demospeedup_trainings`)")
        ours = read(a.run / t["eval"] / "metrics.json")
        fast = "fast" if t["eval"] == "eval_demospeedup" else f"fast-seed{a.fast_seed}"
        speedup = t["speedup"]
    out = {
        **header(a),
        "origin": trim_eval(m["origin"]),
        "demospeedup": trim_eval(ours),
        "speedup": speedup,
        **{k: m.get(k) for k in ("plan_speedup", "fast_chunk", "seconds", "total_seconds")},
        "label": label_scores(a.run),
        "proxy_train": read(a.run / "proxy" / "metrics.json"),
        "fast_train": read(a.run / fast / "metrics.json"),
    }
    auto = a.run / "label" / "auto.json"
    if auto.is_file():
        out["auto"] = json.loads(auto.read_text())
    write(a, out)


def header(a) -> dict:
    return {"command": a.command, "commit": a.commit, "date": datetime.date.today().isoformat(), "note": a.note}


def own_fast_policy(a) -> dict:
    """A `label/` + `fast/` + `eval/` folder: the fast policy's row alone."""
    ev = read(a.run / "eval" / "metrics.json")
    if "per_episode" not in ev:
        raise SystemExit(f"{a.run / 'eval' / 'metrics.json'}: field `per_episode`: expected `demospeedup eval` metrics")
    return {
        **header(a),
        "demospeedup": trim_eval(ev),
        "label": label_scores(a.run),
        "fast_train": read(a.run / "fast" / "metrics.json"),
    }


def label_scores(run: pathlib.Path) -> dict:
    """The label stage's segment and plan scores."""
    label = read(run / "label" / "metrics.json")
    return {k: label[k] for k in ("segment", "plan") if k in label}


def write(a, out: dict) -> None:
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
