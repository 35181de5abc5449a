#!/usr/bin/env python3
"""The pool window's sweep: the default entropy (`centred`, Scott, the 12 arm joints) of one study
label cell's saved samples, re-estimated at each pool window W, segmented at each precision cut
and scored against the recorded phases. Drives the CLI only (`entropy`, `segment --truth`); the
samples' N is the cell's (the study draws `--max-samples`, 30). Writes one JSON file of rows.

    python3 scripts/window_sweep.py --cell STUDY/cells/label-… --demos STUDY/cells/demos-… \
        --out results/study/window-sweep/TASK_seedS.json [--bin target/release/demospeedup]
"""
import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

WINDOWS = [1, 2, 3, 5, 7, 10, 15, 20, 30, 50]
CUTS = [0.0, 0.2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", required=True, type=Path, help="a study label cell (holds samples/)")
    ap.add_argument("--demos", required=True, type=Path, help="the cell's demonstrations")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--bin", default="target/release/demospeedup")
    ap.add_argument("--commit", default="", help="the commit of the binary, recorded")
    ap.add_argument("--seed", type=int, default=0,
                    help="the Isolation Forest's seed (`segment --seed`; the study uses the "
                         "demonstrations' seed, so its F1 can differ by a few thousandths)")
    a = ap.parse_args()
    if a.out.exists():
        sys.exit(f"{a.out}: exists; refusing to overwrite")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for w in WINDOWS:
            run = Path(tmp) / f"w{w}"
            subprocess.run(
                [a.bin, "entropy", "--samples", str(a.cell / "samples"), "--out", str(run),
                 "--estimator", "centred", "--bandwidth", "scott",
                 "--entropy-dims", "0-5,7-12", "--pool-chunks", str(w)],
                check=True, stdout=subprocess.DEVNULL)
            for cut in CUTS:
                subprocess.run(
                    [a.bin, "segment", "--run", str(run), "--truth", str(a.demos),
                     "--precision-cut", str(cut), "--seed", str(a.seed)],
                    check=True, stdout=subprocess.DEVNULL)
                m = json.loads((run / "metrics.json").read_text())["segment"]
                rows.append({"pool_chunks": w, "precision_cut": cut,
                             "auc": m["entropy_auc_vs_truth"],
                             "precision_f1": m["precision_f1_vs_truth"],
                             "precision_share": m["precision_share"]})
                print(f"W {w:2d} cut {cut}: AUC {rows[-1]['auc']:.3f} "
                      f"F1 {rows[-1]['precision_f1']:.3f} share {rows[-1]['precision_share']:.3f}",
                      flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({
        "command": " ".join(["python3", "scripts/window_sweep.py", "--cell", str(a.cell),
                             "--demos", str(a.demos), "--out", str(a.out),
                             "--seed", str(a.seed)]),
        "commit": a.commit,
        "estimator": "centred, Scott, arm joints 0-5,7-12, N = the cell's samples",
        "segmentation": "paper rule, isolation forest, min cluster size 5",
        "isolation_forest_seed": a.seed,
        "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
