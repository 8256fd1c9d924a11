"""``grasp-eval demo`` (what ``make demo`` runs): the whole method on the embedded data.

1. makes the embedded demo dataset once (BOP format, the seven YCB-V study objects as
   proxy solids) and re-uses it afterwards;
2. writes three synthetic estimators' BOP results files (grasp_eval_core.synthetic:
   paper-like errors, mostly along the viewing ray, a tail of gross errors);
3. runs the full node graph on them with both grippers, records the bag, writes the report;
4. prints where everything is and how to open the bag in Foxglove.
"""
from __future__ import annotations

import argparse
import shutil
import sys
from datetime import datetime, timezone
from pathlib import Path

from pose_estimate_bridge.params import BridgeParams, DatasetSourceParams, LiveSourceParams

from .graph import Proc
from .run_graph import (REPO_ROOT, add_graph_arguments, bridge_inputs, parse_grippers, run_dir_for,
                        run_graph, run_live)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "out" / "demo",
                        help="where the demo dataset, results files and report go (default out/demo)")
    parser.add_argument("--scenes", type=int, default=3, help="demo dataset scenes (default 3)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the demo dataset and of the synthetic estimators (default 0)")
    parser.add_argument("--min-visib", type=float, default=BridgeParams.min_visib,
                        help="skip GT instances less visible than this "
                             f"(default {BridgeParams.min_visib:g}, as the paper)")
    parser.add_argument("--live", action="store_true",
                        help="feed the graph live: the bridge plays the frames and the synthetic "
                             "estimator runs as a separate process publishing PoseStamped")
    parser.add_argument("--fps", type=float, default=4.0, help="frames per second in --live mode")
    parser.add_argument("--profile", default="densepose",
                        help="error statistics of the live estimator (default densepose)")
    add_graph_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.demo_dataset import make_demo_dataset
    from grasp_eval_core.synthetic import DEMO_PROFILES, write_synthetic_results

    grippers = parse_grippers(args.gripper)
    out: Path = args.out.resolve()
    dataset_dir = out / "dataset" / "ycbv"
    stamp = out / "dataset" / f".made-seed{args.seed}-scenes{args.scenes}"
    if not stamp.exists():
        if dataset_dir.exists():
            shutil.rmtree(dataset_dir)
        print(f"demo: making the demo dataset in {dataset_dir}", file=sys.stderr)
        make_demo_dataset(out / "dataset", seed=args.seed, n_scenes=args.scenes)
        stamp.touch()
    dataset = BopDataset(dataset_dir)
    results = write_synthetic_results(dataset, out / "results", seed=args.seed)
    print("demo: synthetic estimators " + ", ".join(p.name for p in DEMO_PROFILES)
          + f" -> {out / 'results'}", file=sys.stderr)
    if not args.bag and not args.resume:
        args.bag = datetime.now(timezone.utc).strftime("demo-%Y%m%d-%H%M%S")
    info = {"demo": {"profiles": [p.__dict__ for p in DEMO_PROFILES]}}
    if args.live:
        code, run_dir = _run_live_demo(args, grippers, dataset, info)
    else:
        source = DatasetSourceParams(results=tuple(str(r) for r in results))
        run_id, run_dir = run_dir_for(args, bridge_inputs(source, dataset_dir, args.min_visib), grippers)
        code = run_graph(args, run_id, run_dir, grippers, source=source, min_visib=args.min_visib,
                         dataset=dataset_dir, extra_info=info)
    if (run_dir / "report").exists():
        shutil.copytree(run_dir / "report", out / "report", dirs_exist_ok=True)
    print(f"""
demo: done. What is where:
  dataset (BOP format)     {dataset_dir}
  estimator results (BOP)  {out / 'results'}
  bag (rosbag2 + MCAP)     {run_dir}
  trials table             {run_dir / 'trials.csv'}
  report                   {out / 'report'}  (tables.md, summary.csv, *.png)
Open the bag in Foxglove: File > Open local file(s) > {run_dir}/{run_dir.name}_0.mcap, then
Layout > Import from file > {REPO_ROOT / 'src/grasp_eval/grasp_eval/foxglove/grasp_eval_layout.json'}""",
          file=sys.stderr)
    return code


def _run_live_demo(args: argparse.Namespace, grippers: list[str], dataset, info: dict) -> tuple[int, Path]:
    """The live graph with the example estimator as a separate process: one PoseStamped topic
    per object, the way DOPE publishes, with a synthetic estimator's error statistics."""
    specs = [f"/demo_estimator/pose_obj{o}={o}" for o in dataset.obj_ids()]
    estimator = Proc("demo_live_estimator", "pose_estimate_bridge.example_estimator", {},
                     ros_args=False,
                     extra_args=["--dataset", str(dataset.root), "--fps", str(args.fps),
                                 "--profile", args.profile, "--seed", str(args.seed),
                                 *[a for spec in specs for a in ("--object", spec)]])
    args.dataset, args.estimate_topic, args.estimator = Path(dataset.root), specs, f"live-{args.profile}"
    live = LiveSourceParams()  # the live bridge's own defaults, but for the fps
    args.frames, args.max_frames, args.late_after, args.grace = (
        live.frames, live.max_frames, live.late_after_s, live.grace_s)
    args.camera_frame = live.camera_frame
    return run_live(args, grippers, extra_procs=[estimator], extra_info=info)
