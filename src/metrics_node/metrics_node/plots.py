"""PNG figures of a set of trials (matplotlib, Agg backend, imported only when plotting).

- ``failure_curves_by_gripper.png``: the paper's Fig. 4, cumulative grasp-failure rate
  against each metric (the trials of all estimators and objects pooled into one curve per
  gripper, so large cells weigh more), dashed = parallel,
  solid = underactuated, AUC in the legend.
- ``failure_curves_by_estimator.png``: the same, one colour per estimator.
- ``success_vs_error.png``: success rate in bins of translation and of rotation error, per
  gripper, with the number of trials per bin.
- ``view_share.png``: how much of each translation error lies along the viewing ray
  (|te_view| / te), median marked.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from metrics_node.aggregate import AUC_METRICS, GRIPPER_ORDER, auc_failure, failure_curve
from metrics_node.tables import estimator_title

METRIC_LABELS = {
    "re": "rotation error (deg)", "te": "translation error (mm)",
    "add_s": "ADD(-S) (mm)", "mssd": "MSSD (mm)",
}
GRIPPER_STYLE = {"parallel": "--", "underactuated": "-"}
TE_BINS_MM = (0, 5, 10, 15, 20, 30, 50, 100, np.inf)
RE_BINS_DEG = (0, 1, 2, 3, 5, 10, 20, 45, np.inf)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path | str) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _pyplot().close(fig)
    return Path(path)


def _column(rows: Sequence[Any], name: str) -> np.ndarray:
    return np.asarray([np.nan if getattr(r, name) is None else float(getattr(r, name))
                       for r in rows], dtype=float)


def _outcomes(rows: Sequence[Any]) -> list[float | None]:
    return [None if r.success is None else float(bool(r.success)) for r in rows]


def _grippers(rows: Sequence[Any]) -> list[str]:
    seen = list(dict.fromkeys(r.gripper for r in rows))
    return [g for g in GRIPPER_ORDER if g in seen] + [g for g in seen if g not in GRIPPER_ORDER]


def _curve(ax, rows: Sequence[Any], column: str, label: str, **style) -> bool:
    success = _outcomes(rows)
    x, y = failure_curve(_column(rows, column), success)
    if not len(x):
        return False
    ax.plot(np.r_[0.0, x], np.r_[y[0], y], label=f"{label} (AUC {auc_failure(_column(rows, column), success):.1f})",
            **style)
    return True


def _failure_figure(groups: dict[str, Sequence[Any]], styles: dict[str, dict], title: str, path: Path) -> Path:
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), sharey=True)
    for ax, (metric, column) in zip(axes.ravel(), AUC_METRICS.items()):
        drawn = [_curve(ax, rows, column, label, **styles[label]) for label, rows in groups.items()]
        ax.set_title(f"ordered by {METRIC_LABELS[metric]}")
        ax.set_xlabel("trials admitted, in order of increasing error (%)")
        ax.set_ylabel("grasp failure rate")
        ax.set_xlim(0, 100)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        if any(drawn):
            ax.legend(fontsize=7, loc="best")
        else:
            ax.text(0.5, 0.5, "no trials with this metric and an outcome", ha="center",
                    transform=ax.transAxes)
    fig.suptitle(title)
    return _save(fig, path)


def plot_failure_curves_by_gripper(rows: Sequence[Any], path: Path | str) -> Path:
    """Fig. 4: cumulative failure rate per metric, all estimators and objects pooled."""
    groups = {g: [r for r in rows if r.gripper == g] for g in _grippers(rows)}
    styles = {g: {"linestyle": GRIPPER_STYLE.get(g, ":"), "linewidth": 2} for g in groups}
    return _failure_figure(groups, styles, "Cumulative grasp failure rate, all estimators and "
                           "objects (dashed: parallel, solid: underactuated)", Path(path))


def plot_failure_curves_by_estimator(rows: Sequence[Any], path: Path | str) -> Path:
    """Cumulative failure rate per metric, one colour per estimator, line style per gripper."""
    colours = [f"C{i}" for i in range(10)]
    estimators = list(dict.fromkeys(r.estimator for r in rows))
    groups: dict[str, list[Any]] = {}
    styles: dict[str, dict] = {}
    for i, est in enumerate(estimators):
        for g in _grippers(rows):
            label = f"{estimator_title(est)}, {g}"
            groups[label] = [r for r in rows if r.estimator == est and r.gripper == g]
            styles[label] = {"color": colours[i % 10], "linestyle": GRIPPER_STYLE.get(g, ":")}
    return _failure_figure(groups, styles, "Cumulative grasp failure rate per estimator "
                           "(dashed: parallel, solid: underactuated)", Path(path))


def _bin_labels(edges: Sequence[float]) -> list[str]:
    return [f"{a:g}-{b:g}" if np.isfinite(b) else f">{a:g}" for a, b in zip(edges[:-1], edges[1:])]


def plot_success_vs_error(rows: Sequence[Any], path: Path | str) -> Path:
    """Success rate per bin of translation error and of rotation error, per gripper."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
    for ax, column, edges, label in ((axes[0], "te_mm", TE_BINS_MM, "translation error (mm)"),
                                     (axes[1], "re_deg", RE_BINS_DEG, "rotation error (deg)")):
        centres = np.arange(len(edges) - 1)
        for k, g in enumerate(_grippers(rows)):
            sel = [r for r in rows if r.gripper == g and r.success is not None]
            err = _column(sel, column)
            ok = np.asarray([bool(r.success) for r in sel])
            idx = np.digitize(err, edges[1:-1])  # NaN falls in the last bin: drop it
            valid = np.isfinite(err)
            counts = np.bincount(idx[valid], minlength=len(centres))
            wins = np.bincount(idx[valid], weights=ok[valid], minlength=len(centres))
            rate = np.divide(wins, counts, out=np.full(len(centres), np.nan), where=counts > 0)
            x = centres + (k - 0.5) * 0.12
            ax.plot(x, rate, marker="o", linestyle=GRIPPER_STYLE.get(g, ":"), label=g)
            for xi, ri, ci in zip(x, rate, counts):
                if ci:
                    ax.annotate(f"n={ci}", (xi, ri), textcoords="offset points",
                                xytext=(0, 6 if k else -12), ha="center", fontsize=7)
        ax.set_xticks(centres, _bin_labels(edges), rotation=30)
        ax.set_xlabel(label)
        ax.set_ylabel("grasp success rate")
        ax.set_ylim(-0.08, 1.1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"success rate by {label}")
    fig.suptitle("Grasp success against binned pose error (all estimators and objects)")
    return _save(fig, path)


