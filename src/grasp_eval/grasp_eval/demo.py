"""``grasp-eval demo``: the main job (placeholder until the node graph lands: runs doctor)."""
from __future__ import annotations

import argparse

from grasp_eval import doctor


def add_arguments(parser: argparse.ArgumentParser) -> None:
    doctor.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    return doctor.run(args)
