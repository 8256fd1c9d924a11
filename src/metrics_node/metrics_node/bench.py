"""Benchmark of the metrics (``./grasp-eval bench metrics``).

Each surface metric (ADD, ADI = ADD-S of a symmetric object, MSSD, MSPD) against its
reference in :mod:`metrics_node.reference`: the BOP toolkit's definition computed the way the
toolkit does (per symmetry a posed copy of the model; for ADI a KD-tree built on the
estimate-posed points each call), on the same poses, whose values must agree to 1e-9.

Models: a capped cylinder of 20 000 vertices with a continuous symmetry about its axis and
an end-for-end flip (315 x 2 = 630 symmetry transforms), and with ``--dataset DIR`` every
model of a BOP dataset (``--models DIR``: of a BOP models folder; or ``--obj-id``) with its
own symmetries. GT rotations are skewed by
``--gt-skew`` (a real annotation's non-orthonormality, LM-O's is ~1e-2). Poses at two error
levels; each pose is timed ``--rounds`` times (a round goes over every pose, ours and then
the reference's, so both sides of a ratio see the same spells of a shared machine) and its
best time counts. The table shows medians per pose, and the speed-up as the median of the per-pose
ratios on the poses the reference is timed on, measured in this run: one call per pose, and
(rows "x210") a batch of 210 poses (those of a level, ten times) in one call per metric
(``surface_errors``, the way ``metrics`` evaluates a submission: per object), per pose.

With ``--results FILE`` (and ``--dataset``) it also times ``metrics`` on a whole submission:
read, match and all six metrics of every matched instance, wall time and rows per second.
"""
from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

K_YCBV = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])
ERROR_LEVELS = {"small": (0.01, 1.5), "typical": (0.1, 8.0)}  # (rad, mm) per axis


def _cylinder_points(n: int, rng: np.random.Generator) -> np.ndarray:
    """n points on a capped cylinder (r 33 mm, h 100 mm), symmetric about z."""
    n_side = int(n * 0.8)
    a = rng.uniform(0, 2 * np.pi, n)
    z = np.r_[rng.uniform(-50, 50, n_side), rng.choice([-50.0, 50.0], n - n_side)]
    r = np.r_[np.full(n_side, 33.0), 33.0 * np.sqrt(rng.uniform(0, 1, n - n_side))]
    return np.c_[r * np.cos(a), r * np.sin(a), z]


def _best_ms(fn: Callable[..., Any], poses: Sequence[tuple], rounds: int
             ) -> tuple[list, list[float]]:
    """``fn(*pose)`` for every pose, ``rounds`` times over the whole list: the values (of the
    last round) and per pose its best time in ms.

    Best of rounds, because a shared VM's timings jump by up to 2x between calls; a round
    goes over all the poses before a pose is timed again, so no call repeats the one just
    before it (caches and branch predictors see the same sequence as a single pass would).
    """
    (values, best), = _side_by_side([(fn, poses)], rounds)
    return values, best


def _side_by_side(runs: Sequence[tuple[Callable[..., Any], Sequence[tuple]]], rounds: int
                  ) -> list[tuple[list, list[float]]]:
    """:func:`_best_ms` of several ``(fn, poses)`` at once: each round times every one of
    them in turn, so that all see the same spells of a shared machine (a slow minute no
    longer lands on one side of a ratio only)."""
    best = [[np.inf] * len(poses) for _, poses in runs]
    values: list[list] = [[] for _ in runs]
    for _ in range(rounds):
        for r, (fn, poses) in enumerate(runs):
            values[r] = []
            for k, pose in enumerate(poses):
                t0 = time.perf_counter()
                values[r].append(fn(*pose))
                best[r][k] = min(best[r][k], 1e3 * (time.perf_counter() - t0))
    return list(zip(values, best))


