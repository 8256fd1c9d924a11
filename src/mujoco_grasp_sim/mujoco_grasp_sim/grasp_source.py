"""Which reference grasp a trial perturbs: the hand-made one of the dataset's parameter set
(reference_grasps/<set>.yaml), one given by the caller, or one planned from the mesh by
grasp_synthesis (cached under the simulator cache's grasps/).

The TrialRunner only simulates the grasp it is handed; this is where the grasp comes from.
Notices (an object runs on a synthesised grasp, or on none) are kept per object and handed
to ``notify`` as they happen: the CLI prints them (``errors.notice``), a node logs them.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasp_eval_core.errors import InputError, notice

from . import config as cfg
from .grasp_synthesis import (DEFAULT_SETTINGS, SynthesisResult, SynthesisSettings, cache_key,
                              load_cached, save_cached, synthesise)
from .plan import ReferenceGrasp, grasp_from_entry, load_reference_grasps
from .readiness import HAND_MADE, SYNTHESISED
from .trial import TrialRunner, TrialSettings


@dataclass(frozen=True)
class GraspSourceSettings:
    """Where reference grasps come from (defaults: the hand-made ones, else planned)."""

    # (obj_id, gripper) -> grasp, over (replacing) the hand-made ones.
    given: Mapping[tuple[int, str], ReferenceGrasp] | None = None
    # False: reference_grasps/<set>.yaml is not read, so every grasp is planned (to compare
    # the planner with the hand-made grasps).
    hand_made: bool = True
    # False: an object without a hand-made or given grasp is an InputError, not planned.
    plan_missing: bool = True
    synthesis: SynthesisSettings = DEFAULT_SETTINGS


class GraspSource:
    """The reference grasps of one runner's gripper, by object; planned ones are made once
    (or read from the cache) and kept."""

    def __init__(self, runner: TrialRunner, settings: GraspSourceSettings = GraspSourceSettings(),
                 notify: Callable[[str], None] | None = None) -> None:
        self.runner, self.settings = runner, settings
        self.gripper, self.params_name = runner.gripper, runner.params_name
        self.notify = notify or (lambda _text: None)
        tcp = float(runner.gripper_config.tcp_offset_m)
        self._hand_made = (load_reference_grasps(self.params_name, {self.gripper: tcp})
                           if settings.hand_made else {})
        self._hand_made.update(settings.given or {})
        self._planned: dict[int, ReferenceGrasp] = {}
        self.notices: dict[int, str] = {}

    @property
    def reference_grasps(self) -> dict[tuple[int, str], ReferenceGrasp]:
        """Every hand-made (or given) reference grasp, by (obj_id, gripper)."""
        return dict(self._hand_made)

    def has_hand_made(self, obj_id: int) -> bool:
        return (int(obj_id), self.gripper) in self._hand_made

    def kind(self, obj_id: int) -> str:
        """Which kind of reference grasp the trials of this object use."""
        return HAND_MADE if self.has_hand_made(obj_id) else SYNTHESISED

    def get(self, obj_id: int) -> ReferenceGrasp:
        """The object's reference grasp: hand-made or given, else planned (or an InputError
        when planning is off)."""
        obj_id = int(obj_id)
        ref = self._hand_made.get((obj_id, self.gripper))
        if ref is not None:
            return ref
        if not self.settings.plan_missing:
            known = sorted(k for k, g in self._hand_made if g == self.gripper)
            raise InputError(f"object {obj_id} has no reference grasp for the {self.gripper} "
                             f"gripper in dataset {self.params_name!r} (objects with one: "
                             f"{', '.join(map(str, known)) or 'none'}; planning missing grasps is off)")
        if obj_id not in self._planned:
            self._planned[obj_id] = self._from_planner(obj_id)
        return self._planned[obj_id]

    def cache_path(self, obj_id: int) -> Path:
        """Where the planned grasp of this object and gripper is cached (keyed by the mesh
        content and everything the plan depends on)."""
        r = self.runner
        context = {"sim": asdict(r.sim), "gripper": asdict(r.gripper_config),
                   "object": asdict(r.object_params(obj_id))}
        key = cache_key(r.mesh(obj_id), self.gripper, context, self.settings.synthesis)
        return cfg.cache_dir(r.settings.cache_dir) / "grasps" / f"{key}.json"

    def synthesise(self, obj_id: int, progress: Callable[[str], None] | None = None,
                   use_cache: bool = True, path: Path | None = None) -> SynthesisResult:
        """The planner's result for this object (from the cache, or planned now and cached);
        ``path``: its cache_path, when the caller has it already."""
        path = path or self.cache_path(obj_id)
        if use_cache:
            cached = load_cached(path)
            if cached is not None:
                return cached
        result = synthesise(self.runner, int(obj_id), self.settings.synthesis, progress)
        save_cached(path, result)
        return result

    def _from_planner(self, obj_id: int) -> ReferenceGrasp:
        t0 = time.perf_counter()
        path = self.cache_path(obj_id)  # hashes the mesh: once
        cached = path.is_file()
        result = self.synthesise(obj_id, path=path)
        how = "from the cache" if cached else f"planned in {time.perf_counter() - t0:.1f} s, cached"
        if result.entry is None:
            ref = ReferenceGrasp(obj_id=obj_id, gripper=self.gripper, T_obj_hand=np.eye(4),
                                 standoff=0.0, close_ctrl=None, lift=0.0,
                                 infeasible=str(result.infeasible))
            what = f"none found ({result.infeasible}); its trials fail as infeasible_grasp"
        else:
            ref = grasp_from_entry(result.entry, obj_id, self.gripper,
                                   float(self.runner.gripper_config.tcp_offset_m))
            rob = (result.chosen or {}).get("robustness")
            what = "using a synthesised one" + ("" if rob is None else
                                                f" (robustness {rob:.0%} of the probe)")
        self.notices[obj_id] = (f"object {obj_id} ({self.params_name}) has no hand-made reference "
                                f"grasp for the {self.gripper} gripper: {what} [{how}]")
        self.notify(self.notices[obj_id])
        return ref


def runner_and_grasps(dataset: Any, gripper: str, settings: TrialSettings = TrialSettings(),
                      grasps: GraspSourceSettings = GraspSourceSettings(),
                      notify: Callable[[str], None] | None = notice) -> tuple[TrialRunner, GraspSource]:
    """A TrialRunner and the GraspSource of its gripper, notices printed: what every command
    that runs trials needs."""
    runner = TrialRunner(dataset, gripper, settings)
    return runner, GraspSource(runner, grasps, notify)
