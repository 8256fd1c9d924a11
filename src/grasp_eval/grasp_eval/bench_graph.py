"""Whole-graph benchmarks: throughput against the number of simulator workers, and the
paper-scale run of the published YCB-V pose pairs.

    grasp-eval bench graph [--workers 1,2] [--pairs 60] [--published DIR]
    grasp-eval bench paper-scale --published DIR [--workers 2]

Each measurement is a real ``./grasp-eval run`` (bridge, workers, metrics node, recorder, in
their own processes). Throughput is counted from the trials table as it grows: trials per
second between the first and the last row (the steady state, without start-up), beside
the wall time of the whole command.
"""
from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from .run_graph import REPO_ROOT

CACHE = REPO_ROOT / ".cache" / "bench_graph"


def _inputs(published: Path | None) -> tuple[Path, list[Path], str]:
    """(dataset, results files, what they are): the published pose pairs as BOP inputs, or
    the demo dataset with its synthetic estimators."""
    if published is not None:
        from grasp_eval_core.published import read_published
        from grasp_eval_core.published_bop import write_bop_inputs

        out = CACHE / "published_bop"
        if not (out / "README_ycbv.txt").exists():
            root, results = write_bop_inputs(read_published(published), out)
        else:
            root, results = out / "ycbv", sorted(out.glob("*_ycbv-test.csv"))
        return root, results, f"published YCB-V pose pairs ({published})"
    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.demo_dataset import make_demo_dataset
    from grasp_eval_core.synthetic import write_synthetic_results

    root = CACHE / "demo" / "ycbv"
    if not (root / "models" / "models_info.json").exists():
        make_demo_dataset(CACHE / "demo", seed=0)
    results = write_synthetic_results(BopDataset(root), CACHE / "demo_results", seed=0)
    return root, list(results), "demo dataset, synthetic estimators"


def timed_run(dataset: Path, results: list[Path], workers: int, name: str, *, limit: int = 0,
              extra: list[str] | None = None, published_trials: Path | None = None) -> dict[str, Any]:
    """One `grasp-eval run` from scratch; returns wall time and steady-state trials/s."""
    bags = CACHE / "bags"
    shutil.rmtree(bags / name, ignore_errors=True)
    cmd = [str(REPO_ROOT / "grasp-eval"), "run", "--dataset", str(dataset),
           "--results", *map(str, results), "--min-visib", "0", "--workers", str(workers),
           "--bag", name, "--bags-dir", str(bags), "--quiet", *(["--limit", str(limit)] if limit else []),
           *(extra or [])]
    csv = bags / name / "trials.csv"
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    samples: list[tuple[float, int]] = []
    lines, offset = 0, 0  # only the bytes appended since the last look are read
    while proc.poll() is None:
        time.sleep(0.25)
        if csv.exists():
            with open(csv, "rb") as f:
                f.seek(offset)
                chunk = f.read()
            offset += len(chunk)
            lines += chunk.count(b"\n")
            rows = max(0, lines - 1)  # the header
            if not samples or rows != samples[-1][1]:
                samples.append((time.monotonic(), rows))
    wall = time.monotonic() - t0
    out, err = proc.communicate()
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{err[-3000:]}")
    first = next(((t, n) for t, n in samples if n > 0), None)
    last = samples[-1] if samples else None
    rate = ((last[1] - first[1]) / (last[0] - first[0])
            if first and last and last[0] > first[0] else float("nan"))
    from grasp_eval_core.trials import read_trials

    rows = read_trials(csv)
    report: dict[str, Any] = {"workers": workers, "trials": len(rows), "wall_s": wall,
                              "steady_trials_per_s": rate, "overall_trials_per_s": len(rows) / wall,
                              "first_trial_after_s": (first[0] - t0) if first else None}
    if published_trials is not None:
        report["agreement_with_published"] = _agreement(rows, published_trials)
    return report


