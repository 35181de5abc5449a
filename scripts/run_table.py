#!/usr/bin/env python3
"""Pooled tables of `demospeedup run` arms from the small files under results/run/.

    python3 scripts/run_table.py results/run/servo-lag/transfer_cube ARM [ARM …] [--vs ARM]
        [--pool NAME=ARM+ARM+…]

Each ARM is a folder of seed<s>.json files (scripts/trim_run.py). Per arm: the success per
seed, the pooled success with its Wilson 95 % interval, the speed-up (Origin's pooled mean
successful length over the arm's), and the exact McNemar p against Origin on the same poses
(each file's own Origin row, else the first arm's of that seed). Origin is taken from the first arm's files, whose seeds the table covers; an arm without one of them shows "–" there, and its pooled numbers cover the seeds it has. `--vs ARM` adds a column pairing each arm with ARM (successes and the exact McNemar p) on the seeds both have, which must share their evaluation poses. `--pool NAME=A+B+…` (repeatable) adds a row NAME pooling arms that are other trainings of one plan (one fast policy per arm and seed, the same poses): per seed the success over its trainings, pooled over all their rollouts; the speed-up's Origin lengths count once per training; no McNemar p against Origin (each Origin rollout would pair with several trainings); `--vs` may name a pool, and a pool row pairs with a pool of as many trainings training by training (else "–"). Standard library only.
"""
import json
import pathlib
import sys

from paired_stats import mcnemar, wilson


def outcomes(e):
    return [s is not None for s in e["steps_to_success"]]


def lengths(e):
    return [s for s in e["steps_to_success"] if s is not None]


def speedup(origin_lengths, lengths):
    """Origin's mean successful length over an arm's (nan without successes)."""
    if not lengths:
        return float("nan")
    return (sum(origin_lengths) / len(origin_lengths)) / (sum(lengths) / len(lengths))


def main():
    root, arms = pathlib.Path(sys.argv[1]), sys.argv[2:]
    vs = None
    if "--vs" in arms:
        i = arms.index("--vs")
        if i + 1 >= len(arms):
            raise SystemExit("--vs: expected an arm folder after it")
        vs = arms[i + 1]
        arms = arms[:i] + arms[i + 2 :]
    pools = []
    while "--pool" in arms:
        i = arms.index("--pool")
        spec = arms[i + 1] if i + 1 < len(arms) else ""
        name, _, members = spec.partition("=")
        if not name or not members:
            raise SystemExit(f"--pool: expected NAME=ARM+ARM+…, found {spec!r}")
        pools.append((name, members.split("+")))
        arms = arms[:i] + arms[i + 2 :]
    pooled_arms = [a for _, ms in pools for a in ms if a not in arms]
    vs_pool = dict(pools).get(vs)
    single_vs = [vs] if vs and vs_pool is None and vs not in arms else []
    files = {a: {f.stem[4:]: f for f in (root / a).glob("seed*.json")} for a in arms + pooled_arms + single_vs}
    seeds = sorted(files[arms[0]], key=int)
    # Per arm and seed its file, or None where the arm lacks that seed ("–" in the table; its
    # pooled numbers then cover, and pair with Origin on, the seeds it has).
    data = {a: [json.loads(fs[s].read_text()) if s in fs else None for s in seeds] for a, fs in files.items()}
    origin = [d["origin"] for d in data[arms[0]]]
    extra = f" McNemar vs {vs} |" if vs else ""
    print("| arm | " + " | ".join(f"seed {s}" for s in seeds) + " | pooled success [95 % CI] | speed-up (pooled lengths) | McNemar p vs Origin |" + extra)
    print("|---|" + "---|" * len(seeds) + "---|---|---|" + ("---|" if vs else ""))
    rows = [("Origin", data[arms[0]], None)] + [(a, data[a], a) for a in arms]
    for name, ds, arm in rows:
        evals = [None if d is None else (d["origin"] if arm is None else d["demospeedup"]) for d in ds]
        has = [e is not None for e in evals]
        ok = [x for e in evals if e for x in outcomes(e)]
        lo, hi = wilson(sum(ok), len(ok))
        ln = [x for e in evals if e for x in lengths(e)]
        o_len = [x for o, h in zip(origin, has) if h for x in lengths(o)]
        speed = speedup(o_len, ln)
        if arm is None:
            p = "–"
        else:
            # A file without its own Origin (a fast policy trained on its own) pairs with the
            # first arm's Origin of the same seed.
            own_origin = [x for d, o in zip(ds, origin) if d for x in outcomes(d.get("origin", o))]
            p = f"{mcnemar(own_origin, ok):.2g}"
        per_seed = " | ".join("–" if e is None else f"{e['success_rate']:.2f}" for e in evals)
        row = f"| {name} | {per_seed} | {sum(ok) / len(ok):.2f} [{lo:.2f}, {hi:.2f}] | {speed:.2f}× | {p} |"
        if vs:
            row += f" {'–' if vs_pool else paired(evals, data[vs])} |"
        print(row)
    for name, members in pools:
        theirs = None
        if vs_pool is not None and len(vs_pool) == len(members):
            theirs = [data[a] for a in vs_pool]
        print(pooled_row(name, [data[a] for a in members], origin, theirs, bool(vs)))


def pooled_row(name, trainings, origin, vs, column):
    """One `--pool` row: the trainings (each a list of per-seed files, or None) as one arm;
    `vs`: another pool's trainings, paired training by training (`column`: print that column)."""
    per_seed, ok, ln, o_len, pairs = [], [], [], [], []
    for i, o in enumerate(origin):
        seed_ok = []
        for j, t in enumerate(trainings):
            d = t[i]
            if d is None:
                continue
            e = d["demospeedup"]
            seed_ok += outcomes(e)
            ln += lengths(e)
            o_len += lengths(o)
            if vs is not None:
                pairs.append((e, vs[j][i]))
        ok += seed_ok
        per_seed.append(f"{sum(seed_ok) / len(seed_ok):.2f}" if seed_ok else "–")
    lo, hi = wilson(sum(ok), len(ok))
    speed = speedup(o_len, ln)
    count = f"{len(trainings)} training{'s' if len(trainings) > 1 else ''}"
    row = f"| {name} ({count}) | {' | '.join(per_seed)} | {sum(ok) / len(ok):.2f} [{lo:.2f}, {hi:.2f}] ({sum(ok)} of {len(ok)}) | {speed:.2f}× | – |"
    if column:
        row += f" {paired([e for e, _ in pairs], [v for _, v in pairs]) if vs is not None else '–'} |"
    return row


def paired(evals, other):
    """`k vs m, p …` of one row's evaluations against another arm's, on the seeds both have."""
    if not any(o is not None for o in other):
        return "–"
    mine = [x for e, o in zip(evals, other) if e and o for x in outcomes(e)]
    theirs = [x for e, o in zip(evals, other) if e and o for x in outcomes(o["demospeedup"])]
    if not mine:
        return "–"
    return f"{sum(mine)} vs {sum(theirs)}, p {mcnemar(mine, theirs):.2g}"


if __name__ == "__main__":
    main()
