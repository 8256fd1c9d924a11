"""Can a run simulate these objects of this dataset with these grippers? Asked before a run
dispatches anything, so a problem is one clear line up front rather than every trial
failing inside a worker.

Any BOP dataset can be simulated: an object without physical parameters in
objects/<dataset>.yaml gets object_defaults.yaml's, and one without a hand-made reference
grasp (reference_grasps/<dataset>.yaml) a grasp synthesised from its mesh
(grasp_synthesis.py). Each such object gets one notice line saying which it uses; with the
dataset folder given, missing grasps are planned here, once, so that the simulator workers
find them in the cache."""
from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Callable

from grasp_eval_core.errors import InputError

from . import config
from .objects import has_object_entry
from .plan import load_reference_grasps
from .trial import param_set_name


def grasp_kinds(dataset_name: str, obj_ids: Iterable[int], grippers: Sequence[str]) -> dict[tuple[int, str], str]:
    """(obj_id, gripper) -> "hand-made" or "synthesised": the reference grasp the trials use."""
    params = param_set_name(dataset_name)
    tcp = {g: float(config.gripper_params(g).tcp_offset_m) for g in grippers}
    grasps = load_reference_grasps(params, tcp)
    return {(o, g): "hand-made" if (o, g) in grasps else "synthesised"
            for o in sorted({int(o) for o in obj_ids}) for g in grippers}


def check_can_simulate(dataset_name: str, obj_ids: Iterable[int], grippers: Sequence[str], *,
                       dataset_dir: Path | None = None,
                       notice: Callable[[str], None] | None = None) -> str:
    """The parameter set the simulator will use. InputError for an unknown gripper or, with
    ``dataset_dir``, an object the dataset has no model of. Notices (stderr by default) name
    each object that uses default physical parameters or a synthesised grasp; with
    ``dataset_dir`` the synthesised grasps are planned (or read from the cache) here."""
    say = notice or (lambda msg: print(f"grasp-eval: {msg}", file=sys.stderr, flush=True))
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
    kinds = grasp_kinds(dataset_name, objects, grippers)
    for g in grippers:
        synth = [o for o in objects if kinds[(o, g)] == "synthesised"]
        if not synth:
            continue
        say(f"{_objects(synth, 'no hand-made reference grasp')} for the {g} gripper "
            f"in {grasps_file}: using grasps synthesised from the mesh"
            + ("" if dataset is None else " (planned now if not cached)"))
        if dataset is not None:
            from .trial import TrialRunner

            runner = TrialRunner(dataset, g, config={"dataset": params})
            for o in synth:
                runner.reference_grasp(o)  # plans and caches; prints its own notice
    return params


def _objects(ids: list[int], what: str) -> str:
    return f"object {ids[0]} has {what}" if len(ids) == 1 else \
        f"objects {', '.join(map(str, ids))} have {what}"
