"""Read the paper authors' published estimates and grasp outcomes into trial rows.

Layout (Joyce et al., "Consensus-Driven-Uncertainty" repository), per estimator EST,
dataset DS, optional weights directory W and object N::

    Pose-Estimates/EST/DS[/W]/pose_data_<ds>-N-<est>.npz   T_gt, T_est (K,4,4), metres
    Pose-Estimates/EST/DS[/W]/<ds>-N-<est>.txt             tab-separated index, '#' comments
    Parallel-Gripper/EST/DS[/W]/<ds>-N-<est>-parallel-results.txt          trial k, 1/0
    Underactuated-Gripper/EST/DS[/W]/<ds>-N-<est>-underactuated-results.txt
    BOP-Metrics/EST/DS[/W]/<ds>-<est>.txt                   per instance, all objects

Index columns: scene, frame (im_id), row in the npz (0-based, '*' unless TP), TP/FP/FN,
visibility ratio, score, rotation error (deg), translation error (m), GT box, predicted box.
Only TP rows are in the npz; results-file trial k is npz row k-1. BOP-Metrics columns:
scene, frame, obj_id, R_err (deg), t_err (m), ten VSD values, MSSD (m), MSPD (px),
ADD(-S) (m), diameter (m); matched to a pose pair by (scene, frame, obj_id).

One TrialRow per (pose pair, gripper): estimator lower-case as in the file names
('zebrapose', 'gdrnpp'), dataset 'ycbv' / 'lmo', gripper 'parallel' / 'underactuated',
success from the results file, re_deg / te_mm from the index (symmetry-aware, as the
authors computed them), te_view_mm from the poses, add_s_mm / mssd_mm / mspd_px from
BOP-Metrics. gt_id is 0: these sets hold one instance per object per image, which is
checked; if an image did list an object twice, the k-th pose pair of that (image,
object) would get gt_id k and no BOP metrics (the match would be ambiguous).
Counts are checked against every file (npz rows = TP rows = results lines) and any
mismatch raises InputError.
"""
from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grasp_eval_core.errors import InputError
from grasp_eval_core.se3 import GT_ORTHO_TOL, rotation_problem
from grasp_eval_core.trials import TrialRow

GRIPPERS = (("Parallel-Gripper", "parallel"), ("Underactuated-Gripper", "underactuated"))
_NPZ = re.compile(r"^pose_data_([a-z0-9]+)-(\d+)-([A-Za-z0-9]+)\.npz$")
_DATASETS = {"ycbv": "ycbv", "lmo": "lmo"}


@dataclass(frozen=True)
class _IndexRow:
    line: int
    scene_id: int
    im_id: int
    npz_row: int
    visib: float | None
    score: float | None
    re_deg: float
    te_m: float


