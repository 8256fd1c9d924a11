"""The command line shared by the simulator's checks against published data
(large_error.py, error_bins.py): the same inputs, a JSON report, its tables in Markdown."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Callable

from grasp_eval_core.errors import InputError


def parser(prog: str, doc: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python -m {prog}", description=doc.split("\n")[0])
    p.add_argument("--published", type=Path, help="the authors' published data (joyce2025)")
    p.add_argument("--dataset", default="ycbv", choices=("ycbv", "lmo"))
    p.add_argument("--dataset-dir", type=Path, help="a BOP folder with the dataset's real models")
    p.add_argument("--out", type=Path, help="the JSON report (trials beside it: OUT.trials.jsonl)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--config", type=Path, help="YAML overrides of the simulator (keys sim, gripper, "
                   "objects, as in the calibration's --config): a candidate configuration checked "
                   "instead of the shipped one")
    p.add_argument("--markdown", type=Path, help="print the tables of an earlier --out file")
    return p


def overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The --config file's overrides ({} without one); a bad file or key raises InputError
    naming it."""
    if args.config is None:
        return {}
    from mujoco_grasp_sim import config as cfg
    from mujoco_grasp_sim.calibration import config_settings

    over = cfg.load_yaml(args.config)
    config_settings(over, str(args.config))
    return over


def grippers(text: str) -> tuple[str, ...]:
    """A comma-separated --gripper list; InputError naming an unknown one."""
    from mujoco_grasp_sim import config as cfg

    names = tuple(dict.fromkeys(g.strip() for g in text.split(",") if g.strip()))
    if not names:
        raise InputError(f"--gripper: expected {' and/or '.join(cfg.GRIPPERS)}, got {text!r}")
    for g in names:
        cfg.check_gripper(g)
    return names


def object_ids(text: str) -> set[int]:
    """A comma-separated --objects list of ids ({}: every object); InputError if not ids."""
    try:
        return {int(o) for o in text.split(",") if o.strip()}
    except ValueError:
        raise InputError(f"--objects: expected comma-separated ids, got {text!r}") from None


def run(p: argparse.ArgumentParser, args: argparse.Namespace, name: str,
        compute: Callable[[], dict[str, Any]], markdown: Callable[[dict[str, Any]], str]) -> int:
    """--markdown FILE: print an earlier report's tables; otherwise compute the report, write
    it to --out and print its tables. Bad input: one line, exit 2; a simulator process
    that died: one line, exit 1 (the finished trials are kept for the next run)."""
    from mujoco_grasp_sim.calibration import SimulatorProcessDied, report_markdown

    if args.markdown:
        try:
            print(report_markdown(args.markdown, markdown), end="")
        except InputError as exc:
            print(f"{name}: error: {exc}", file=sys.stderr)
            return 2
        return 0
    if not (args.published and args.dataset_dir and args.out):
        p.error("--published, --dataset-dir and --out are required (or --markdown FILE)")
    try:
        report = compute()
        args.out.write_text(json.dumps(report, indent=1))
    except (InputError, OSError) as exc:  # OSError: --out cannot be written, say
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except SimulatorProcessDied as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 1
    print(markdown(report), end="")
    return 0
