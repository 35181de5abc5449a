#!/usr/bin/env python3
"""Pooled tables of `demospeedup run` arms from the small files under results/run/.

    python3 scripts/run_table.py results/run/servo-lag/transfer_cube ARM [ARM …]

Each ARM is a folder of seed<s>.json files (scripts/trim_run.py). Per arm: the success per
seed, the pooled success with its Wilson 95 % interval, the speed-up (Origin's pooled mean
successful length over the arm's), and the exact McNemar p against Origin on the same poses
(each file's own Origin row, else the first arm's of that seed). Origin is taken from the first arm's files. Standard library only.
"""
import json
import pathlib
import sys

from paired_stats import mcnemar, wilson


def outcomes(e):
    return [s is not None for s in e["steps_to_success"]]


def lengths(e):
    return [s for s in e["steps_to_success"] if s is not None]


def main():
    root, arms = pathlib.Path(sys.argv[1]), sys.argv[2:]
    files = {a: sorted((root / a).glob("seed*.json"), key=lambda f: int(f.stem[4:])) for a in arms}
    seeds = [f.stem[4:] for f in files[arms[0]]]
    data = {a: [json.loads(f.read_text()) for f in fs] for a, fs in files.items()}
    origin = [d["origin"] for d in data[arms[0]]]
    o_len = [x for e in origin for x in lengths(e)]
    print("| arm | " + " | ".join(f"seed {s}" for s in seeds) + " | pooled success [95 % CI] | speed-up (pooled lengths) | McNemar p vs Origin |")
    print("|---|" + "---|" * len(seeds) + "---|---|---|")
    rows = [("Origin", origin, None)] + [(a, [d["demospeedup"] for d in data[a]], a) for a in arms]
    for name, evals, arm in rows:
        ok = [x for e in evals for x in outcomes(e)]
        lo, hi = wilson(sum(ok), len(ok))
        ln = [x for e in evals for x in lengths(e)]
        speed = (sum(o_len) / len(o_len)) / (sum(ln) / len(ln)) if ln else float("nan")
        if arm is None:
            p = "–"
        else:
            # A file without its own Origin (a fast policy trained on its own) pairs with the
            # first arm's Origin of the same seed.
            own_origin = [x for d, o in zip(data[arm], origin) for x in outcomes(d.get("origin", o))]
            p = f"{mcnemar(own_origin, ok):.2g}"
        per_seed = " | ".join(f"{e['success_rate']:.2f}" for e in evals)
        print(f"| {name} | {per_seed} | {sum(ok) / len(ok):.2f} [{lo:.2f}, {hi:.2f}] | {speed:.2f}× | {p} |")


if __name__ == "__main__":
    main()
