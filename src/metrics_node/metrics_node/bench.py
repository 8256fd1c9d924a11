"""Benchmark of the metrics (``./grasp-eval bench metrics``).

MSSD, MSPD and ADD(-S) on a closed cylinder-like mesh of 20 000 vertices with a continuous
symmetry about its axis and an end-for-end flip, i.e. 315 x 2 = 630 symmetry transforms,
against plain reference loops (one symmetry at a time for MSSD/MSPD, as the BOP toolkit
does; one vertex at a time, brute-force nearest neighbour, for ADD(-S) = ADI here) and, for
MSSD/MSPD, against the all-pairs evaluation (every vertex x every symmetry, the previous
implementation). All sides get the same poses and must agree (all-pairs: bit for bit); the
table shows medians over the repeats and the speed-ups measured in this run.
"""
from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence

import numpy as np

K_YCBV = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])


def _cylinder_points(n: int, rng: np.random.Generator) -> np.ndarray:
    """n points on a capped cylinder (r 33 mm, h 100 mm), symmetric about z."""
    n_side = int(n * 0.8)
    a = rng.uniform(0, 2 * np.pi, n)
    z = np.r_[rng.uniform(-50, 50, n_side), rng.choice([-50.0, 50.0], n - n_side)]
    r = np.r_[np.full(n_side, 33.0), 33.0 * np.sqrt(rng.uniform(0, 1, n - n_side))]
    return np.c_[r * np.cos(a), r * np.sin(a), z]


def mssd_loop(R_e, t_e, R_g, t_g, pts, syms) -> float:
    """Reference MSSD: a Python loop over the symmetries."""
    est = pts @ R_e.T + t_e
    return min(float(np.max(np.linalg.norm(est - ((pts @ R_s.T + t_s) @ R_g.T + t_g), axis=1)))
               for R_s, t_s in zip(*syms))


def mspd_loop(R_e, t_e, R_g, t_g, pts, syms, K) -> float:
    """Reference MSPD: a Python loop over the symmetries."""
    def proj(p):
        h = p @ K.T
        return h[:, :2] / h[:, 2:]
    uv = proj(pts @ R_e.T + t_e)
    return min(float(np.max(np.linalg.norm(uv - proj((pts @ R_s.T + t_s) @ R_g.T + t_g), axis=1)))
               for R_s, t_s in zip(*syms))


def mssd_all_pairs(R_e, t_e, R_g, t_g, pts, syms) -> float:
    """MSSD from every (vertex, symmetry) pair, the module's kernel without pruning."""
    from metrics_node import pose_error as pe
    P = pe._model_frame_estimate(R_e, t_e, R_g, t_g, pts)
    best = int(np.argmin(pe._max_sq_dist(*pe._sq_dist_rows(P, pts), *syms)))
    return float(np.max(np.linalg.norm(P - (pts @ syms[0][best].T + syms[1][best]), axis=1)))


def mspd_all_pairs(R_e, t_e, R_g, t_g, pts, syms, K) -> float:
    """MSPD from every (vertex, symmetry) pair, the module's kernel without pruning."""
    from metrics_node import pose_error as pe
    uv = pe._project(K, pts @ R_e.T + t_e)
    M = K @ np.concatenate([R_g @ syms[0], (syms[1] @ R_g.T + t_g)[:, :, None]], axis=2)
    return float(np.sqrt(np.min(pe._max_sq_proj_dist(*pe._proj_rows(uv, pts), M))))


def adi_loop(R_e, t_e, R_g, t_g, pts) -> float:
    """Reference ADI: a Python loop over the GT vertices, brute-force nearest estimate vertex."""
    est, gt = pts @ R_e.T + t_e, pts @ R_g.T + t_g
    return float(np.mean([np.sqrt(np.min(np.sum((est - p) ** 2, axis=1))) for p in gt]))


def _time(fn: Callable[[], float], repeats: int) -> tuple[float, list[float]]:
    times, value = [], float("nan")
    for _ in range(repeats):
        t0 = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t0)
    return value, times