def _cells(path: Path) -> list[tuple[int, list[str]]]:
    """(line number, tab-separated cells) of the data lines of a text file."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", source=path) from None
    out = []
    for n, line in enumerate(text.splitlines(), start=1):
        if line.strip() and not line.lstrip().startswith("#"):
            out.append((n, line.rstrip("\n").split("\t")))
    return out


def _num(text: str, what: str, path: Path, line: int) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{what}: expected a number, got {text!r}", source=path,
                         line=line) from None
    if not math.isfinite(v):
        raise InputError(f"{what}: not finite ({text})", source=path, line=line)
    return v


def _int(text: str, what: str, path: Path, line: int) -> int:
    try:
        return int(text)
    except ValueError:
        raise InputError(f"{what}: expected an integer, got {text!r}", source=path,
                         line=line) from None


def read_index(path: Path) -> list[_IndexRow]:
    """TP rows of an index file, ordered by their npz row."""
    rows = []
    for line, c in _cells(path):
        if len(c) != 10:
            raise InputError(f"expected 10 tab-separated columns, got {len(c)}", source=path,
                             line=line)
        if c[3] != "TP":
            if c[3] not in ("FP", "FN"):
                raise InputError(f"column 4 must be TP, FP or FN, got {c[3]!r}", source=path,
                                 line=line)
            continue
        rows.append(_IndexRow(
            line=line, scene_id=_int(c[0], "scene", path, line),
            im_id=_int(c[1], "frame", path, line), npz_row=_int(c[2], "npz index", path, line),
            visib=_num(c[4], "visibility", path, line),
            score=_num(c[5], "score", path, line),
            re_deg=_num(c[6], "rotation error", path, line),
            te_m=_num(c[7], "translation error", path, line)))
    rows.sort(key=lambda r: r.npz_row)
    if [r.npz_row for r in rows] != list(range(len(rows))):
        raise InputError("TP rows do not index the npz rows 0..K-1 exactly once", source=path)
    return rows


def read_gripper_results(path: Path) -> list[bool]:
    """Outcome of trials 1..K (True = success)."""
    out = []
    for line, tab_cells in _cells(path):
        c = "\t".join(tab_cells).split()  # tabs or spaces
        if len(c) != 2:
            raise InputError(f"expected 2 columns (trial, outcome), got {len(c)}",
                             source=path, line=line)
        k = _int(c[0], "trial number", path, line)
        if k != len(out) + 1:
            raise InputError(f"trial numbers must run 1, 2, ...; expected {len(out) + 1}, "
                             f"got {k}", source=path, line=line)
        if c[1] not in ("0", "1"):
            raise InputError(f"outcome must be 0 or 1, got {c[1]!r}", source=path, line=line)
        out.append(c[1] == "1")
    return out


def read_bop_metrics(path: Path) -> dict[tuple[int, int, int], tuple[float, float, float] | None]:
    """(scene, frame, obj_id) -> (MSSD mm, MSPD px, ADD(-S) mm); None when ambiguous."""
    out: dict[tuple[int, int, int], tuple[float, float, float] | None] = {}
    for line, c in _cells(path):
        if len(c) != 19:
            raise InputError(f"expected 19 tab-separated columns, got {len(c)}", source=path,
                             line=line)
        key = (_int(c[0], "scene", path, line), _int(c[1], "frame", path, line),
               _int(c[2], "object id", path, line))
        vals = (1000.0 * _num(c[15], "MSSD", path, line), _num(c[16], "MSPD", path, line),
                1000.0 * _num(c[17], "ADD(-S)", path, line))
        out[key] = None if key in out else vals
    return out


def _rigid(T: np.ndarray, what: str, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(R, t_mm) of a metres 4x4 transform, checked."""
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError(f"{what}: not a finite 4x4 transform", source=path)
    R = T[:3, :3]
    problem = rotation_problem(R, GT_ORTHO_TOL)
    if problem:
        raise InputError(f"{what}: not a rotation ({problem})", source=path)
    return R.copy(), 1000.0 * T[:3, 3]


def view_ray_error_mm(t_gt_mm: np.ndarray, t_est_mm: np.ndarray) -> float:
    """|component of t_est - t_gt along the unit camera ray through t_gt| (mm)."""
    ray = t_gt_mm / np.linalg.norm(t_gt_mm)
    return float(abs(np.dot(t_est_mm - t_gt_mm, ray)))


