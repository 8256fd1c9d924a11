"""Can a run simulate these objects of this dataset with these grippers? Asked before a run
dispatches anything, so a problem is one clear line up front rather than every trial
failing inside a worker.

Any BOP dataset can be simulated: an object without physical parameters in
objects/<dataset>.yaml gets object_defaults.yaml's, and one without a hand-made reference
grasp (reference_grasps/<dataset>.yaml) a grasp synthesised from its mesh
(grasp_synthesis.py). Each such object gets one notice line saying which it uses. With the
dataset folder given, the slow one-off work is done here, once, so that the simulator
workers find it in the cache: the convex decomposition (CoACD) of every object whose parts
are not cached yet, in parallel processes, then the missing grasps. Why not in the workers:
there, two workers given pose pairs of one object decompose it both at once, a mesh that
cannot be built fails every one of its trials, and a cold LM-O run showed no progress for
its first minutes."""
from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Callable

from concurrent.futures import ProcessPoolExecutor, as_completed

from grasp_eval_core import errors
from grasp_eval_core.errors import InputError

from . import config
from .objects import has_object_entry
from .plan import load_reference_grasps
from .trial import param_set_name

# The kinds of reference grasp a cell's trials use (run.json, the report, `trial`).
HAND_MADE, SYNTHESISED = "hand-made", "synthesised"


def grasp_kinds(dataset_name: str, obj_ids: Iterable[int], grippers: Sequence[str],
                hand_made: bool = True) -> dict[tuple[int, str], str]:
    """(obj_id, gripper) -> "hand-made" or "synthesised": the reference grasp the trials use
    (every one synthesised when the hand-made grasps are not used)."""
    params = param_set_name(dataset_name)
    tcp = {g: float(config.gripper_params(g).tcp_offset_m) for g in grippers}
    grasps = load_reference_grasps(params, tcp) if hand_made else {}
    return {(o, g): HAND_MADE if (o, g) in grasps else SYNTHESISED
            for o in sorted({int(o) for o in obj_ids}) for g in grippers}


def check_can_simulate(dataset_name: str, obj_ids: Iterable[int], grippers: Sequence[str], *,
                       dataset_dir: Path | None = None,
                       notice: Callable[[str], None] | None = None, jobs: int = 1,
                       hand_made: bool = True) -> str:
    """The parameter set the simulator will use. InputError for an unknown gripper or, with
    ``dataset_dir``, an object the dataset has no model of. Notices (stderr by default) name
    each object that uses default physical parameters or a synthesised grasp; with
    ``dataset_dir`` the collision parts missing from the cache are computed (``jobs``
    processes) and the synthesised grasps planned (or read from the cache) here.
    ``hand_made`` false: the trials use no hand-made grasp (every cell is synthesised)."""
    say = notice or errors.notice
    for g in grippers:
        config.check_gripper(g)
    params = param_set_name(dataset_name)
    objects = sorted({int(o) for o in obj_ids})
    dataset: Any = None
    if dataset_dir is not None:
        from grasp_eval_core.bop import BopDataset

        dataset = BopDataset(dataset_dir, models_only=True)
        missing = [o for o in objects if o not in dataset.models_info]
        if missing:
            raise InputError(f"cannot simulate dataset {dataset_name!r}: "
                             + _objects(missing, "no model") + " in its models/ "
                             "(models_info.json); leave those objects out of the inputs",
                             source=dataset_dir)
    from .objects import dataset_params_file

    objects_file = (f"objects/{params}.yaml" if dataset_params_file(params) is not None
                    else f"objects/ (no file for dataset {dataset_name!r})")
    grasps_file = (f"reference_grasps/{params}.yaml" if (config.PACKAGE_DIR / "reference_grasps"
                                                        / f"{params}.yaml").is_file()
                   else f"reference_grasps/ (no file for dataset {dataset_name!r})")
    defaults = [o for o in objects if not has_object_entry(params, o)]
    if defaults:
        d = config.object_defaults()
        say(f"{_objects(defaults, 'no physical parameters')} in {objects_file}: using "
            f"object_defaults.yaml (density {d['density_kg_m3']} kg/m^3, friction "
            f"{d['friction'][0]}, the mesh's most stable resting pose)")
    if dataset is not None:
        prepare_collision_parts(dataset, params, objects, jobs=jobs, notice=say)
    kinds = grasp_kinds(dataset_name, objects, grippers, hand_made)
    for g in grippers:
        synth = [o for o in objects if kinds[(o, g)] == SYNTHESISED]
        if not synth:
            continue
        where = (f"in {grasps_file}" if hand_made else "used (hand_made_grasps: false)")
        say(f"{_objects(synth, 'no hand-made reference grasp')} for the {g} gripper "
            f"{where}: using grasps synthesised from the mesh"
            + ("" if dataset is None else " (planned now if not cached)"))
        if dataset is not None:
            from .grasp_source import GraspSource, GraspSourceSettings
            from .grasp_synthesis import plan_objects
            from .trial import TrialRunner, TrialSettings

            grasps = GraspSource(TrialRunner(dataset, g, TrialSettings(param_set=params)),
                                 GraspSourceSettings(hand_made=hand_made), notify=say)
            todo = [o for o in synth if not grasps.cache_path(o).is_file()]
            if todo:  # planned in `jobs` processes, into the cache the runners read
                say(f"planning {len(todo)} grasp(s) for the {g} gripper ({jobs} process"
                    f"{'es' if jobs > 1 else ''})")
                with plan_objects(dataset.root, [(o, (g,)) for o in todo], jobs) as done:
                    for out in done:
                        if out["error"] is not None:
                            raise InputError(out["error"])
            for o in synth:
                grasps.get(o)  # from the cache; says which grasp it is
    return params