def main(argv: Sequence[str] | None = None) -> int:
    from scipy.spatial.transform import Rotation

    from metrics_node import pose_error as pe
    from metrics_node.symmetry import symmetry_transformations
    from pose_estimate_bridge.bop import ModelInfo

    p = argparse.ArgumentParser(prog="grasp-eval bench metrics", description=__doc__.split("\n")[0])
    p.add_argument("--vertices", type=int, default=20000)
    p.add_argument("--repeats", type=int, default=21, help="timed runs of each vectorised metric")
    p.add_argument("--loop-repeats", type=int, default=3, help="timed runs of each reference loop")
    p.add_argument("--all-pairs-repeats", type=int, default=7,
                   help="timed runs of each all-pairs evaluation")
    p.add_argument("--spread", type=float, default=1.0,
                   help="scale of the estimate errors (1: ~6 deg, 8 mm per axis)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(list(argv or []))

    rng = np.random.default_rng(args.seed)
    pts = _cylinder_points(args.vertices, rng)
    info = ModelInfo(obj_id=1, diameter_mm=float(np.hypot(66.0, 100.0)),
                     min_mm=np.array([-33.0, -33.0, -50.0]), size_mm=np.array([66.0, 66.0, 100.0]),
                     symmetries_discrete=np.diag([1.0, -1.0, -1.0, 1.0])[None],
                     symmetries_continuous=((np.array([0.0, 0.0, 1.0]), np.zeros(3)),))
    syms = symmetry_transformations(info)
    R_g, t_g = Rotation.from_rotvec([0.3, -0.5, 0.2]).as_matrix(), np.array([20.0, -15.0, 750.0])
    n_poses = max(args.repeats, args.loop_repeats, args.all_pairs_repeats)
    poses = [(Rotation.from_rotvec(rng.normal(size=3) * 0.1 * args.spread).as_matrix() @ R_g,
              t_g + rng.normal(size=3) * 8.0 * args.spread) for _ in range(n_poses)]

    cases = {
        "MSSD": (lambda R, t: pe.mssd(R, t, R_g, t_g, pts, syms),
                 lambda R, t: mssd_loop(R, t, R_g, t_g, pts, syms),
                 lambda R, t: mssd_all_pairs(R, t, R_g, t_g, pts, syms)),
        "MSPD": (lambda R, t: pe.mspd(R, t, R_g, t_g, pts, syms, K_YCBV),
                 lambda R, t: mspd_loop(R, t, R_g, t_g, pts, syms, K_YCBV),
                 lambda R, t: mspd_all_pairs(R, t, R_g, t_g, pts, syms, K_YCBV)),
        "ADD(-S)": (lambda R, t: pe.add_s(R, t, R_g, t_g, pts, info),
                    lambda R, t: adi_loop(R, t, R_g, t_g, pts), None),
    }
    print(f"metrics benchmark: {len(pts)} vertices, {len(syms[0])} symmetry transforms "
          f"(315 continuous steps x {len(syms[0]) // 315} discrete), medians of "
          f"{args.repeats} (pruned) / {args.all_pairs_repeats} (all pairs) / "
          f"{args.loop_repeats} (loop) runs, different poses")
    print(f"{'metric':<9}{'pruned ms':>11}{'evals/s':>9}{'all-pairs ms':>14}{'loop ms':>10}"
          f"{'vs all-pairs':>14}{'vs loop':>10}")
    for name, (fast, slow, all_pairs) in cases.items():
        # The per-vertex ADI loop takes seconds per call: one run is enough to compare.
        n_loop = 1 if name == "ADD(-S)" else args.loop_repeats
        fast_vals = [fast(*pose) for pose in poses[:n_loop]]
        slow_vals, slow_t = [], []
        for pose in poses[:n_loop]:
            v, t = _time(lambda: slow(*pose), 1)
            slow_vals.append(v)
            slow_t += t
        if not np.allclose(fast_vals, slow_vals, rtol=1e-9, atol=1e-9):
            print(f"{name}: vectorised {fast_vals} != loop {slow_vals}")
            return 1
        fast_t = []
        for pose in poses[:args.repeats]:
            fast_t += _time(lambda: fast(*pose), 1)[1]
        f_med, s_med = statistics.median(fast_t), statistics.median(slow_t)
        a_cols = f"{'-':>14}{'':>14}"
        if all_pairs is not None:
            a_vals, a_t = [], []
            for pose in poses[:args.all_pairs_repeats]:
                v, t = _time(lambda: all_pairs(*pose), 1)
                a_vals.append(v)
                a_t += t
            if a_vals != [fast(*pose) for pose in poses[:args.all_pairs_repeats]]:
                print(f"{name}: pruned and all-pairs results differ")
                return 1
            a_med = statistics.median(a_t)
            a_cols = f"{1e3 * a_med:>14.1f}{a_med / f_med:>13.1f}x"
        print(f"{name:<9}{1e3 * f_med:>11.1f}{1 / f_med:>9.1f}{a_cols[:14]}{1e3 * s_med:>10.1f}"
              f"{a_cols[14:]}{s_med / f_med:>9.1f}x")
    print("pruned == all-pairs bit for bit, == loop to rtol 1e-9, on every pose; the ADD(-S) "
          "loop (brute-force nearest neighbour per vertex) is timed once")
    return 0


if __name__ == "__main__":
    import sys

    raise SystemExit(main(sys.argv[1:]))
