"""``grasp-eval report (TRIALS.csv | bags/<run>) --out DIR``: tables, AUCs and plots.

A trials CSV goes straight to metrics_node's report; a run directory (or bag) is first
turned back into its trials table from the recorded messages alone.
"""
from __future__ import annotations

import argparse
import sys

from metrics_node.commands import report as trials_report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    trials_report.add_arguments(parser)
    for action in parser._actions:  # same options, broader first argument
        if action.dest == "trials":
            action.help = "trials CSV, or a run directory bags/<run> (or a bag directory)"


def run(args: argparse.Namespace) -> int:
    if not args.trials.is_dir():
        return trials_report.run(args)
    from .bag_trials import trials_from_bag

    rows = trials_from_bag(args.trials)
    datasets, margins = args.dataset, args.margins
    run_json = args.trials / "run.json"  # a run directory knows its dataset and margins
    if run_json.is_file():
        import json
        from pathlib import Path

        from metrics_node.tolerance import MARGINS_FILE

        info = json.loads(run_json.read_text())
        if not datasets and info.get("dataset") and Path(info["dataset"]).is_dir():
            datasets = [Path(info["dataset"])]
        if margins is None and (args.trials / MARGINS_FILE).is_file():
            margins = args.trials / MARGINS_FILE
    paths = trials_report.write_report(rows, args.out, plots=not args.no_plots,
                                       datasets=datasets, margins=margins)
    sys.stdout.write(paths["tables_md"].read_text())
    print(f"report: {len(rows)} trials from the bag of {args.trials}; wrote "
          + ", ".join(str(p) for p in paths.values()), file=sys.stderr)
    return 0
