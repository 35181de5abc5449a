#!/usr/bin/env python3
"""The BENCHMARKS.md tables of the benchmark-setting issue, regenerated from results/.

    python3 scripts/benchmark_tables.py [results]

- results/speed/<setting>/<task>_<style>.json: `demospeedup speed-test` outputs (speed.json);
- results/benchmark/<setting>/<task>/seed<s>/<arm>.json: `scripts/benchmark_criterion.sh` evals.
Standard library only.
"""
import json
import math
import pathlib
import sys

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "results")


def speed_tables():
    for f in sorted((root / "speed").glob("*/*.json")):
        s = json.loads(f.read_text())
        rows = s["rows"]
        rates = sorted({r["rate"] for r in rows if r["rate"] > 1})
        find = {(r["scope"], r["rate"], r["high_gain_gripper"]): r for r in rows}
        cell = lambda r: "-" if r is None else f"{r['successes']}/{r['episodes']}"
        print(f"\n#### {s['task']} · {s['style']} · `{s['benchmark']}` · seed {s['seed']} "
              f"({s['episodes']} demonstrations, mean length {s['mean_demo_len']:.0f})\n")
        print("| scope (phase) | " + " | ".join(f"{r}×" for r in rates) + " |")
        print("|---|" + "---|" * len(rates))
        for scope in ["all", "precision", "casual"] + s["stages"]:
            cells = [f"{cell(find.get((scope, r, False)))} · {cell(find.get((scope, r, True)))}" for r in rates]
            print(f"| {scope} | " + " | ".join(cells) + " |")
        for scope, rate in [("origin", 1), ("phase-oracle", 0), ("inverse-oracle", 0)]:
            n, h = find.get((scope, rate, False)), find.get((scope, rate, True))
            ln = lambda r: "-" if r is None or r["mean_success_len"] is None else f"{r['mean_success_len']:.0f}"
            print(f"\n{scope}: {cell(n)} · {cell(h)} (successful length {ln(n)} · {ln(h)} steps)", end="")
        print()


def wilson(k, n):
    if n == 0:
        return (0.0, 1.0)
    z, p = 1.959963984540054, k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def criterion_tables():
    arms = ["origin", "phase-oracle", "inverse-oracle", "constant-4x", "constant-3x"]
    for setting in sorted((root / "benchmark").glob("*")):
        for task in sorted(setting.glob("*")):
            seeds = sorted(task.glob("seed*"))
            print(f"\n#### {task.name} · `{setting.name}` · closed loop, ACT cpu, 50 rollouts per seed\n")
            print("| arm | " + " | ".join(s.name for s in seeds) + " | pooled success [95 % CI] | mean successful length |")
            print("|---|" + "---|" * len(seeds) + "---|---|")
            for arm in arms:
                ms = [json.loads((s / f"{arm}.json").read_text()) if (s / f"{arm}.json").exists() else None for s in seeds]
                if not any(ms):
                    continue
                cells = ["-" if m is None else f"{m['success_rate']:.2f} ({m['mean_success_len'] or float('nan'):.0f})" for m in ms]
                k = sum(sum(e["success"] for e in m["per_episode"]) for m in ms if m)
                n = sum(len(m["per_episode"]) for m in ms if m)
                lens = [e["steps_to_success"] for m in ms if m for e in m["per_episode"] if e["success"]]
                lo, hi = wilson(k, n)
                mean = f"{sum(lens) / len(lens):.1f}" if lens else "-"
                print(f"| {arm} | " + " | ".join(cells) + f" | {k / n:.2f} [{lo:.2f}, {hi:.2f}] ({k}/{n}) | {mean} |")


def exploration_table():
    files = sorted((root / "exploration").glob("*.json"))
    if not files:
        return
    print("\n#### Choosing the setting: seed-100 demonstrations (not the reported seed 0), open loop, normal gain · kp 400\n")
    print("| task | actuation | all 4× | precision 4× | casual 6× | phase-oracle | inverse-oracle |")
    print("|---|---|---|---|---|---|---|")
    for f in files:
        s = json.loads(f.read_text())
        d = s["dynamics"]
        act = ", ".join(f"{k} {v}" for k, v in d.items() if v and k in ("arm_velocity", "gripper_velocity", "arm_lag_s", "gripper_lag_s")) or "none (standard)"
        find = {(r["scope"], r["rate"], r["high_gain_gripper"]): r for r in s["rows"]}
        cell = lambda sc, r: " · ".join("-" if (sc, r, g) not in find else f"{find[(sc, r, g)]['successes']}/{find[(sc, r, g)]['episodes']}" for g in (False, True))
        print(f"| {s['task']} | {act} | {cell('all', 4)} | {cell('precision', 4)} | {cell('casual', 6)} | {cell('phase-oracle', 0)} | {cell('inverse-oracle', 0)} |")


speed_tables()
exploration_table()
criterion_tables()
