#!/usr/bin/env python3
"""The BENCHMARKS.md tables of the benchmark-setting issue, regenerated from results/.

    python3 scripts/benchmark_tables.py [results] [--update BENCHMARKS.md]

With --update, the tables replace the text between the markers
`<!-- benchmark_tables.py begin -->` and `<!-- benchmark_tables.py end -->` of that file.

- results/speed/<setting>/<task>_<style>.json: `demospeedup speed-test` outputs (speed.json);
- results/benchmark/<setting>/<task>/seed<s>/<arm>.json: `scripts/benchmark_criterion.sh` evals.
Standard library only.
"""
import contextlib
import io
import json
import math
import pathlib
import sys

from paired_stats import mcnemar, wilson

args = sys.argv[1:]
update = None
if "--update" in args:
    i = args.index("--update")
    update = pathlib.Path(args[i + 1])
    del args[i : i + 2]
root = pathlib.Path(args[0] if args else "results")


def speed_tables():
    order = lambda f: (f.parent.name != "standard", f.parent.name, "insertion" in f.name, "scripted" in f.name)
    for f in sorted((root / "speed").glob("*/*.json"), key=order):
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


def criterion_tables():
    arms = ["origin", "phase-oracle", "inverse-oracle", "constant-4x", "constant-3x", "demospeedup"]
    for setting in sorted((root / "benchmark").glob("*")):
        for task in sorted(setting.glob("*"), key=lambda t: t.name != "transfer_cube"):
            seeds = [s for s in sorted(task.glob("seed*")) if any(s.glob("*.json"))]
            if not seeds:
                continue
            print(f"\n#### {task.name} · `{setting.name}` · closed loop, ACT cpu, 50 rollouts per seed\n")
            print("| arm | " + " | ".join(s.name for s in seeds) + " | pooled success [95 % CI] | mean successful length | McNemar p vs origin | vs phase-oracle |")
            print("|---|" + "---|" * len(seeds) + "---|---|---|---|")
            pooled, outcomes = {}, {}
            for arm in arms:
                ms = [json.loads((s / f"{arm}.json").read_text()) if (s / f"{arm}.json").exists() else None for s in seeds]
                if not any(ms):
                    continue
                cells = ["-" if m is None else f"{m['success_rate']:.2f}" + ("" if m["mean_success_len"] is None else f" ({m['mean_success_len']:.0f})") for m in ms]
                k = sum(sum(e["success"] for e in m["per_episode"]) for m in ms if m)
                n = sum(len(m["per_episode"]) for m in ms if m)
                lens = [e["steps_to_success"] for m in ms if m for e in m["per_episode"] if e["success"]]
                lo, hi = wilson(k, n)
                mean = f"{sum(lens) / len(lens):.1f}" if lens else "-"
                # Paired by (seed, rollout): every arm runs on the same poses as Origin.
                outcomes[arm] = {(s.name, e["episode"]): e["success"] for s, m in zip(seeds, ms) if m for e in m["per_episode"]}
                pooled[arm] = k / n
                def paired(ref):
                    if arm == ref or ref not in outcomes:
                        return "-"
                    keys = sorted(set(outcomes[arm]) & set(outcomes[ref]))
                    return f"{mcnemar([outcomes[ref][x] for x in keys], [outcomes[arm][x] for x in keys]):.2g}"
                print(f"| {arm} | " + " | ".join(cells) + f" | {k / n:.2f} [{lo:.2f}, {hi:.2f}] ({k}/{n}) | {mean} | {paired('origin')} | {paired('phase-oracle')} |")
            if "origin" in pooled:
                p0 = pooled["origin"]
                need = 0.20 if p0 >= 0.40 else p0 / 2
                drop = lambda a: p0 - pooled[a] if a in pooled else float("nan")
                print(f"\ncriterion (pooled over {len(seeds)} of the 3 planned seeds): needs a drop ≥ {need:.2f} for constant-4x ({drop('constant-4x'):+.2f} → {'met' if drop('constant-4x') >= need else 'not met'}) "
                      f"and inverse-oracle ({drop('inverse-oracle'):+.2f} → {'met' if drop('inverse-oracle') >= need else 'not met'}); "
                      f"phase-oracle within 0.10 of Origin ({-drop('phase-oracle'):+.2f} → {'met' if abs(drop('phase-oracle')) <= 0.10 or drop('phase-oracle') < 0 else 'not met'})")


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


out = io.StringIO()
with contextlib.redirect_stdout(out):
    speed_tables()
    exploration_table()
    criterion_tables()
if update is None:
    print(out.getvalue(), end="")
else:
    begin, end = "<!-- benchmark_tables.py begin -->", "<!-- benchmark_tables.py end -->"
    text = update.read_text()
    if begin not in text or end not in text:
        sys.exit(f"{update}: expected the markers {begin} and {end}")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    update.write_text(head + begin + "\n" + out.getvalue() + end + tail)
