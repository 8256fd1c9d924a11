"""Simulator benchmark: trial overhead, trials per second, and timestep independence.

    python -m mujoco_grasp_sim.bench [--quick] [--dataset DIR] [--out FILE.json]

With ``--dataset`` (e.g. real meshes), 1 and 2 also run on the demo proxies in the same run
and are printed side by side, with the ratio of trials per second.

1. Overhead: a trial's wall time against the time spent in its own ``mj_step`` calls (the
   same model, steps and contacts; goal: < 10%); bare stepping of the same step count from
   the rest state (no contacts) is shown for scale.
2. Throughput: trials per second on one core, per gripper.
3. Timestep: outcomes of randomly perturbed trials (fixed seed) at dt and at dt/2 must agree
   (>= 200 trials by default, 40 with --quick).
4. Hold: the same perturbed trials with the settled-object early stop of the hold (sim.yaml
   ``hold_settled_*``) against the full 15 s hold: outcome agreement, largest difference of
   the final deviation, and the speed-up.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from grasp_eval_core.se3 import make_T
from grasp_eval_core.study import YCBV_OBJECTS

from . import config as cfg

OBJECTS = YCBV_OBJECTS


def perturbations(n: int, seed: int, t_sigma: float = 0.012, r_sigma_deg: float = 6.0,
                  objects: tuple[int, ...] = OBJECTS) -> list[tuple[int, np.ndarray]]:
    """(obj_id, object-frame error transform) pairs: Gaussian translation and rotation."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        R = Rotation.from_rotvec(np.radians(r_sigma_deg) * rng.normal(size=3)).as_matrix()
        out.append((objects[k % len(objects)], make_T(R, t_sigma * rng.normal(size=3))))
    return out


def simulated_objects(grasps: Any, dataset: Any) -> tuple[int, ...]:
    """The dataset's objects that have a (feasible) hand-made reference grasp for the
    gripper of ``grasps`` (a GraspSource)."""
    with_grasp = {o for (o, g), ref in grasps.reference_grasps.items()
                  if g == grasps.gripper and not ref.infeasible}
    return tuple(o for o in dataset.obj_ids() if o in with_grasp)


def throughput(runner: Any, grasps: Any,
               cases: list[tuple[int, np.ndarray]]) -> tuple[dict[str, float], list[Any]]:
    """Trials per second on one core over the cases (models built beforehand), the overhead
    of the trials over their own mj_step calls summed over all of them; and the outcomes."""
    for o, _ in cases:
        runner.scene(o)
    t0 = time.perf_counter()
    outs = [runner.run(grasps.get(o), np.eye(4), E) for o, E in cases]
    wall = time.perf_counter() - t0
    step = sum(out.step_wall_s for out in outs)
    sim_s = sum(out.sim_time_s for out in outs)
    return {"n": len(cases), "wall_s": wall, "trials_per_s_per_core": len(cases) / wall,
            "overhead": sum(out.wall_time_s for out in outs) / step - 1.0,
            # Wall time per simulated second: the cost of the physics itself, whatever the
            # outcomes (a failed trial ends early, a held grasp runs its hold).
            "wall_per_sim_s": wall / sim_s if sim_s else float("nan"),
            "success_rate": float(np.mean([out.success for out in outs]))}, outs


def side_by_side(name: str, on_dataset: dict[str, float], proxies: Any, gripper: str,
                 n: int, seed: int) -> dict[str, Any]:
    """The dataset's throughput (measured by the caller) beside the proxies' on as many
    perturbed trials, with the same gripper, in the same run."""
    from .grasp_source import runner_and_grasps

    runner, grasps = runner_and_grasps(proxies, gripper)
    on_proxies, _ = throughput(runner, grasps,
                               perturbations(n, seed, objects=simulated_objects(grasps, proxies)))
    ratio = on_proxies["trials_per_s_per_core"] / on_dataset["trials_per_s_per_core"]
    d, p = on_dataset, on_proxies
    print(f"{gripper:13s} {name} meshes {d['trials_per_s_per_core']:.2f} trials/s/core "
          f"(overhead {100 * d['overhead']:.1f}%, success {d['success_rate']:.2f}) | proxies "
          f"{p['trials_per_s_per_core']:.2f} trials/s/core (overhead {100 * p['overhead']:.1f}%, "
          f"success {p['success_rate']:.2f}) | proxies / meshes {ratio:.2f}x "
          f"({n} perturbed trials each)", flush=True)
    per_sim = d["wall_per_sim_s"] / p["wall_per_sim_s"]
    print(f"{'':13s} per simulated second: meshes {1000 * d['wall_per_sim_s']:.1f} ms, proxies "
          f"{1000 * p['wall_per_sim_s']:.1f} ms of wall time: meshes / proxies {per_sim:.2f}x "
          "(the trials/s ratio also carries the outcome mix: a success runs its whole hold)",
          flush=True)
    return {"dataset": d, "proxies": p, "proxies_over_dataset_speed": ratio,
            "dataset_over_proxies_wall_per_sim_s": per_sim}


def bare_step_time(runner: Any, grasp: Any, n_steps: int) -> float:
    """Wall time of n_steps plain mj_step calls on the trial's model from the rest state."""
    scene, _ = runner.scene(grasp.obj_id)
    data = mujoco.MjData(scene.model)
    runner._reset(scene, data, _plan(runner, grasp))
    t0 = time.perf_counter()
    mujoco.mj_step(scene.model, data, nstep=n_steps)
    return time.perf_counter() - t0


def _plan(runner: Any, grasp: Any) -> Any:
    from .plan import make_plan

    scene, _ = runner.scene(grasp.obj_id)
    return make_plan(grasp, scene.obj.canonical_pose, np.eye(4),
                     np.eye(4), float(runner.sim.trial.stage0_clearance_m))