def _unique_pose_pairs(rows: Sequence[Any]) -> list[Any]:
    """One row per pose pair: the grippers share the estimate, so count it once."""
    seen: dict[tuple, Any] = {}
    for r in rows:
        seen.setdefault((r.estimator, r.dataset, r.scene_id, r.im_id, r.obj_id, r.gt_id), r)
    return list(seen.values())


def plot_view_share(rows: Sequence[Any], path: Path | str) -> Path:
    """Histogram of |te_view| / te: the share of translation error along the viewing ray."""
    plt = _pyplot()
    pairs = _unique_pose_pairs(rows)
    te, tv = _column(pairs, "te_mm"), _column(pairs, "te_view_mm")
    ok = np.isfinite(te) & np.isfinite(tv) & (te > 0)
    share = np.clip(np.abs(tv[ok]) / te[ok], 0.0, 1.0)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    if share.size:
        ax.hist(share, bins=np.linspace(0, 1, 41), color="C0", alpha=0.8)
        med = float(np.median(share))
        ax.axvline(med, color="C3", linestyle="--", label=f"median {med:.2f}")
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no trials with translation errors", ha="center", transform=ax.transAxes)
    ax.set_xlabel("|translation error along the viewing ray| / translation error")
    ax.set_ylabel("pose estimates")
    ax.set_title(f"Share of translation error along the viewing ray (n={int(share.size)})")
    ax.grid(alpha=0.3)
    return _save(fig, path)


