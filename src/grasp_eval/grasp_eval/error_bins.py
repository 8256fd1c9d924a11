"""Success against error, published and simulated, on the same pose pairs: where is the
simulator more tolerant than the authors' trials?

Every published pose pair of the chosen cells is simulated as shipped (the reference grasps
as written, nothing tuned), then the pairs are binned by the authors' rotation error and,
separately, by their translation error; each bin gives the published and the simulated
success rate. A bin where the simulated rate is well above the published one is error the
simulator forgives and the authors' trials did not.

The two errors go together in real estimates, so one-way bins cannot say which of them, or
which axis, a grasp is sensitive to: each error is also binned among the pairs whose other
error is small (re < 4 deg, te < 10 mm), and per cell, a logistic model of success on the error as
the hand sees it (the grasp centre's displacement along, and the rotation about, each axis
of the reference grasp's frame: y the closing axis, z the approach) is fitted once to the
published outcomes and once to the simulated ones, and each axis gets the error at which
that model, with every other component zero, crosses 0.5: the tolerance along that axis.

    python -m grasp_eval.error_bins --published DIR --dataset ycbv --dataset-dir BOP_DIR
        --out FILE.json [--gripper parallel] [--objects 5,12] [--jobs J]
    python -m grasp_eval.error_bins --markdown FILE.json

Simulated trials go to FILE.json.trials.jsonl as they finish (an interrupted run resumes).
"""
from __future__ import annotations

import sys
from typing import Any, Sequence

import numpy as np
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from grasp_eval_core.errors import InputError
from grasp_eval_core.se3 import inv_T, make_T

from . import check_cli

ROTATION_BINS_DEG = (0.0, 2.0, 4.0, 8.0, 16.0, 180.0)
TRANSLATION_BINS_MM = (0.0, 5.0, 10.0, 20.0, 40.0, 1e9)
# Two-way: each error binned among the pairs whose other error is small, which takes most of
# their correlation out (Spearman 0.29-0.43 between te and re on the published pairs).
SMALL_ROTATION_DEG = 4.0
SMALL_TRANSLATION_MM = 10.0


def binned(values: Sequence[float], published: Sequence[int], simulated: Sequence[int],
           edges: Sequence[float]) -> list[dict[str, Any]]:
    """Per bin [edges[i], edges[i+1]): the pairs in it and both success rates."""
    v = np.asarray(values, float)
    pub, sim = np.asarray(published, float), np.asarray(simulated, float)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (v >= lo) & (v < hi)
        n = int(m.sum())
        out.append({"lo": float(lo), "hi": float(hi), "pairs": n,
                    "published": float(pub[m].mean()) if n else float("nan"),
                    "simulated": float(sim[m].mean()) if n else float("nan")})
    return out


AXES = ("x", "y", "z")  # of the reference grasp's frame: y the closing axis, z the approach
MIN_AXIS_PAIRS = 30  # fewer pairs in a cell: no axis model


def hand_errors(T_gt: np.ndarray, T_est: np.ndarray, T_obj_hand: np.ndarray, tcp_m: float) -> np.ndarray:
    """The estimate's error as the hand sees it (paper eq. 2 moved into the grasp's frame at
    the grasp centre, tcp_m along the approach from the hand base): the grasp centre's
    displacement (mm) and the rotation vector (deg), each along x, y, z of that frame."""
    from mujoco_grasp_sim.plan import delta_object

    T_tcp = np.asarray(T_obj_hand, float) @ make_T(np.eye(3), [0.0, 0.0, tcp_m])
    E = inv_T(T_tcp) @ delta_object(T_gt, T_est) @ T_tcp
    return np.concatenate([E[:3, 3] * 1000.0, Rotation.from_matrix(E[:3, :3]).as_rotvec(degrees=True)])


def fit_logistic(X: np.ndarray, y: np.ndarray, l2: float = 1e-2) -> tuple[float, np.ndarray]:
    """Intercept and weights of P(success) = sigmoid(b0 + X w), by penalised maximum
    likelihood (the small L2 term on w keeps a separable cell finite)."""
    X, y = np.asarray(X, float), np.asarray(y, float)

    def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
        z = theta[0] + X @ theta[1:]
        p = 1.0 / (1.0 + np.exp(-z))
        nll = float(np.mean(np.logaddexp(0.0, z) - y * z)) + 0.5 * l2 * float(theta[1:] @ theta[1:])
        g = np.concatenate([[np.mean(p - y)], X.T @ (p - y) / len(y) + l2 * theta[1:]])
        return nll, g

    theta = minimize(loss, np.zeros(X.shape[1] + 1), jac=True, method="L-BFGS-B").x
    return float(theta[0]), theta[1:]