def overhead(runner: Any, grasp: Any, repeats: int) -> dict[str, float]:
    """Trial wall time vs the time of its own mj_step calls (same model, same steps, same
    contacts), plus bare stepping of the same step count from rest for scale."""
    trial_s, step_s, bare_s = [], [], []
    steps = 0
    for _ in range(repeats):
        out = runner.run(grasp, np.eye(4), np.eye(4))
        steps = int(round(out.sim_time_s / runner.scene(grasp.obj_id)[0].model.opt.timestep))
        trial_s.append(out.wall_time_s)
        step_s.append(out.step_wall_s)
        bare_s.append(bare_step_time(runner, grasp, steps))
    t, s, b = float(np.median(trial_s)), float(np.median(step_s)), float(np.median(bare_s))
    return {"obj_id": grasp.obj_id, "steps": steps, "trial_wall_s": t, "mj_step_wall_s": s,
            "overhead": t / s - 1.0, "bare_step_from_rest_wall_s": b}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mujoco_grasp_sim.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer trials (40 for the dt check)")
    ap.add_argument("--dataset", type=Path, help="BOP dataset (default: the demo dataset)")
    ap.add_argument("--trials", type=int, help="perturbed trials for the dt check")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, help="write the numbers as JSON")
    args = ap.parse_args(argv)
    from grasp_eval_core.bop import BopDataset

    from .calibration import demo_dataset_dir
    from .grasp_source import runner_and_grasps
    from .trial import TrialRunner, TrialSettings

    dataset = BopDataset(args.dataset or demo_dataset_dir(), models_only=True)
    n_dt = args.trials or (40 if args.quick else 200)
    dt = float(cfg.sim_config().physics.timestep)
    report: dict[str, Any] = {"timestep_s": dt, "grippers": {}}
    proxies = BopDataset(demo_dataset_dir(), models_only=True) if args.dataset else None
    for gripper in cfg.GRIPPERS:
        runner, grasps = runner_and_grasps(dataset, gripper)
        fine = TrialRunner(dataset, gripper, TrialSettings(sim={"physics": {"timestep": dt / 2}}))
        objects = simulated_objects(grasps, dataset)
        for o in objects:
            runner.scene(o)
            fine.scene(o)
        ov = overhead(runner, grasps.get(5 if 5 in objects else objects[0]), 2 if args.quick else 5)
        cases = perturbations(n_dt // len(cfg.GRIPPERS), args.seed, objects=objects)
        coarse, coarse_out = throughput(runner, grasps, cases)
        t_coarse = coarse["wall_s"]
        # the same grasps: they depend on the hand, not on the physics settings
        fine_out = [fine.run(grasps.get(o), np.eye(4), E) for o, E in cases]
        agree = [a.success == b.success for a, b in zip(coarse_out, fine_out)]
        full = TrialRunner(dataset, gripper, TrialSettings(sim={"trial": {"hold_settled_window_s": 0.0}}))
        for o in objects:
            full.scene(o)
        t0 = time.perf_counter()
        full_out = [full.run(grasps.get(o), np.eye(4), E) for o, E in cases]
        t_full = time.perf_counter() - t0
        hold_agree = [a.success == b.success for a, b in zip(coarse_out, full_out)]
        report["grippers"][gripper] = {
            "overhead": ov,
            "trials_per_s_per_core": len(cases) / t_coarse,
            "mean_trial_wall_s": t_coarse / len(cases),
            "dt_check": {"n": len(cases), "agreement": float(np.mean(agree)),
                         "success_rate_dt": float(np.mean([a.success for a in coarse_out])),
                         "success_rate_dt_half": float(np.mean([b.success for b in fine_out])),
                         "disagreements": [int(i) for i, a in enumerate(agree) if not a]},
            "hold_check": {"n": len(cases), "agreement": float(np.mean(hold_agree)),
                           "max_final_dev_diff_m": float(max(abs(a.final_dev_m - b.final_dev_m)
                                                             for a, b in zip(coarse_out, full_out))),
                           "speedup": t_full / t_coarse,
                           "full_hold_trials_per_s_per_core": len(cases) / t_full,
                           "disagreements": [int(i) for i, a in enumerate(hold_agree) if not a]}}
        if proxies is not None:
            report.setdefault("side_by_side", {})[gripper] = side_by_side(
                dataset.name, coarse, proxies, gripper, len(cases), args.seed)
        g = report["grippers"][gripper]
        print(f"{gripper:13s} dt {dt * 1000:.1f} ms: trial {ov['trial_wall_s']:.3f} s vs its "
              f"mj_step calls {ov['mj_step_wall_s']:.3f} s ({ov['steps']} steps; bare from rest "
              f"{ov['bare_step_from_rest_wall_s']:.3f} s): overhead "
              f"{100 * ov['overhead']:.1f}%; {g['trials_per_s_per_core']:.2f} trials/s/core; "
              f"dt vs dt/2 agreement {g['dt_check']['agreement']:.3f} on {len(cases)} perturbed "
              f"trials (success {g['dt_check']['success_rate_dt']:.2f} / "
              f"{g['dt_check']['success_rate_dt_half']:.2f})")
        h = g["hold_check"]
        print(f"{'':13s} settled-hold stop vs full 15 s hold: agreement {h['agreement']:.3f}, "
              f"max |final dev diff| {1000 * h['max_final_dev_diff_m']:.2f} mm, speed-up "
              f"{h['speedup']:.2f}x ({h['full_hold_trials_per_s_per_core']:.2f} -> "
              f"{g['trials_per_s_per_core']:.2f} trials/s/core)")
    if args.out:
        args.out.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
