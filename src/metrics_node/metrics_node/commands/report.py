"""``./grasp-eval report TRIALS.csv --out DIR``: summary CSV, tables and plots of a trials table.

Writes ``summary.csv`` (one row per estimator/dataset/object/gripper), ``tables.md`` and
``tables.tex`` (laid out like the paper's Tables I-III) and the PNG figures of
:mod:`metrics_node.plots`, then prints the Markdown tables. :func:`write_report` is the
same job for rows already in memory (e.g. read from a bag).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from grasp_eval_core.errors import InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trials", type=Path, help="trials CSV (grasp_eval_core.trials format)")
    parser.add_argument("--out", type=Path, required=True, help="output directory (created)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument("--dataset", type=Path, action="append", default=[], metavar="DIR",
                        help="BOP dataset folder of the trials (its models_info.json's diameters "
                        "give the leaderboard's MSSD recall); repeat for several datasets")
    parser.add_argument("--margins", type=Path, default=None, metavar="FILE.json",
                        help="reference-grasp margins for the tolerance table (a run's margins.json)")


def write_report(rows: Sequence[Any], out_dir: Path | str, plots: bool = True,
                 reference_grasps: Mapping[str, str] | None = None,
                 datasets: Sequence[Path | str] = (), margins: Path | str | None = None,
                 reference: Path | str | None = None,
                 board: Sequence[Any] | None = None) -> dict[str, Path]:
    """Write summary.csv, leaderboard.csv, tolerance.csv, tables.md, tables.tex and (unless
    ``plots`` is False) the PNGs.

    ``reference_grasps`` ({"OBJ GRIPPER": "hand-made" | "synthesised"}, as in run.json)
    adds to tables.md which kind of reference grasp each reported (object, gripper) used.
    ``datasets``: the BOP folders of the trials, for the leaderboard's recalls (without
    them the run's AR columns are empty). ``margins``: a margins JSON
    (:func:`metrics_node.tolerance.read_margins`) for the tolerance table. ``reference``:
    the leaderboard's reference file (default the shipped one); ``board``: the leaderboard
    rows when the caller has them already (the metrics node publishes them too).
    Returns name -> path, names ``summary``, ``leaderboard``, ``tolerance``, ``tables_md``,
    ``tables_tex`` and one per plot.
    """
    from metrics_node import leaderboard as lb
    from metrics_node import tolerance as tol
    from metrics_node.aggregate import summarize, write_summary_csv
    from metrics_node.tables import latex_tables, markdown_tables

    if not rows:
        raise InputError("no trials to report")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(rows)
    paths = {"summary": write_summary_csv(out / "summary.csv", summary)}
    if board is None:
        board = lb.run_leaderboard(rows, datasets, reference)
    paths["leaderboard"] = lb.write_leaderboard_csv(out / "leaderboard.csv", board)
    tolerance = tol.tolerance_table(rows, tol.read_margins(margins) if margins else None)
    paths["tolerance"] = tol.write_tolerance_csv(out / "tolerance.csv", tolerance)
    note = "" if datasets else "No dataset folder was given, so this run's AR is empty."
    paths["tables_md"] = out / "tables.md"
    paths["tables_md"].write_text(markdown_tables(summary)
                                  + lb.markdown_leaderboard(board, note)
                                  + tol.markdown_tolerance(tolerance)
                                  + markdown_reference_grasps(rows, reference_grasps or {}))
    paths["tables_tex"] = out / "tables.tex"
    paths["tables_tex"].write_text(latex_tables(summary))
    if plots:
        from metrics_node.plots import plot_leaderboard, plot_tolerance, write_plots

        paths.update(write_plots(rows, out))
        if board:
            paths["leaderboard_plot"] = plot_leaderboard(board, out / "leaderboard.png")
        for g in dict.fromkeys(r.gripper for r in tolerance):
            paths[f"tolerance_{g}"] = plot_tolerance(tolerance, g, out / f"tolerance_{g}.png")
    return paths


def markdown_reference_grasps(rows: Sequence[Any], kinds: Mapping[str, str]) -> str:
    """A table of the reference grasp kind of every (object, gripper) in ``rows`` that
    ``kinds`` names ("" when it names none): a synthesised grasp's success rate is that
    grasp's, not a hand-made one's."""
    cells = sorted({(r.dataset, r.obj_id, r.gripper) for r in rows
                    if f"{r.obj_id} {r.gripper}" in kinds})
    if not cells:
        return ""
    lines = ["", "## Reference grasps", "", "| dataset | object | gripper | reference grasp |",
             "| --- | --- | --- | --- |"]
    lines += [f"| {d} | {o} | {g} | {kinds[f'{o} {g}']} |" for d, o, g in cells]
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    from grasp_eval_core.trials import read_trials

    rows = read_trials(args.trials)
    paths = write_report(rows, args.out, plots=not args.no_plots, datasets=args.dataset,
                         margins=args.margins)
    sys.stdout.write(paths["tables_md"].read_text())
    n_cells = paths["summary"].read_text().count("\n") - 1
    print(f"report: {len(rows)} trials in {n_cells} cells; wrote "
          + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    no_errors = sum(r.te_mm is None for r in rows)
    no_outcome = sum(r.success is None for r in rows)
    if no_errors:
        print(f"report: {no_errors} trials have no pose errors (left out of medians and AUCs)",
              file=sys.stderr)
    if no_outcome:
        print(f"report: {no_outcome} trials have no outcome yet (left out of success rates "
              "and AUCs; see n_no_outcome in summary.csv)", file=sys.stderr)
    return 0