def _agreement(rows: list, published_csv: Path) -> dict[str, Any]:
    """Per-gripper share of trials whose outcome equals the authors' (matched by image and object)."""
    from grasp_eval_core.trials import read_trials

    theirs = {(r.estimator, r.scene_id, r.im_id, r.obj_id, r.gripper): r.success
              for r in read_trials(published_csv) if r.dataset == "ycbv"}
    out: dict[str, Any] = {}
    for g in sorted({r.gripper for r in rows}):
        pairs = [(r.success, theirs.get((r.estimator, r.scene_id, r.im_id, r.obj_id, g))) for r in rows
                 if r.gripper == g]
        pairs = [(a, b) for a, b in pairs if b is not None]
        out[g] = {"n": len(pairs), "agreement": sum(a == b for a, b in pairs) / max(1, len(pairs)),
                  "ours": sum(a for a, _ in pairs) / max(1, len(pairs)),
                  "published": sum(b for _, b in pairs) / max(1, len(pairs))}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="grasp-eval bench graph|paper-scale", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("which", choices=("graph", "paper-scale"))
    ap.add_argument("--workers", default=None, help="comma-separated worker counts (graph: 1,2; paper-scale: 2)")
    ap.add_argument("--pairs", type=int, default=60, help="graph: pose pairs per run (default 60)")
    ap.add_argument("--published", type=Path, help="the joyce2025 folder (paper-scale: required)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per worker count; medians are reported")
    ap.add_argument("--out", type=Path, help="write the figures as JSON")
    args = ap.parse_args(argv)
    if args.which == "paper-scale" and args.published is None:
        ap.error("paper-scale needs --published DIR (the joyce2025 folder)")
    if args.published is not None and not args.published.is_dir():
        ap.error(f"{args.published}: not a directory")
    dataset, results, what = _inputs(args.published)
    counts = [int(w) for w in (args.workers or ("1,2" if args.which == "graph" else "2")).split(",")]
    report: dict[str, Any] = {"inputs": what, "runs": []}
    published_trials = None
    if args.which == "paper-scale":
        from grasp_eval_core.published import read_published
        from grasp_eval_core.trials import write_trials

        published_trials = CACHE / "published_trials.csv"
        if not published_trials.exists():
            write_trials(published_trials, read_published(args.published))
    for rep in range(args.repeat):  # alternating, so drifting machine load hits all counts alike
        for w in counts:
            name = f"bench-{args.which}-{w}w"
            r = timed_run(dataset, results, w, name, limit=args.pairs if args.which == "graph" else 0,
                          published_trials=published_trials)
            report["runs"].append(r)
            print(f"{args.which}: {w} worker(s): {r['trials']} trials in {r['wall_s']:.1f} s wall "
                  f"({r['overall_trials_per_s']:.2f} trials/s overall, {r['steady_trials_per_s']:.2f} "
                  f"trials/s steady; first trial after {r['first_trial_after_s']:.1f} s)", flush=True)
            for g, a in (r.get("agreement_with_published") or {}).items():
                print(f"  {g}: outcome agreement with the published trials {a['agreement']:.3f} "
                      f"(n {a['n']}; success ours {a['ours']:.3f}, published {a['published']:.3f})")
    medians = {w: statistics.median(r["steady_trials_per_s"] for r in report["runs"] if r["workers"] == w)
               for w in counts}
    report["median_steady_trials_per_s"] = medians
    if len(counts) >= 2:
        base = counts[0]
        for w in counts[1:]:
            ratio = medians[w] / medians[base]
            report.setdefault("speedup", {})[w] = ratio
            print(f"{w} workers vs {base}: {ratio:.2f}x steady-state throughput (medians of "
                  f"{args.repeat}: {medians[w]:.2f} vs {medians[base]:.2f} trials/s)")
    print(f"inputs: {what}")
    if args.out:
        args.out.write_text(json.dumps(report, indent=1))
    return 0


def graph_main(argv: list[str] | None = None) -> int:
    return main(["graph", *(argv or [])])


def paper_scale_main(argv: list[str] | None = None) -> int:
    return main(["paper-scale", *(argv or [])])


if __name__ == "__main__":
    sys.exit(main())
