"""Success against error, published and simulated, on the same pose pairs: where is the
simulator more tolerant than the authors' trials?

Every published pose pair of the chosen cells is simulated as shipped (the reference grasps
as written, nothing tuned), then the pairs are binned by the authors' rotation error and,
separately, by their translation error; each bin gives the published and the simulated
success rate. A bin where the simulated rate is well above the published one is error the
simulator forgives and the authors' trials did not.

    python -m grasp_eval.error_bins --published DIR --dataset ycbv --dataset-dir BOP_DIR
        --out FILE.json [--gripper parallel] [--objects 5,12] [--jobs J]
    python -m grasp_eval.error_bins --markdown FILE.json

Simulated trials go to FILE.json.trials.jsonl as they finish (an interrupted run resumes).
"""
from __future__ import annotations

import sys
from typing import Any, Sequence

import numpy as np

from grasp_eval_core.errors import InputError

from . import check_cli

ROTATION_BINS_DEG = (0.0, 2.0, 4.0, 8.0, 16.0, 180.0)
TRANSLATION_BINS_MM = (0.0, 5.0, 10.0, 20.0, 40.0, 1e9)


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


def report(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per (object, gripper): the rotation and translation bins of its simulated rows."""
    cells: dict[tuple[int, str], list[dict[str, Any]]] = {}
    for r in rows:
        cells.setdefault((r["obj_id"], r["gripper"]), []).append(r)
    out = []
    for (obj, gripper), rs in sorted(cells.items()):
        pub, sim = [r["published"] for r in rs], [r["sim"] for r in rs]
        out.append({"obj_id": obj, "gripper": gripper, "pairs": len(rs),
                    "published": float(np.mean(pub)), "simulated": float(np.mean(sim)),
                    "rotation": binned([r["re_deg"] for r in rs], pub, sim, ROTATION_BINS_DEG),
                    "translation": binned([r["te_mm"] for r in rs], pub, sim, TRANSLATION_BINS_MM)})
    return {"cells": out}


def _bin_label(b: dict[str, Any], unit: str, top: float) -> str:
    return f"≥{b['lo']:g} {unit}" if b["hi"] >= top else f"{b['lo']:g}-{b['hi']:g} {unit}"


def markdown(rep: dict[str, Any]) -> str:
    lines = []
    for c in rep["cells"]:
        lines.append(f"**object {c['obj_id']}, {c['gripper']}** ({c['pairs']} pairs; published "
                     f"{c['published']:.3f}, simulated {c['simulated']:.3f})\n")
        for kind, unit, top in (("rotation", "deg", ROTATION_BINS_DEG[-1]),
                                ("translation", "mm", TRANSLATION_BINS_MM[-1])):
            bins = [b for b in c[kind] if b["pairs"]]
            lines.append(f"| {kind} error | " + " | ".join(_bin_label(b, unit, top) for b in bins) + " |")
            lines.append("| --- |" + " ---: |" * len(bins))
            lines.append("| pairs | " + " | ".join(str(b["pairs"]) for b in bins) + " |")
            lines.append("| published | " + " | ".join(f"{b['published']:.2f}" for b in bins) + " |")
            lines.append("| simulated | " + " | ".join(f"{b['simulated']:.2f}" for b in bins) + " |\n")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = check_cli.parser("grasp_eval.error_bins", __doc__)
    p.add_argument("--gripper", default="parallel", choices=("parallel", "underactuated"))
    p.add_argument("--objects", default="", help="comma-separated object ids (default: all)")
    args = p.parse_args(argv)

    def compute() -> dict[str, Any]:
        from mujoco_grasp_sim.calibration import published_trials, run_as_written

        try:
            objects = {int(o) for o in args.objects.split(",") if o}
        except ValueError:
            raise InputError(f"--objects: expected comma-separated ids, got {args.objects!r}") from None
        trials = [t for t in published_trials(args.published, args.dataset, grippers=(args.gripper,))
                  if not objects or t.obj_id in objects]
        if not trials:
            raise InputError(f"no published pairs for {args.gripper} and objects {sorted(objects)}",
                             source=args.published)
        return report(run_as_written(trials, args.dataset_dir, args.jobs, args.out))

    return check_cli.run(p, args, "error_bins", compute, markdown)


if __name__ == "__main__":
    sys.exit(main())
