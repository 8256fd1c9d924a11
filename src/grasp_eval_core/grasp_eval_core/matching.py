"""Pair estimates with ground-truth instances: which GT pose does each estimate try to hit?

Per (scene, image, object), estimates are taken by score, highest first (ties: file
order). Each takes the still-unmatched GT instance of that object nearest in translation.

Visibility: GT instances with ``visib_fract < min_visib`` (the paper uses 0.5) are not
matchable. They still take part in the nearest-instance search, so an estimate of a
hidden instance does not steal a visible one; an estimate whose nearest free instance is
a hidden one is *ignored*: neither a match nor a false positive (as in the BOP toolkit,
where such instances are excluded from scoring). Each hidden instance absorbs at most
one estimate; they are counted in ``below_min_visib``.

Evaluated (image, object) pairs: those in the dataset's ``test_targets_bop19.json`` when
it exists (estimates of other pairs are counted in ``outside_targets`` and otherwise
ignored, as in BOP); without a targets file every (image, object) with at least one
estimate. Misses are the matchable GT instances of evaluated pairs left without an
estimate. False positives are estimates of evaluated pairs that found no free instance.
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .bop import GtInstance
from .results import Estimate

if TYPE_CHECKING:
    from .bop import BopDataset


@dataclass(frozen=True)
class Match:
    """An estimate and the GT instance it was paired with."""

    estimate: Estimate
    gt: GtInstance


@dataclass(frozen=True)
class MatchReport:
    """Result of matching one set of estimates against a dataset."""

    matches: list[Match]
    false_positives: int
    misses: int
    below_min_visib: int          # GT instances of evaluated pairs under min_visib
    ignored_estimates: int = 0    # estimates absorbed by an instance under min_visib
    outside_targets: int = 0      # estimates of (image, object) pairs not in the targets
    missed: list[GtInstance] = field(default_factory=list)

    def summary(self) -> str:
        """One line for the user."""
        return (f"{len(self.matches)} matched, {self.false_positives} false positives, "
                f"{self.misses} missed GT instances, {self.below_min_visib} GT instances "
                f"below min visibility ({self.ignored_estimates} estimates of them ignored), "
                f"{self.outside_targets} estimates outside the targets")


def _visible(gt: GtInstance, min_visib: float) -> bool:
    # No scene_gt_info.json: visibility unknown, so the instance counts as visible.
    return gt.visib_fract is None or gt.visib_fract >= min_visib


def match_estimates(dataset: BopDataset, estimates: Iterable[Estimate],
                    min_visib: float = 0.0) -> MatchReport:
    """Greedy, score-ordered, nearest-translation matching (see module doc)."""
    groups: dict[tuple[int, int, int], list[Estimate]] = defaultdict(list)
    for e in estimates:
        groups[(e.scene_id, e.im_id, e.obj_id)].append(e)

    targets = dataset.targets()
    outside = 0
    if targets is not None:
        evaluated = sorted({(s, i, o) for s, i, o, _ in targets})
        target_set = set(evaluated)
        outside = sum(len(v) for k, v in groups.items() if k not in target_set)
    else:
        evaluated = sorted(groups)

    matches: list[Match] = []
    missed: list[GtInstance] = []
    fp = below = ignored = 0
    for key in evaluated:
        scene_id, im_id, obj_id = key
        insts = [g for g in dataset.gt(scene_id, im_id) if g.obj_id == obj_id]
        below += sum(not _visible(g, min_visib) for g in insts)
        free = list(insts)
        ests = sorted(groups.get(key, []), key=lambda e: -e.score)  # stable: file order
        for e in ests:
            if not free:
                fp += 1
                continue
            d = [float(np.linalg.norm(e.t_mm - g.t_mm)) for g in free]
            g = free.pop(int(np.argmin(d)))
            if _visible(g, min_visib):
                matches.append(Match(e, g))
            else:
                ignored += 1
        missed.extend(g for g in free if _visible(g, min_visib))
    return MatchReport(matches=matches, false_positives=fp, misses=len(missed),
                       below_min_visib=below, ignored_estimates=ignored,
                       outside_targets=outside, missed=missed)
