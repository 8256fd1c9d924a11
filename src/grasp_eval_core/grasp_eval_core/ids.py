"""The two identities of the system and their one string form each.

- ``PosePairId``: one estimate of one GT instance, ``estimator/dataset/scene/im/obj/gt``
  (e.g. ``zebrapose/ycbv/48/1/5/0``). It names a pose pair on every topic
  (``PoseEstimate.pose_pair_id``, ``TrialMetrics``, ``GraspTrialResult``, ``TrialsRecorded``,
  ``WorkerStatus.in_flight``) and is the dispatcher's key.
- ``TrialId``: a pose pair run with one gripper, ``<pose pair id>/<gripper>``
  (``GraspTrialResult.trial_id``); the key of a row of trials.csv.

``str()`` is the only way to write an id and ``parse`` the only way to read one, so two ids
of the same thing are always the same text.

Names (estimator, dataset, gripper) follow one rule everywhere (:func:`name_problem`): not
empty, and none of ``/`` (it separates an id's fields), ``,`` and ``"`` (the trials table is
CSV) or a line break. The ids refuse such names, the trials table refuses them, and the run
script checks every name it is given (a results file's name, ``--estimator``) before any
node starts, so a bad name is one line up front, never an error inside a running node.

Ids order as their fields do (estimator, dataset, scene, image, object, GT instance, then
gripper), i.e. by position in the dataset, not by text (image 10 after image 9).
"""
from __future__ import annotations

import operator
import re
from dataclasses import dataclass
from typing import Any

from .errors import InputError

_SEP = "/"
_INT_FIELDS = ("scene_id", "im_id", "obj_id", "gt_id")
_INT_RE = re.compile(r"0|-?[1-9][0-9]*")  # exactly what str(int) writes (no "-0", "05", "+5")


NAME_FORBIDDEN = (_SEP, ",", '"', "\n", "\r")


def name_problem(name: str, value: Any) -> str | None:
    """Why `value` cannot be an estimator, dataset or gripper name (None when it can)."""
    if not isinstance(value, str) or not value:
        return f"{name} must be a non-empty string, got {value!r}"
    bad = [c for c in NAME_FORBIDDEN if c in value]
    if bad:
        shown = ", ".join({"\n": "a line break", "\r": "a line break"}.get(c, repr(c)) for c in bad)
        return f"{name} {value!r} must not contain {shown}"
    return None


@dataclass(frozen=True, order=True)
class PosePairId:
    """Identity of a pose pair: which estimate (estimator) of which GT instance."""

    estimator: str
    dataset: str
    scene_id: int
    im_id: int
    obj_id: int
    gt_id: int  # index of the instance in scene_gt.json (-1 where unknown)

    def __post_init__(self) -> None:
        for name in ("estimator", "dataset"):
            problem = name_problem(name, getattr(self, name))
            if problem:
                raise ValueError(f"pose pair id: {problem}")
        for name in _INT_FIELDS:
            value = getattr(self, name)
            try:  # numpy and message integers are fine (stored as int); floats, text, bools not
                if isinstance(value, bool):
                    raise TypeError
                object.__setattr__(self, name, operator.index(value))
            except TypeError:
                raise ValueError(f"pose pair id: {name} must be an integer, got {value!r}") from None

    def __str__(self) -> str:
        return _SEP.join((self.estimator, self.dataset, *(str(getattr(self, n)) for n in _INT_FIELDS)))

    @classmethod
    def parse(cls, text: str) -> PosePairId:
        """Read ``estimator/dataset/scene/im/obj/gt``; InputError naming `text` if malformed."""
        return _parse_pair(text, text, "pose pair id")

    def trial(self, gripper: str) -> TrialId:
        """The id of this pose pair's trial with `gripper`."""
        return TrialId(self, gripper)


@dataclass(frozen=True, order=True)
class TrialId:
    """Identity of a trial: a pose pair and the gripper it is run with."""

    pose_pair: PosePairId
    gripper: str

    def __post_init__(self) -> None:
        if not isinstance(self.pose_pair, PosePairId):
            raise ValueError(f"trial id: pose_pair must be a PosePairId, got {self.pose_pair!r}")
        problem = name_problem("gripper", self.gripper)
        if problem:
            raise ValueError(f"trial id: {problem}")

    def __str__(self) -> str:
        return f"{self.pose_pair}{_SEP}{self.gripper}"

    @classmethod
    def parse(cls, text: str) -> TrialId:
        """Read ``<pose pair id>/<gripper>``; InputError naming `text` if malformed."""
        if not isinstance(text, str):
            raise InputError(f"trial id {text!r}: not a string")
        head, sep, gripper = text.rpartition(_SEP)
        if not sep or not gripper:
            raise InputError(f"trial id {text!r}: expected estimator/dataset/scene/im/obj/gt/gripper "
                             "(no gripper after the last '/')")
        pair = _parse_pair(head, text, "trial id")
        try:
            return cls(pair, gripper)
        except ValueError as exc:
            raise InputError(f"trial id {text!r}: {exc}") from None


def _parse_pair(text: str, whole: str, what: str) -> PosePairId:
    """The pose pair id in `text` (`whole`, the text given, for the message)."""
    if not isinstance(text, str):
        raise InputError(f"{what} {whole!r}: not a string")
    # From the right: the five fields after the estimator; a "/" left in it is refused.
    parts = text.rsplit(_SEP, 5)
    if len(parts) != 6:
        raise InputError(f"{what} {whole!r}: expected estimator/dataset/scene/im/obj/gt"
                         f"{'/gripper' if what == 'trial id' else ''} ({len(parts)} of the "
                         "6 pose pair fields found)")
    estimator, dataset, *numbers = parts
    values: list[int] = []
    for name, cell in zip(_INT_FIELDS, numbers):
        # int() alone would take " 5", "+5", "05" and "٥": only the text str() writes reads back.
        if not _INT_RE.fullmatch(cell):
            raise InputError(f"{what} {whole!r}: {name} must be an integer, got {cell!r}")
        values.append(int(cell))
    try:
        return PosePairId(estimator, dataset, *values)
    except ValueError as exc:
        raise InputError(f"{what} {whole!r}: {exc}") from None