def prepare_collision_parts(dataset: Any, params: str, objects: Sequence[int], *, jobs: int = 1,
                            notice: Callable[[str], None] | None = None,
                            cache: Path | str | None = None) -> list[int]:
    """Decompose (CoACD) the objects whose convex parts are not cached, largest mesh first,
    in up to ``jobs`` processes; returns those objects. A mesh that cannot be built is an
    InputError naming the object and its file."""
    from .trial import TrialRunner, TrialSettings

    say = notice or errors.notice
    runner = TrialRunner(dataset, "parallel", TrialSettings(param_set=params, cache_dir=cache))
    missing = [o for o in objects if not _parts_cached(runner, o)]  # reads each mesh
    if not missing:
        return []
    missing.sort(key=lambda o: -len(runner.mesh(o).faces))  # the longest first: less idle at the end
    n = max(1, min(int(jobs), len(missing)))
    say(f"{_objects(missing, 'no cached collision model')}: decomposing them into convex "
        f"parts with CoACD, once ({n} process{'es' if n > 1 else ''}; cached in "
        f"{config.cache_dir(cache) / 'coacd'})")
    t0 = time.monotonic()
    # spawn: fresh interpreters, nothing inherited from this process's threads
    with ProcessPoolExecutor(n, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(_decompose, str(dataset.root), params, o, cache): o for o in missing}
        for i, future in enumerate(as_completed(futures), 1):
            o = futures[future]
            parts, seconds, error = future.result()
            if error is not None:
                for f in futures:
                    f.cancel()
                raise InputError(error, source=dataset.model_path(o))
            say(f"object {o}: {parts} convex parts in {seconds:.0f} s ({i}/{len(missing)}, "
                f"{time.monotonic() - t0:.0f} s)")
    return missing


def check_meshes(runner: Any, objects: Sequence[int], bad: dict[int, str]) -> list[int]:
    """Read and check every object's mesh (empty, flat, far from its origin, no PLY): each
    problem goes into ``bad`` as one line naming the object and its file. Returns the good
    objects whose collision parts are not cached yet."""
    uncached = []
    for o in objects:
        try:
            if not _parts_cached(runner, o):
                uncached.append(o)
        except InputError as exc:
            bad[o] = str(exc)
    return uncached


def _parts_cached(runner: Any, obj_id: int) -> bool:
    try:
        return runner.collision_parts_cached(obj_id)
    except InputError as exc:
        problem = exc.problem if exc.problem.startswith(f"object {obj_id}") else \
            f"object {obj_id}: {exc.problem}"
        # the mesh file's own error names its file already
        raise InputError(problem, source=exc.source or runner.dataset.model_path(obj_id)) from None


def _decompose(dataset_dir: str, params: str, obj_id: int,
               cache: Path | str | None) -> tuple[int, float, str | None]:
    """In a pool process: build one object's model, which caches its convex parts.
    Returns (parts, seconds, error or None); an error travels as text naming the object
    (so that any exception crosses the process boundary)."""
    from grasp_eval_core.bop import BopDataset
    from grasp_eval_core.errors import one_line_warnings

    from .trial import TrialRunner, TrialSettings

    one_line_warnings()
    t = time.monotonic()
    try:
        runner = TrialRunner(BopDataset(dataset_dir, models_only=True), "parallel",
                             TrialSettings(param_set=params, cache_dir=cache))
        model = runner.object_model(obj_id)
    except Exception as exc:  # noqa: BLE001 - reported by the parent with the object's file
        problem = exc.problem if isinstance(exc, InputError) else f"{type(exc).__name__}: {exc}"
        if not problem.startswith(f"object {obj_id}"):
            problem = f"object {obj_id}: {problem}"
        return 0, time.monotonic() - t, problem
    return len(model.hulls), time.monotonic() - t, None


def _objects(ids: list[int], what: str) -> str:
    return f"object {ids[0]} has {what}" if len(ids) == 1 else \
        f"objects {', '.join(map(str, ids))} have {what}"