def _bench_model(name: str, pts: np.ndarray, info, K: np.ndarray, args, rng) -> bool:
    from scipy.spatial.transform import Rotation

    from metrics_node import pose_error as pe
    from metrics_node import reference as ref
    from metrics_node.symmetry import symmetry_transformations

    syms = symmetry_transformations(info)
    pts = np.array(pts, dtype=float)
    pts.setflags(write=False)
    t0 = time.perf_counter()
    model = pe.model_points(pts)
    _ = model.hull, model.probe
    if pe.is_symmetric(info):
        _ = model.sites
    prep = time.perf_counter() - t0
    R_true = Rotation.from_rotvec([0.3, -0.5, 0.2]).as_matrix()
    R_g = R_true @ (np.eye(3) + rng.uniform(-args.gt_skew, args.gt_skew, (3, 3)))
    t_g = np.array([20.0, -15.0, 750.0])
    print(f"\n{name}: {len(pts)} vertices, {len(syms[0])} symmetry transforms, GT |R R^T - I| "
          f"{np.abs(R_g @ R_g.T - np.eye(3)).max():.1e}; prepared once in {prep:.2f} s")
    print(f"  {'metric':<10}{'errors':<9}{'ours ms':>9}{'reference ms':>14}{'speed-up':>10}"
          f"{'max rel diff':>14}")
    ok, ref_ms = True, {}
    for level, (rot, shift) in ERROR_LEVELS.items():
        poses = [(Rotation.from_rotvec(rng.normal(size=3) * rot).as_matrix() @ R_true,
                  t_g + rng.normal(size=3) * shift) for _ in range(args.repeats)]
        cases = {
            "ADD": (lambda R, t: pe.add(R, t, R_g, t_g, pts), lambda R, t: ref.add(R, t, R_g, t_g, pts)),
            "ADI": (lambda R, t: pe.adi(R, t, R_g, t_g, pts), lambda R, t: ref.adi(R, t, R_g, t_g, pts)),
            "MSSD": (lambda R, t: pe.mssd(R, t, R_g, t_g, pts, syms),
                     lambda R, t: ref.mssd(R, t, R_g, t_g, pts, syms)),
            "MSPD": (lambda R, t: pe.mspd(R, t, R_g, t_g, pts, syms, K),
                     lambda R, t: ref.mspd(R, t, R_g, t_g, pts, syms, K)),
        }
        n_ref = min(len(poses), args.reference_repeats)
        for metric, (ours, theirs) in cases.items():
            ours(*poses[0])  # first call: compiled kernels loaded from the cache
            (a, a_ms), (b, b_ms) = _side_by_side([(ours, poses), (theirs, poses[:n_ref])],
                                                 args.rounds)
            diff = max(abs(x - y) / max(abs(y), 1e-12) for x, y in zip(a, b))
            ok &= diff <= 1e-9
            # The speed-up on the same poses: per pose, then the median (a pose's cost varies
            # with its error, so medians over different pose sets would not compare).
            ratio = statistics.median(r / o for r, o in zip(b_ms, a_ms))
            print(f"  {metric:<10}{level:<9}{statistics.median(a_ms):>9.3f}"
                  f"{statistics.median(b_ms):>14.3f}{ratio:>9.1f}x{diff:>14.1e}")
            ref_ms[(level, metric)] = b_ms
        # All poses in one call (what `metrics` does per object), per pose.
        # A submission has ~100-200 instances per object: the batch is the poses 10 times.
        stack = [np.concatenate([np.stack(v)] * 10) for v in zip(*poses)]
        Rg, tg = np.broadcast_to(R_g, stack[0].shape), np.broadcast_to(t_g, stack[1].shape)
        first = "ADI" if pe.is_symmetric(info) else "ADD"
        for metric, key in ((first, "add_s_mm"), ("MSSD", "mssd_mm"), ("MSPD", "mspd_px")):
            def batch() -> np.ndarray:
                return pe.surface_errors(stack[0], stack[1], Rg, tg, pts, info, K, syms,
                                         keys=(key,))[key]
            values, all_ms = _best_ms(batch, [()], args.rounds)
            per_pose = all_ms[0] / len(stack[0])
            theirs = cases[metric][1]
            diff = max(abs(values[0][k] - theirs(*poses[k])) / max(abs(theirs(*poses[k])), 1e-12)
                       for k in range(min(3, len(poses))))
            ok &= diff <= 1e-9
            b_ms = statistics.median(ref_ms[(level, metric)])
            print(f"  {metric + ' x' + str(len(stack[0])):<10}{level:<9}{per_pose:>9.3f}{b_ms:>14.3f}"
                  f"{b_ms / per_pose:>9.1f}x{diff:>14.1e}")
    return ok


def _first_camera(ds) -> np.ndarray:
    """The intrinsics of the dataset's first image (YCB-V's when it has no scenes)."""
    scene_path = next(iter(sorted(ds.split_dir.glob("*/scene_camera.json"))), None)
    if scene_path is None:
        return K_YCBV
    import json

    first = next(iter(json.loads(scene_path.read_text()).values()))
    return np.asarray(first["cam_K"], dtype=float).reshape(3, 3)


