#!/usr/bin/env python3
"""The `plan --auto` tables of BENCHMARKS.md, from results/auto/<setting>/<task>/<by>.json
(copies of auto.json with the command that made them), and the closed-loop sweep that places
`--auto`'s pick on the trained policies' success/speed front, from
results/auto-sweep/<setting>/<task>/: `auto-seed<s>.json` (the `auto` arm's auto.json) and
`act/<arm>/seed<s>-last.json` (`demospeedup compare` rows of the rate arms).

    python3 scripts/auto_rates_table.py [results] [--update BENCHMARKS.md]

With --update, replaces the text between `<!-- auto begin -->` and `<!-- auto end -->`.
"""
import json
import pathlib
import re
import sys


def table(root: pathlib.Path) -> str:
    out = []
    for f in sorted(root.glob("auto/*/*/*.json")):
        setting, task = f.parts[-3], f.parts[-2]
        a = json.loads(f.read_text())
        by = a.get("by", f.stem)
        ref = a["reference"]
        cands = a["candidates"]
        key = lambda c: (c["r_low"], c["r_high"], c.get("lead", 0))
        pick = next(c for c in cands if key(c) == key(a))
        leads = sorted({c.get("lead", 0) for c in cands})
        out.append(f"#### {task} · {setting_label(setting)} · `--auto-by {by}` · {a.get('demos', 'seed-100 demonstrations')}\n")
        if by == "sim":
            # Files from before `--auto-tracking` existed were held to 1× the reference's p99.
            bound = ref["tracking_bound"] if "tracking_bound" in ref else 1.0
            rule = "replay success within 4 points of the reference's" + (
                f" and precision tracking p99 ≤ {bound:g} × the reference's" if bound else " (tracking reported, not tested)"
            )
            fallback = " — nothing admissible: the most successful candidate (fallback)" if a.get("fallback") else ""
            lead = f", lead {a['lead']}" if a.get("lead") else ""
            out.append(
                f"Unaccelerated replay (normal gain): success {ref['success']:.2f}, tracking p99 "
                f"{ref['tracking_p99']:.3f} rad. Admitted by {rule}. **Pick: r_low {a['r_low']}, "
                f"r_high {a['r_high']}{lead}** ({pick['speedup']:.2f}×){fallback}.\n"
            )
            if len(leads) > 1:
                # Scored at several precision leads: one row per pair, one column per lead.
                out.append("| r_low / r_high | " + " | ".join(f"lead {l}: replay success (planned speed-up)" if l == 0 else f"lead {l}" for l in leads) + " |")
                out.append("|---|" + "---|" * len(leads))
                pairs = list(dict.fromkeys((c["r_low"], c["r_high"]) for c in cands))
                for lo, hi in pairs:
                    cells = []
                    for l in leads:
                        c = next((c for c in cands if key(c) == (lo, hi, l)), None)
                        if c is None:
                            cells.append("–")
                            continue
                        text = f"{c['admission']['success']:.2f} ({c['speedup']:.2f}×)"
                        cells.append(f"**{text} ←**" if c is pick else text if c["admissible"] else f"{text} ✗")
                    out.append(f"| {lo} / {hi} | " + " | ".join(cells) + " |")
                out.append("")
                continue
            out.append("| r_low / r_high | planned speed-up | replay success (kp 400) | precision tracking p99 (rad) | admissible |")
            out.append("|---|---|---|---|---|")
            for c in cands:
                adm = c["admission"]
                mark = " **←**" if c is pick else ""
                out.append(
                    f"| {c['r_low']} / {c['r_high']} | {c['speedup']:.2f}× | {adm['success']:.2f} | "
                    f"{adm['tracking_p99']:.3f} | {'yes' if c['admissible'] else 'no'}{mark} |"
                )
        else:
            out.append(
                f"Speed rule (95th percentile / median of ‖Δaction‖ per phase): max r_low "
                f"{ref['max_r_low']}, max r_high {ref['max_r_high']}. **Pick: r_low {a['r_low']}, "
                f"r_high {a['r_high']}** ({pick['speedup']:.2f}×)."
            )
        out.append("")
    return "\n".join(out)


def setting_label(setting: str) -> str:
    """`servo-lag-world` (a `--heading world` recording) reads `servo-lag` · heading world."""
    if setting.endswith("-world"):
        return f"`{setting.removesuffix('-world')}` · heading world"
    return f"`{setting}` · heading face"