def read_published(root: Path | str, log: Callable[[str], None] | None = None,
                   ) -> list[TrialRow]:
    """All pose pairs x grippers of the published data under ``root`` as TrialRows."""
    root = Path(root)
    est_root = root / "Pose-Estimates"
    if not est_root.is_dir():
        raise InputError("no Pose-Estimates/ directory (expected the authors' layout: "
                         "Pose-Estimates/, Parallel-Gripper/, Underactuated-Gripper/, "
                         "BOP-Metrics/)", source=root)
    npzs = []
    for p in est_root.rglob("pose_data_*.npz"):
        m = _NPZ.match(p.name)
        if not m:
            raise InputError("unexpected file name (want pose_data_<ds>-<obj>-<est>.npz)",
                             source=p)
        ds, obj, est = m.group(1), int(m.group(2)), m.group(3)
        if ds not in _DATASETS:
            raise InputError(f"unknown dataset {ds!r} (known: {', '.join(_DATASETS)})", source=p)
        npzs.append((est.lower(), _DATASETS[ds], obj, ds, m.group(3), p))
    if not npzs:
        raise InputError("no pose_data_*.npz files found", source=est_root)
    npzs.sort(key=lambda x: x[:3])
    seen = Counter((e, d, o) for e, d, o, *_ in npzs)
    dup = [k for k, n in seen.items() if n > 1]
    if dup:
        raise InputError(f"estimator/dataset/object {dup[0]} appears in several weights "
                         "directories; keep one", source=est_root)

    metrics_cache: dict[Path, dict] = {}
    rows: list[TrialRow] = []
    say = log or (lambda s: None)
    for est, dataset, obj_id, ds_tag, est_tag, npz_path in npzs:
        rel = npz_path.parent.relative_to(est_root)
        stem = f"{ds_tag}-{obj_id}-{est_tag}"
        index = read_index(npz_path.parent / f"{stem}.txt")
        try:
            with np.load(npz_path, allow_pickle=False) as data:
                T_gt, T_est = np.asarray(data["T_gt"], float), np.asarray(data["T_est"], float)
        except (OSError, ValueError, KeyError) as exc:
            raise InputError(f"cannot read T_gt/T_est: {exc}", source=npz_path) from None
        K = len(T_gt)
        if T_est.shape != T_gt.shape or T_gt.shape[1:] != (4, 4):
            raise InputError(f"T_gt {T_gt.shape} and T_est {T_est.shape} must both be "
                             "(K, 4, 4)", source=npz_path)
        if len(index) != K:
            raise InputError(f"index lists {len(index)} TP rows, the npz has {K} pose pairs",
                             source=npz_path.parent / f"{stem}.txt")
        outcomes: dict[str, list[bool]] = {}
        for gdir, gname in GRIPPERS:
            rp = root / gdir / rel / f"{stem}-{gname}-results.txt"
            if not rp.is_file():
                say(f"  {est} {dataset} obj {obj_id}: no {gname} results ({rp.name})")
                continue
            res = read_gripper_results(rp)
            if len(res) != K:
                raise InputError(f"{len(res)} trials, but the npz has {K} pose pairs "
                                 f"({npz_path.name})", source=rp)
            outcomes[gname] = res
        mp = root / "BOP-Metrics" / rel / f"{ds_tag}-{est_tag}.txt"
        if mp not in metrics_cache:
            metrics_cache[mp] = read_bop_metrics(mp) if mp.is_file() else {}
            if not mp.is_file():
                say(f"  {est} {dataset}: no BOP metrics file ({mp.name})")
        metrics = metrics_cache[mp]

        occurrences: Counter = Counter()
        n_no_metrics = 0
        for k, ix in enumerate(index):
            img = (ix.scene_id, ix.im_id)
            gt_id = occurrences[img]
            occurrences[img] += 1
            R_gt, t_gt = _rigid(T_gt[k], f"T_gt[{k}]", npz_path)
            R_est, t_est = _rigid(T_est[k], f"T_est[{k}]", npz_path)
            m = metrics.get((ix.scene_id, ix.im_id, obj_id))
            if m is None or gt_id > 0:
                m, n_no_metrics = None, n_no_metrics + 1
            common = dict(estimator=est, dataset=dataset, scene_id=ix.scene_id,
                          im_id=ix.im_id, obj_id=obj_id, gt_id=gt_id, score=ix.score,
                          visib_fract=ix.visib, gt_R=R_gt, gt_t=t_gt, est_R=R_est,
                          est_t=t_est, re_deg=ix.re_deg, te_mm=1000.0 * ix.te_m,
                          te_view_mm=view_ray_error_mm(t_gt, t_est),
                          mssd_mm=None if m is None else m[0],
                          mspd_px=None if m is None else m[1],
                          add_s_mm=None if m is None else m[2])
            for gname, res in outcomes.items():
                rows.append(TrialRow(gripper=gname, success=res[k], **common))
        dups = sum(n - 1 for n in occurrences.values() if n > 1)
        rates = ", ".join(f"{g} {sum(r) / K:.3f}" if K else f"{g} -" for g, r in outcomes.items())
        say(f"{est:>10} {dataset:<4} obj {obj_id:>2}: {K:>4} pose pairs, success {rates}"
            + (f", {n_no_metrics} without BOP metrics" if n_no_metrics else "")
            + (f", {dups} repeated (image, object)" if dups else ""))
    return rows