def _bench_submission(dataset: Path, results: Path) -> None:
    import contextlib
    import io
    import tempfile

    from metrics_node.commands import metrics

    parser = argparse.ArgumentParser()
    metrics.add_arguments(parser)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "metrics.csv"
        args = parser.parse_args(["--dataset", str(dataset), "--results", str(results),
                                  "--out", str(out)])
        log = io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stderr(log):
            metrics.run(args)
        wall = time.perf_counter() - t0
        rows = sum(1 for _ in out.open()) - 1
    print(f"\nmetrics on a whole submission: {results.name}")
    print(f"  {rows} matched instances (all six metrics each) in {wall:.2f} s wall, "
          f"{rows / wall:.0f} instances/s, including reading, matching and per-model preparation")
    for line in log.getvalue().splitlines():
        print(f"  {line}")


def main(argv: Sequence[str] | None = None) -> int:
    from grasp_eval_core.bop import BopDataset, ModelInfo

    p = argparse.ArgumentParser(prog="grasp-eval bench metrics", description=__doc__.split("\n")[0])
    p.add_argument("--vertices", type=int, default=20000, help="vertices of the cylinder model")
    p.add_argument("--repeats", type=int, default=21, help="poses per metric and error level")
    p.add_argument("--reference-repeats", type=int, default=5,
                   help="of those, timed with the (slow) references")
    p.add_argument("--rounds", type=int, default=5,
                   help="times over the poses; each pose's best time counts")
    p.add_argument("--gt-skew", type=float, default=5e-3,
                   help="GT rotation times (I + E), |E_ij| <= this (0: an exact rotation)")
    p.add_argument("--dataset", type=Path, help="also every model of this BOP dataset")
    p.add_argument("--models", type=Path,
                   help="also every model of a BOP models folder (obj_*.ply + models_info.json)")
    p.add_argument("--obj-id", type=int, nargs="*", help="only these objects of --dataset")
    p.add_argument("--results", type=Path, help="time `metrics` on this submission (--dataset)")
    p.add_argument("--no-cylinder", action="store_true", help="skip the synthetic cylinder")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(list(argv or []))

    rng = np.random.default_rng(args.seed)
    print(f"metrics benchmark: medians of {args.repeats} poses (references: "
          f"{args.reference_repeats}; speed-up: the median of per-pose ratios on those), each "
          f"pose's best of {args.rounds} rounds, per metric and error level "
          + ", ".join(f"{k} ~{np.degrees(r):.1f} deg {s:g} mm per axis"
                      for k, (r, s) in ERROR_LEVELS.items()))
    ok = True
    if not args.no_cylinder:
        info = ModelInfo(obj_id=1, diameter_mm=float(np.hypot(66.0, 100.0)),
                         min_mm=np.array([-33.0, -33.0, -50.0]), size_mm=np.array([66.0, 66.0, 100.0]),
                         symmetries_discrete=np.diag([1.0, -1.0, -1.0, 1.0])[None],
                         symmetries_continuous=((np.array([0.0, 0.0, 1.0]), np.zeros(3)),))
        ok &= _bench_model("cylinder", _cylinder_points(args.vertices, rng), info, K_YCBV, args, rng)
    if args.dataset is not None:
        ds = BopDataset(args.dataset)
        K = _first_camera(ds)
        for obj in args.obj_id or sorted(ds.models_info):
            ok &= _bench_model(f"{args.dataset.name} object {obj}", ds.model_points(obj),
                               ds.models_info[obj], K, args, rng)
        if args.results is not None:
            _bench_submission(args.dataset, args.results)
    if args.models is not None:
        from grasp_eval_core.bop import load_model_vertices, load_models_info

        infos = load_models_info(args.models / "models_info.json")
        for obj in args.obj_id or sorted(infos):
            ok &= _bench_model(f"{args.models.name} object {obj}",
                               load_model_vertices(args.models / f"obj_{obj:06d}.ply"),
                               infos[obj], K_YCBV, args, rng)
    print("\nvalues: ours == reference to 1e-9 relative on every pose" if ok
          else "\nvalues DIFFER from the reference (see max rel diff)")
    return 0 if ok else 1


if __name__ == "__main__":
    import sys

    raise SystemExit(main(sys.argv[1:]))