def rates_of(arm: str, config: dict):
    """(r_low, r_high) of a rate arm, DemoSpeedup's from its label request; None for Origin."""
    if m := re.fullmatch(r"constant-(\d+)x", arm):
        return (int(m[1]), int(m[1]))
    if m := re.fullmatch(r"demospeedup-(\d+)-(\d+)", arm):
        return (int(m[1]), int(m[2]))
    if arm == "demospeedup":
        lab = config["plan"]["request"]["labelling"]
        return (lab["r_low"], lab["r_high"])
    return None


def sweep(root: pathlib.Path) -> str:
    out = []
    for auto_file in sorted(root.glob("auto-sweep/*/*/auto-seed*.json")):
        setting, task = auto_file.parts[-3], auto_file.parts[-2]
        seed = int(auto_file.stem.removeprefix("auto-seed"))
        a = json.loads(auto_file.read_text())
        cands = {(c["r_low"], c["r_high"]): c for c in a["candidates"]}
        rows = {}
        for f in auto_file.parent.glob(f"*/*/seed{seed}-last.json"):
            r = json.loads(f.read_text())
            rows[r["row"]["arm"]] = r
        origin = rows.pop("origin")["row"]
        auto_row = rows.pop("demospeedup-auto", None)
        grid = sorted(
            ((rates_of(arm, r["config"]), arm, r["row"]) for arm, r in rows.items()),
            key=lambda t: (t[0][0] == t[0][1], t[0]),
        )
        # (success, speed-up) of every trained policy; a policy that never succeeds has none.
        point = lambda row: (row["success_rate"], row.get("speedup_vs_origin") or 0.0)
        trained = [(origin["success_rate"], 1.0)] + [point(row) for _, _, row in grid]

        def front(p):
            return "yes" if not any(q[0] >= p[0] and q[1] >= p[1] and q != p for q in trained) else "no"

        def trained_cells(row):
            """(success [CI], mean successful length, speed-up vs Origin), formatted."""
            lo, hi = row["success_ci95"]
            length = "–" if row["mean_success_len"] is None else f"{row['mean_success_len']:.1f}"
            sp = row.get("speedup_vs_origin")
            return (f"{row['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]", length, "–" if sp is None else f"{sp:.2f}×")

        pick = (a["r_low"], a["r_high"])
        out.append(
            f"#### {task} · {setting_label(setting)} · seed {seed} · closed loop: every candidate trained and "
            f"evaluated ({len(origin['lengths'])} rollouts each)\n"
        )
        out.append(
            "| r_low / r_high | arm | planned speed-up | replay success (`--auto`'s test) | "
            "admissible | success [95 % CI] | mean successful length | speed-up vs Origin | on the front |"
        )
        out.append("|---|---|---|---|---|---|---|---|---|")
        out.append(
            f"| – | origin | 1.00× | {a['reference']['success']:.2f} (unaccelerated) | – | "
            f"{' | '.join(trained_cells(origin))} | {front(trained[0])} |"
        )
        for rates, arm, row in grid:
            c = cands.get(rates)
            replay = "–" if c is None else f"{c['admission']['success']:.2f}"
            adm = "–" if c is None else ("yes" if c["admissible"] else "no")
            mark = " **← `--auto`**" if rates == pick else ""
            out.append(
                f"| {rates[0]} / {rates[1]}{mark} | {arm} | {row['plan_speedup']:.2f}× | {replay} | "
                f"{adm} | {' | '.join(trained_cells(row))} | {front(point(row))} |"
            )
        if auto_row is not None:
            success, length, speedup = trained_cells(auto_row["row"])
            out.append(
                f"\n`demospeedup-auto` (the arm that ran `plan --auto` itself): picked r_low {pick[0]}, "
                f"r_high {pick[1]}; trained {success}, {length} steps, {speedup}."
            )
        out.append("")
    return "\n".join(out)


def main() -> None:
    args = sys.argv[1:]
    update = None
    if "--update" in args:
        i = args.index("--update")
        update = pathlib.Path(args[i + 1])
        del args[i : i + 2]
    root = pathlib.Path(args[0] if args else "results")
    md = table(root) + "\n" + sweep(root)
    if update is None:
        print(md)
        return
    text = update.read_text()
    begin, end = "<!-- auto begin -->", "<!-- auto end -->"
    if begin not in text or end not in text:
        sys.exit(f"{update}: no {begin} … {end} markers")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    update.write_text(f"{head}{begin}\n\n{md}\n{end}{tail}")


if __name__ == "__main__":
    main()