def tolerances(b0: float, w: np.ndarray) -> list[float]:
    """Per feature, the value at which sigmoid(b0 + w_k v) = 0.5 with the others zero: 0 where
    the model fails even at zero error, inf where the feature does not lower success."""
    if b0 <= 0.0:
        return [0.0] * len(w)
    return [float(-b0 / wk) if wk < 0.0 else float("inf") for wk in w]


def axis_sensitivity(errors: np.ndarray, published: Sequence[int], simulated: Sequence[int]) -> dict[str, Any]:
    """Tolerances along and about each hand axis (|component| of ``hand_errors``) of the
    logistic models fitted to the published and to the simulated outcomes."""
    X = np.abs(np.asarray(errors, float))
    # beyond the errors of most of the cell's pairs (95th percentile) a tolerance is an
    # extrapolation: shown as "> seen"
    seen = np.quantile(X, 0.95, axis=0)
    out: dict[str, Any] = {"seen_translation_mm": seen[:3].tolist(), "seen_rotation_deg": seen[3:].tolist()}
    for name, y in (("published", published), ("simulated", simulated)):
        b0, w = fit_logistic(X, np.asarray(y, float))
        tol = tolerances(b0, w)
        out[name] = {"intercept": b0, "translation_mm": tol[:3], "rotation_deg": tol[3:]}
    return out


def _binned_rows(rows: list[dict[str, Any]], error: str, edges: Sequence[float]) -> list[dict[str, Any]]:
    return binned([r[error] for r in rows], [r["published"] for r in rows], [r["sim"] for r in rows], edges)


def report(rows: list[dict[str, Any]],
           errors: dict[tuple[str, int, str, int], np.ndarray] | None = None) -> dict[str, Any]:
    """Per (object, gripper): the rotation and translation bins of its simulated rows, and
    (with each row's ``hand_errors``, keyed by estimator, object, gripper, index) the
    tolerances per hand axis."""
    cells: dict[tuple[int, str], list[dict[str, Any]]] = {}
    for r in rows:
        cells.setdefault((r["obj_id"], r["gripper"]), []).append(r)
    out = []
    for (obj, gripper), rs in sorted(cells.items()):
        small_re = [r for r in rs if r["re_deg"] < SMALL_ROTATION_DEG]
        small_te = [r for r in rs if r["te_mm"] < SMALL_TRANSLATION_MM]
        cell = {"obj_id": obj, "gripper": gripper, "pairs": len(rs),
                "published": float(np.mean([r["published"] for r in rs])),
                "simulated": float(np.mean([r["sim"] for r in rs])),
                "rotation": _binned_rows(rs, "re_deg", ROTATION_BINS_DEG),
                "translation": _binned_rows(rs, "te_mm", TRANSLATION_BINS_MM),
                "translation_given_small_rotation": _binned_rows(small_re, "te_mm", TRANSLATION_BINS_MM),
                "rotation_given_small_translation": _binned_rows(small_te, "re_deg", ROTATION_BINS_DEG)}
        keyed = [r for r in rs if errors and (r["estimator"], obj, gripper, r["index"]) in errors]
        if len(keyed) >= MIN_AXIS_PAIRS:
            E = np.array([errors[(r["estimator"], obj, gripper, r["index"])] for r in keyed])
            cell["axes"] = axis_sensitivity(E, [r["published"] for r in keyed], [r["sim"] for r in keyed])
        out.append(cell)
    return {"cells": out}


def _bin_label(b: dict[str, Any], unit: str, top: float) -> str:
    return f"≥{b['lo']:g} {unit}" if b["hi"] >= top else f"{b['lo']:g}-{b['hi']:g} {unit}"


