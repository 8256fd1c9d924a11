"""How far a reference grasp tolerates error: offsets and turns of the planned hand pose.

A margin along (or about) one hand axis is the largest error that still succeeds, found by
bisection between 0 (success, checked first) and a bound; it assumes success is monotonic
in the error along that one direction, which holds near a good grasp but not everywhere,
so it is a robustness indicator, not a guarantee.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from grasp_eval_core.se3 import inv_T, make_T

AXES = ("x", "y", "z")
# The bisection's bounds and steps: grasp_margins' defaults, validate-grasps' and a run's.
MAX_OFFSET_M = 0.06
MAX_ANGLE_RAD = float(np.radians(45.0))
ITERATIONS = 5


def estimate_for_hand_error(runner: Any, grasp: Any, offset_hand: Any = (0, 0, 0),
                            rotvec_hand: Any = (0, 0, 0)) -> tuple[np.ndarray, np.ndarray]:
    """(T_gt, T_est) whose plan is the reference grasp ``grasp`` moved by ``offset_hand``
    (m, hand axes) and turned by ``rotvec_hand`` (rad, hand axes, about the grasp centre)."""
    scene, _ = runner.scene(grasp.obj_id)
    C = scene.obj.canonical_pose
    hand = grasp.hand_in_sim(C)
    tcp = hand @ make_T(np.eye(3), [0.0, 0.0, scene.gripper.tcp_offset])
    R = Rotation.from_rotvec(np.asarray(rotvec_hand, float)).as_matrix()
    # delta_sim in the hand's grasp-centre frame: translate, then turn about the centre.
    delta_sim = tcp @ make_T(R, np.asarray(offset_hand, float)) @ inv_T(tcp)
    delta_obj = inv_T(C) @ delta_sim @ C
    return np.eye(4), delta_obj  # T_gt = identity: T_est = delta_obj (eq. 2)


def succeeds(runner: Any, grasp: Any, offset: Any = (0, 0, 0), rotvec: Any = (0, 0, 0)) -> bool:
    """Does the trial of ``grasp`` with the hand moved by ``offset`` and turned by ``rotvec``
    (hand axes) succeed?"""
    T_gt, T_est = estimate_for_hand_error(runner, grasp, offset, rotvec)
    return bool(runner.run(grasp, T_gt, T_est).success)


def bisect_margin(ok: Any, bound: float, iterations: int) -> float:
    """Largest x in [0, bound] with ok(x) (ok(0) assumed), by bisection; bound if ok(bound)."""
    if ok(bound):
        return bound
    lo, hi = 0.0, bound
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def grasp_margins(runner: Any, grasp: Any, max_offset: float = MAX_OFFSET_M,
                  max_angle: float = MAX_ANGLE_RAD, iterations: int = ITERATIONS) -> dict[str, float]:
    """Margins per hand axis and sign: offsets in m, rotations in rad."""
    out: dict[str, float] = {}
    for i, axis in enumerate(AXES):
        for sign in (1.0, -1.0):
            e = np.zeros(3)
            e[i] = sign
            tag = "+" if sign > 0 else "-"
            out[f"offset_{tag}{axis}_m"] = bisect_margin(
                lambda d: succeeds(runner, grasp, offset=e * d), max_offset, iterations)
            out[f"turn_{tag}{axis}_rad"] = bisect_margin(
                lambda a: succeeds(runner, grasp, rotvec=e * a), max_angle, iterations)
    return out


# -- margins of a run's reference grasps, cached ---------------------------------------------
def _cache_key(simulator: str, mesh: str, grasp: Any, obj_id: int, gripper: str) -> str:
    """What a grasp's margins depend on: the simulator (fingerprint), the mesh (sha256), the
    grasp and the bisection's bounds."""
    import hashlib
    import json

    g = grasp
    text = json.dumps([simulator, mesh, obj_id, gripper,
                       np.round(g.T_obj_hand, 9).tolist(), g.standoff, g.close_ctrl, g.lift,
                       g.infeasible, MAX_OFFSET_M, MAX_ANGLE_RAD, ITERATIONS])
    return hashlib.sha256(text.encode()).hexdigest()


def _measure(task: tuple[str, int, str, str]) -> tuple[int, str, dict[str, float] | None]:
    """One (object, gripper): its margins, or None when the grasp has none (infeasible, or
    failing at zero error); written to the cache file ``task[3]``."""
    import json
    from pathlib import Path

    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.errors import one_line_warnings

    from .grasp_source import runner_and_grasps

    one_line_warnings()
    dataset_dir, obj_id, gripper, cache_file = task
    runner, grasps = runner_and_grasps(BopDataset(Path(dataset_dir), models_only=True), gripper)
    grasp = grasps.get(obj_id)
    margins = None
    if not grasp.infeasible and succeeds(runner, grasp):
        margins = grasp_margins(runner, grasp, MAX_OFFSET_M, MAX_ANGLE_RAD, ITERATIONS)
    path = Path(cache_file)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"margins": margins}))
    tmp.replace(path)  # whole or absent, also when interrupted
    return obj_id, gripper, margins


def run_margins(dataset_dir: Any, obj_ids: Any, grippers: Any, jobs: int = 1,
                cache: Any = None, on_measure: Any = None) -> dict[tuple[str, int, str], dict[str, float]]:
    """Margins of the reference grasps of a run's (object, gripper) cells, keyed
    (dataset, obj_id, gripper); cells without margins (infeasible grasp, failing at zero
    error) are left out. Measured ones are cached (``cache``/margins/), so a run measures
    each grasp once for as long as the simulator, the mesh and the grasp stay the same.
    ``on_measure(n)`` is called before ``n`` uncached grasps are measured."""
    import json
    import multiprocessing as mp
    from pathlib import Path

    from grasp_eval_core.bop import BopDataset

    import hashlib

    from .config import cache_dir
    from .fingerprint import simulation_fingerprint
    from .grasp_source import runner_and_grasps

    dataset = BopDataset(Path(dataset_dir), models_only=True)
    folder = cache_dir(cache) / "margins"
    out: dict[tuple[str, int, str], dict[str, float]] = {}
    todo = []
    simulator = simulation_fingerprint()  # once a run: it parses the trial code
    objects = sorted({int(o) for o in obj_ids})
    meshes = {o: hashlib.sha256(dataset.model_path(o).read_bytes()).hexdigest() for o in objects}
    for gripper in grippers:
        _, grasps = runner_and_grasps(dataset, gripper)
        for obj_id in objects:
            key = _cache_key(simulator, meshes[obj_id], grasps.get(obj_id), obj_id, gripper)
            path = folder / f"{key}.json"
            if path.is_file():
                margins = json.loads(path.read_text())["margins"]
                if margins:
                    out[(dataset.name, obj_id, gripper)] = margins
            else:
                todo.append((str(dataset_dir), obj_id, gripper, str(path)))
    if todo and on_measure:
        on_measure(len(todo))
    if jobs > 1 and len(todo) > 1:
        with mp.get_context("spawn").Pool(min(jobs, len(todo))) as pool:
            done = pool.map(_measure, todo, chunksize=1)
    else:
        done = [_measure(t) for t in todo]
    out.update({(dataset.name, o, g): m for o, g, m in done if m})
    return dict(sorted(out.items()))
