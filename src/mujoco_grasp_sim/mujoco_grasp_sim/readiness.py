"""Can a run simulate these objects of this dataset with these grippers? Asked before a run
dispatches anything, so a missing parameter set or grasp is one clear line up front rather
than every trial failing inside a worker."""
from __future__ import annotations

from collections.abc import Iterable, Sequence

from grasp_eval_core.errors import InputError

from . import config
from .objects import object_params
from .plan import load_reference_grasps
from .trial import param_set_name


def check_can_simulate(dataset_name: str, obj_ids: Iterable[int], grippers: Sequence[str]) -> str:
    """The parameter set the simulator will use; InputError naming what is missing and where
    to provide it (physical parameters, reference grasps, an unknown gripper)."""
    for g in grippers:
        config.check_gripper(g)
    try:
        params = param_set_name(dataset_name)
    except InputError as exc:
        raise InputError(f"cannot simulate dataset {dataset_name!r}: {exc}; to add it, write "
                         f"objects/<name>.yaml and reference_grasps/<name>.yaml in "
                         f"{config.PACKAGE_DIR.name}/ (see the ycbv ones)") from None
    objects = sorted({int(o) for o in obj_ids})
    no_params = []
    for obj in objects:
        try:
            object_params(params, obj)
        except InputError:
            no_params.append(obj)
    tcp = {g: float(config.gripper_params(g).tcp_offset_m) for g in grippers}
    grasps = load_reference_grasps(params, tcp)
    no_grasp = {g: [o for o in objects if (o, g) not in grasps] for g in grippers}
    problems = []
    if no_params:
        problems.append(f"{_objects(no_params)} no physical parameters (objects/{params}.yaml)")
    for g, missing in no_grasp.items():
        if missing:
            problems.append(f"{_objects(missing)} no reference grasp for the {g} gripper "
                            f"(reference_grasps/{params}.yaml)")
    if problems:
        raise InputError(f"cannot simulate dataset {dataset_name!r} (parameter set {params!r}): "
                         + "; ".join(problems) + f"; add them there in {config.PACKAGE_DIR.name}/ "
                         "or leave those objects out of the inputs")
    return params


def _objects(ids: list[int]) -> str:
    return f"object {ids[0]} has" if len(ids) == 1 else f"objects {', '.join(map(str, ids))} have"
