"""Subcommands of ./grasp-eval owned by this package, and options shared by commands that
read BOP results files."""
from __future__ import annotations

import argparse

from grasp_eval_core.results import ORTHO_TOL


def add_results_options(parser: argparse.ArgumentParser) -> None:
    """--on-bad-row and --ortho-tol: how a results file's rows are checked."""
    parser.add_argument("--on-bad-row", choices=("error", "skip"), default="error",
                        help="a bad results row stops the command (default) or is reported and skipped")
    parser.add_argument("--ortho-tol", type=float, default=ORTHO_TOL,
                        help=f"largest max|R R^T - I| accepted (then re-orthonormalised; default {ORTHO_TOL:g})")
