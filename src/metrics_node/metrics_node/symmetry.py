"""The set of symmetry transformations of an object model (BOP convention).

A symmetry is a rigid transform ``S = (R_s, t_s)`` of the model frame that leaves the
model's appearance unchanged, so a GT pose ``(R, t)`` and ``(R R_s, R t_s + t)`` are
equally correct. The set returned here is what MSSD, MSPD and the discrete rotation
error minimise over: the identity, the discrete symmetries listed in ``models_info.json``
and every continuous symmetry discretised into ``ceil(pi / max_sym_disc_step)`` rotations
about its axis (through its offset), combined as ``R = Rc Rd``, ``t = Rc td + tc``.

As in the BOP toolkit (``misc.get_symmetry_transformations``): the discrete set is the
identity followed by the listed symmetries; a continuous symmetry gets ``n = ceil(pi /
max_sym_disc_step)`` steps of ``2 pi / n``; the composition is the one above. Without a
continuous symmetry the two sets are the same.

One deliberate difference: the toolkit discretises a continuous symmetry into steps
``1 .. n-1`` only (no zero rotation), and composes every discrete element, its identity
included, with one of those non-zero steps; so for a continuously symmetric object its set
has ``(1 + K)(n - 1)`` members and neither the identity nor any bare discrete symmetry is
among them. We keep step 0 as well (``(1 + K) n`` members, identity first), so a perfect
estimate of a continuously symmetric object scores exactly zero rather than the error of a
``360 / n`` deg turn (1.14 deg at the default step).

Translations are in mm, like models_info.json (this module never converts units).
"""
from __future__ import annotations

import math
from typing import Any, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from grasp_eval_core.errors import InputError

DEFAULT_MAX_SYM_DISC_STEP = 0.01  # the BOP toolkit's default (fraction of a half-turn)


class SymmetricModel(Protocol):
    """What this module needs of ``grasp_eval_core.bop.ModelInfo``."""

    obj_id: int
    symmetries_discrete: Any  # (K, 4, 4), translation in mm
    symmetries_continuous: Sequence[tuple[Any, Any]]  # (axis(3), offset_mm(3))


def continuous_steps(max_sym_disc_step: float = DEFAULT_MAX_SYM_DISC_STEP) -> int:
    """Number of rotations a continuous symmetry is discretised into (315 for 0.01)."""
    if not (math.isfinite(max_sym_disc_step) and max_sym_disc_step > 0):
        raise InputError(f"max_sym_disc_step must be a positive number, got {max_sym_disc_step!r}")
    return int(math.ceil(math.pi / max_sym_disc_step))


def _discrete_array(info: SymmetricModel) -> NDArray[np.float64]:
    raw = getattr(info, "symmetries_discrete", None)
    if raw is None or len(raw) == 0:
        return np.zeros((0, 4, 4))
    try:
        return np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"object {info.obj_id}: symmetries_discrete is not numeric") from None


def discrete_symmetries(info: SymmetricModel) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Identity followed by the model's discrete symmetries: (K+1, 3, 3), (K+1, 3) mm."""
    sym = _discrete_array(info)
    if sym.ndim != 3 or sym.shape[1:] != (4, 4) or not np.all(np.isfinite(sym)):
        raise InputError(f"object {info.obj_id}: symmetries_discrete must be finite 4x4 "
                         f"matrices, got shape {sym.shape}")
    R = np.concatenate([np.eye(3)[None], sym[:, :3, :3]])
    t = np.concatenate([np.zeros((1, 3)), sym[:, :3, 3]])
    return R, t


def continuous_symmetries(info: SymmetricModel,
                          max_sym_disc_step: float = DEFAULT_MAX_SYM_DISC_STEP,
                          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Identity plus each continuous symmetry's non-zero steps: (C, 3, 3), (C, 3) mm.

    A rotation ``Rc`` about an axis through the offset ``o`` maps x to ``Rc (x - o) + o``,
    hence ``tc = o - Rc o``.
    """
    n = continuous_steps(max_sym_disc_step)
    Rs, ts = [np.eye(3)[None]], [np.zeros((1, 3))]
    for k, (axis, offset) in enumerate(getattr(info, "symmetries_continuous", ()) or ()):
        a = np.asarray(axis, dtype=float).reshape(-1)
        o = np.asarray(offset, dtype=float).reshape(-1)
        if a.shape != (3,) or o.shape != (3,) or not np.all(np.isfinite(np.r_[a, o])) \
                or np.linalg.norm(a) == 0:
            raise InputError(f"object {info.obj_id}: continuous symmetry {k} needs a non-zero "
                             f"finite axis and a finite offset (3 values each)")
        angles = 2.0 * np.pi * np.arange(1, n) / n
        Rc = Rotation.from_rotvec(np.outer(angles, a / np.linalg.norm(a))).as_matrix()
        Rs.append(Rc)
        ts.append(o - Rc @ o)
    return np.concatenate(Rs), np.concatenate(ts)


_CACHE: dict[tuple, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}


def _cache_key(info: SymmetricModel, step: float) -> tuple:
    # Keyed by content, not identity: ModelInfo holds arrays (unhashable) and may be rebuilt
    # per file read; equal symmetry data must share one entry.
    disc = _discrete_array(info)
    cont = tuple((tuple(np.asarray(a, float).ravel()), tuple(np.asarray(o, float).ravel()))
                 for a, o in (getattr(info, "symmetries_continuous", ()) or ()))
    return (getattr(info, "obj_id", None), disc.shape, disc.tobytes(), cont, float(step))


def symmetry_transformations(info: SymmetricModel,
                             max_sym_disc_step: float = DEFAULT_MAX_SYM_DISC_STEP,
                             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """All symmetry transforms of a model: rotations (S, 3, 3) and translations (S, 3) mm.

    Element 0 is always the identity. S = (1 + K) for K discrete symmetries and
    ``(1 + K) * 315`` with one continuous symmetry at the default step. Cached per model;
    the returned arrays are read-only.
    """
    key = _cache_key(info, max_sym_disc_step)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    Rd, td = discrete_symmetries(info)
    Rc, tc = continuous_symmetries(info, max_sym_disc_step)
    # Every continuous step composed with every discrete one (continuous applied last).
    R = np.einsum("cij,djk->cdik", Rc, Rd).reshape(-1, 3, 3)
    t = (np.einsum("cij,dj->cdi", Rc, td) + tc[:, None, :]).reshape(-1, 3)
    R.setflags(write=False)
    t.setflags(write=False)
    _CACHE[key] = (R, t)
    return R, t
