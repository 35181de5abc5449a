#!/usr/bin/env python3
"""The `plan --auto` table of BENCHMARKS.md, from results/auto/<setting>/<task>/<by>.json
(copies of auto.json with the command that made them).

    python3 scripts/auto_rates_table.py [results] [--update BENCHMARKS.md]

With --update, replaces the text between `<!-- auto begin -->` and `<!-- auto end -->`.
"""
import json
import pathlib
import sys


def table(root: pathlib.Path) -> str:
    out = []
    for f in sorted(root.glob("auto/*/*/*.json")):
        setting, task, by = f.parts[-3], f.parts[-2], f.stem
        a = json.loads(f.read_text())
        ref = a["reference"]
        cands = a["candidates"]
        pick = next(c for c in cands if (c["r_low"], c["r_high"]) == (a["r_low"], a["r_high"]))
        out.append(f"#### {task} · `{setting}` · `--auto-by {by}` · {a.get('demos', 'seed-100 demonstrations')}\n")
        if by == "sim":
            out.append(
                f"Unaccelerated replay (normal gain): success {ref['success']:.2f}, tracking p99 "
                f"{ref['tracking_p99']:.3f} rad. **Pick: r_low {a['r_low']}, r_high {a['r_high']}** "
                f"({pick['speedup']:.2f}×).\n"
            )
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


def main() -> None:
    args = sys.argv[1:]
    update = None
    if "--update" in args:
        i = args.index("--update")
        update = pathlib.Path(args[i + 1])
        del args[i : i + 2]
    root = pathlib.Path(args[0] if args else "results")
    md = table(root)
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