PLOTS = {
    "failure_curves_by_gripper": plot_failure_curves_by_gripper,
    "failure_curves_by_estimator": plot_failure_curves_by_estimator,
    "success_vs_error": plot_success_vs_error,
    "view_share": plot_view_share,
}


def write_plots(rows: Sequence[Any], out_dir: Path | str) -> dict[str, Path]:
    """Write every figure as ``out_dir/<name>.png``; returns name -> path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return {name: plot(rows, out / f"{name}.png") for name, plot in PLOTS.items()}


def plot_leaderboard(rows: Sequence[Any], path: Path | str) -> Path:
    """Success rate against AR, one point per estimator, one panel per (dataset, gripper)
    (``rows``: metrics_node.leaderboard.LeaderboardRow); the run's own estimators filled,
    the published ones hollow, each named in the legend."""
    plt = _pyplot()
    groups = list(dict.fromkeys((r.dataset, r.gripper) for r in rows))
    fig, axes = plt.subplots(1, max(len(groups), 1), figsize=(4.5 * max(len(groups), 1), 4.2),
                             squeeze=False)
    for ax, (dataset, gripper) in zip(axes[0], groups):
        shown = [r for r in rows if (r.dataset, r.gripper) == (dataset, gripper)
                 and not np.isnan(r.ar) and not np.isnan(r.success_rate)]
        # One marker per estimator in the legend (close points would hide text labels):
        # filled = this run, hollow = the shipped reference estimators.
        for i, r in enumerate(shown):
            mine = r.source == "run"
            ax.scatter(r.ar, r.success_rate, s=55, zorder=3, marker="osD^vP*X"[i % 8],
                       color=f"C{i % 10}", facecolors=f"C{i % 10}" if mine else "none",
                       label=f"{estimator_title(r.estimator)} ({'this run' if mine else 'published'})")
        if shown:
            ax.legend(fontsize=7, loc="lower right")
        ax.set_xlim(0, 1.05)
        ax.set_ylim(0, 1.05)
        ax.set_xlabel("BOP recall AR (mean of AR_MSSD, AR_MSPD)")
        ax.set_ylabel("grasp success rate")
        ax.set_title(f"{dataset}, {gripper}")
        ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_tolerance(rows: Sequence[Any], gripper: str, path: Path | str) -> Path:
    """Per object, e90 (the error below which 90% of the run's trials succeed) with its 95%
    interval, along the ray, across it and in rotation, for one gripper (``rows``:
    metrics_node.tolerance.ToleranceRow); hollow markers are lower bounds."""
    plt = _pyplot()
    mine = [r for r in rows if r.gripper == gripper]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    labels = [f"{r.dataset} {r.obj_id}" for r in mine]
    for ax, (name, key, unit) in zip(axes, (("ray", "ray_mm", "mm"), ("across", "across_mm", "mm"),
                                            ("rot", "rot_deg", "deg"))):
        x = np.arange(len(mine))
        v = np.asarray([getattr(r, f"e90_{key}") for r in mine], dtype=float)
        lo = np.asarray([getattr(r, f"e90_{name}_lo") for r in mine], dtype=float)
        hi = np.asarray([getattr(r, f"e90_{name}_hi") for r in mine], dtype=float)
        bound = np.asarray([getattr(r, f"e90_{name}_bound") for r in mine], dtype=bool)
        ok = np.isfinite(v)
        ax.errorbar(x[ok], v[ok], yerr=[v[ok] - lo[ok], hi[ok] - v[ok]], fmt="none", ecolor="C0")
        ax.scatter(x[ok & ~bound], v[ok & ~bound], color="C0", zorder=3)
        ax.scatter(x[ok & bound], v[ok & bound], facecolors="none", edgecolors="C0", zorder=3)
        ax.set_xticks(x, labels, rotation=60, fontsize=8)
        title = {"ray": "along the camera ray", "across": "across the ray", "rot": "rotation"}[name]
        ax.set_title(f"e90 {title} ({unit})")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{gripper}: error below which 90% of the trials succeed")
    return _save(fig, path)