def markdown(rep: dict[str, Any]) -> str:
    lines = []
    for c in rep["cells"]:
        lines.append(f"**object {c['obj_id']}, {c['gripper']}** ({c['pairs']} pairs; published "
                     f"{c['published']:.3f}, simulated {c['simulated']:.3f})\n")
        for kind, unit, top in (("rotation", "deg", ROTATION_BINS_DEG[-1]),
                                ("translation", "mm", TRANSLATION_BINS_MM[-1]),
                                ("rotation_given_small_translation", "deg", ROTATION_BINS_DEG[-1]),
                                ("translation_given_small_rotation", "mm", TRANSLATION_BINS_MM[-1])):
            bins = [b for b in c.get(kind, []) if b["pairs"]]
            if not bins:
                continue
            label = {"rotation_given_small_translation": f"rotation error (te < {SMALL_TRANSLATION_MM:g} mm)",
                     "translation_given_small_rotation": f"translation error (re < {SMALL_ROTATION_DEG:g} deg)"
                     }.get(kind, f"{kind} error")
            lines.append(f"| {label} | " + " | ".join(_bin_label(b, unit, top) for b in bins) + " |")
            lines.append("| --- |" + " ---: |" * len(bins))
            lines.append("| pairs | " + " | ".join(str(b["pairs"]) for b in bins) + " |")
            lines.append("| published | " + " | ".join(f"{b['published']:.2f}" for b in bins) + " |")
            lines.append("| simulated | " + " | ".join(f"{b['simulated']:.2f}" for b in bins) + " |\n")
    axes = [c for c in rep["cells"] if "axes" in c]
    if axes:
        lines.append("Tolerance per hand axis (error at which the logistic model crosses 0.5 with "
                     "the other components zero; published / simulated; y closing, z approach; "
                     "\"> v\": beyond the 95th percentile v of the cell's errors):\n")
        lines.append("| object | gripper | " + " | ".join(f"along {a} (mm)" for a in AXES) + " | "
                     + " | ".join(f"about {a} (deg)" for a in AXES) + " |")
        lines.append("| --- | --- |" + " ---: |" * 6)
        for c in axes:
            ax = c["axes"]
            vals = [f"{_tol(a, top)} / {_tol(b, top)}" for kind in ("translation_mm", "rotation_deg")
                    for a, b, top in zip(ax["published"][kind], ax["simulated"][kind], ax[f"seen_{kind}"])]
            lines.append(f"| {c['obj_id']} | {c['gripper']} | " + " | ".join(vals) + " |")
        lines.append("")
    return "\n".join(lines)


def _tol(v: float, seen: float) -> str:
    def num(x: float) -> str:
        return f"{x:.0f}" if x >= 10 else f"{x:.1f}"
    return f"> {num(seen)}" if v > seen else ("0" if v == 0.0 else num(v))


def main(argv: list[str] | None = None) -> int:
    p = check_cli.parser("grasp_eval.error_bins", __doc__)
    p.add_argument("--gripper", default="parallel", choices=("parallel", "underactuated"))
    p.add_argument("--objects", default="", help="comma-separated object ids (default: all)")
    args = p.parse_args(argv)

    def compute() -> dict[str, Any]:
        from mujoco_grasp_sim.calibration import published_trials, run_as_written

        objects = check_cli.object_ids(args.objects)
        trials = [t for t in published_trials(args.published, args.dataset, grippers=(args.gripper,))
                  if not objects or t.obj_id in objects]
        if not trials:
            raise InputError(f"no published pairs for {args.gripper} and objects {sorted(objects)}",
                             source=args.published)
        over = check_cli.overrides(args)
        rows = run_as_written(trials, args.dataset_dir, args.jobs, args.out, over)
        # the axes are those of the hand-made grasps as written; with synthesised grasps
        # (--config hand_made_grasps: false) the simulated grasps are others: no axis model
        hand_made = over.get("hand_made_grasps", True)
        return report(rows, _hand_errors_of(trials, args.dataset, args.gripper) if hand_made else None)

    return check_cli.run(p, args, "error_bins", compute, markdown)


def _hand_errors_of(trials: list[Any], dataset: str, gripper: str) -> dict[tuple[str, int, str, int], np.ndarray]:
    """``hand_errors`` of every trial whose object has a reference grasp as written."""
    from mujoco_grasp_sim.config import gripper_params
    from mujoco_grasp_sim.plan import load_reference_grasps
    from mujoco_grasp_sim.trial import param_set_name

    tcp = float(gripper_params(gripper).tcp_offset_m)
    grasps = load_reference_grasps(param_set_name(dataset), {gripper: tcp})
    return {(t.estimator, t.obj_id, t.gripper, t.index):
            hand_errors(t.T_gt, t.T_est, grasps[(t.obj_id, t.gripper)].T_obj_hand, tcp)
            for t in trials if (t.obj_id, t.gripper) in grasps
            and not grasps[(t.obj_id, t.gripper)].infeasible}


if __name__ == "__main__":
    sys.exit(main())
