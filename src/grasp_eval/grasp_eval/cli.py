"""``./grasp-eval``: one entry point, one subcommand per job.

Each subcommand lives in the package that owns its concept, as a module exposing
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when their
subcommand runs, so ``--help`` stays fast and a broken optional dependency of one
command cannot break the others.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help). Order is the order shown by --help.
COMMANDS: dict[str, tuple[str, str]] = {
    "doctor": ("grasp_eval.doctor", "check the installation: versions and a real ROS 2 round trip"),
    "demo": ("grasp_eval.demo", "the main job: demo dataset, synthetic estimators, full graph, report"),
    "run": ("grasp_eval.run_graph", "evaluate results CSVs (or a live estimator) through the node graph"),
    "replay": ("grasp_eval.replay", "re-run the estimates recorded in a bag through a fresh graph"),
    "worker": ("grasp_eval.worker", "run a simulator worker that joins a graph on another machine"),
    "metrics": ("metrics_node.commands.metrics", "pose errors of a BOP results CSV against a BOP dataset"),
    "report": ("grasp_eval.report", "tables, AUCs and plots from a trials CSV or a bag"),
    "leaderboard": ("grasp_eval.leaderboard",
                    "the published estimators re-simulated (shipped); --build re-makes the file"),
    "import-published": ("pose_estimate_bridge.commands.import_published",
                         "read the paper authors' published data into a trials CSV"),
    "make-demo-dataset": ("pose_estimate_bridge.commands.make_demo_dataset",
                          "write the embedded BOP-format demo dataset (YCB-V proxies)"),
    "trial": ("mujoco_grasp_sim.commands.trial", "run one grasp trial for a GT/estimate pose pair"),
    "simulate": ("mujoco_grasp_sim.commands.simulate", "run every pose pair of a trials CSV (resumable)"),
    "validate-grasps": ("mujoco_grasp_sim.commands.validate_grasps",
                        "check every reference grasp succeeds at zero error and print its margins"),
    "plan-grasps": ("mujoco_grasp_sim.commands.plan_grasps",
                    "synthesise reference grasps from the meshes (objects without a hand-made one)"),
    "bench": ("grasp_eval.bench", "benchmarks: metrics, sim, live-burst, recorder, graph, paper-scale"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="grasp-eval",
        description="Judge 6-DoF pose estimators by simulated grasp success (ROS 2 + MuJoCo).",
        epilog="Run 'grasp-eval COMMAND --help' for the options of a command.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help"):
        parser.print_help()
        return 0 if argv else 2
    name = argv[0]
    if name not in COMMANDS:
        parser.error(f"unknown command {name!r} (see --help)")
    module_name, help_text = COMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            print(f"grasp-eval: command {name!r} is not available yet ({module_name} missing)",
                  file=sys.stderr)
            return 2
        raise
    cmd_parser = argparse.ArgumentParser(prog=f"grasp-eval {name}", description=help_text)
    module.add_arguments(cmd_parser)
    args = cmd_parser.parse_args(argv[1:])
    from grasp_eval_core.errors import InputError, one_line_warnings

    one_line_warnings()

    try:
        return int(module.run(args) or 0)
    except InputError as exc:
        print(f"grasp-eval {name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("grasp-eval: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
