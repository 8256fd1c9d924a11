"""calibration.run_trials on several processes, for real (MuJoCo, CoACD, spawned workers):
it finishes in a process that has already run CoACD, and a worker that dies ends the run
with a clear error, keeping what was finished, and the same call resumes after it.

Why: the workers used to be forked, and a child forked from a process whose OpenMP threads
have run hangs in its first CoACD decomposition (a pytest process that had decomposed a
mesh waited out its 600 s timeout); a killed worker left the pool waiting forever.
"""
from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from grasp_eval_core.bop import BopDataset
from grasp_eval_core.demo_dataset import make_demo_dataset
from mujoco_grasp_sim.calibration import PublishedTrial, SimulatorProcessDied, run_trials
from mujoco_grasp_sim.objects import is_convex


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> tuple[Path, int]:
    """The demo dataset and its non-convex object with the fewest faces (the quickest one
    that CoACD decomposes: a convex mesh is its own single part)."""
    root = Path(make_demo_dataset(tmp_path_factory.mktemp("demo"), n_scenes=1, images_per_scene=1))
    dataset = BopDataset(root, models_only=True)
    meshes = {o: trimesh.load(dataset.model_path(o), force="mesh") for o in dataset.models_info}
    faces = {o: len(m.faces) for o, m in meshes.items() if not is_convex(m)}
    return root, min(faces, key=faces.get)


def _tasks(obj: int, n: int) -> list[tuple[PublishedTrial, str]]:
    """n zero-error trials of one object with the parallel gripper (the pose pair is one
    pose twice: the hand goes where the reference grasp says)."""
    T = np.eye(4)
    T[2, 3] = 0.8
    return [(PublishedTrial("zebrapose", obj, "parallel", k, T, T.copy(), 1, 0.0, 0.0),
             "as_configured/reference") for k in range(n)]


@pytest.mark.timeout(300)  # the forked workers hung here until this timeout
def test_workers_finish_after_coacd_ran_in_this_process(demo, tmp_path, monkeypatch) -> None:
    import coacd

    root, obj = demo
    monkeypatch.setenv("GRASP_EVAL_CACHE", str(tmp_path / "cache"))  # cold: the object is decomposed
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    # OpenMP threads start in this thread (a fork from another thread would not inherit them)
    coacd.run_coacd(coacd.Mesh(box.vertices, box.faces), max_convex_hull=2)
    rows = run_trials(_tasks(obj, 4), root, 2, tmp_path / "r.json.trials.jsonl")
    assert [r["index"] for r in rows] == [0, 1, 2, 3]
    assert all(r["sim"] in (0, 1) and r["wall_time_s"] > 0 for r in rows)
    assert list((tmp_path / "cache" / "coacd").glob("*.npz")), "nothing was decomposed"


def test_a_worker_that_dies_ends_the_run_clearly_and_the_same_call_resumes(demo, tmp_path) -> None:
    import multiprocessing as mp

    root, obj = demo
    checkpoint = tmp_path / "r.json.trials.jsonl"
    tasks = _tasks(obj, 40)
    errors: list[BaseException] = []

    def go() -> None:
        try:
            run_trials(tasks, root, 2, checkpoint)
        except BaseException as exc:  # noqa: BLE001 (handed to the test thread)
            errors.append(exc)

    run = threading.Thread(target=go, daemon=True)
    run.start()
    deadline = time.monotonic() + 300
    while not (checkpoint.is_file() and checkpoint.read_text().count("\n") >= 1):
        assert time.monotonic() < deadline and run.is_alive(), "no trial finished within 300 s"
        time.sleep(0.2)
    workers = [p for p in mp.active_children() if p.pid is not None]
    assert len(workers) == 2
    for p in workers:  # freeze both, so the run cannot end before one is killed
        os.kill(p.pid, signal.SIGSTOP)
    os.kill(workers[0].pid, signal.SIGKILL)
    os.kill(workers[1].pid, signal.SIGCONT)
    run.join(timeout=120)
    assert not run.is_alive(), "the run still waits for a killed worker"
    assert len(errors) == 1 and isinstance(errors[0], SimulatorProcessDied), errors
    assert "resumes" in str(errors[0])
    kept = [json.loads(line) for line in checkpoint.read_text().splitlines()]
    assert 1 <= len(kept) < len(tasks)
    # the same call simulates only what is missing (here in this process: quicker)
    rows = run_trials(tasks, root, 1, checkpoint)
    assert [r["index"] for r in rows] == list(range(40))
    lines = checkpoint.read_text().splitlines()
    assert len(lines) == 40 and len({json.loads(line)["key"] for line in lines}) == 40
