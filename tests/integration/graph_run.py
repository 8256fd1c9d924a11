"""Shared by the graph tests: a tiny dataset with a noisy results file, and helpers that
start `./grasp-eval run`, hold its bridge at a moment of the run's end (BridgeHold), and look
at what it left behind."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import REPO_ROOT
from grasp_eval.node_launcher import running
from grasp_eval_core.bop import BopDataset
from grasp_eval_core.demo_dataset import make_demo_dataset
from pose_estimate_bridge.node import HOLD_DONE, HOLD_EXIT, HOLD_START, TEST_HOLD_ENV

GRASP_EVAL = str(REPO_ROOT / "grasp-eval")


def make_tiny(root: Path) -> dict:
    """A one-scene demo dataset and a results file of one noisy estimator on it."""
    ds_dir = make_demo_dataset(root / "data", seed=3, n_scenes=1, images_per_scene=2)
    ds = BopDataset(ds_dir)
    rng = np.random.default_rng(1)
    lines = ["scene_id,im_id,obj_id,score,R,t,time"]
    pairs = 0
    for scene in ds.scene_ids():
        for im in ds.image_ids(scene):
            for gt in ds.gt(scene, im):
                if gt.visib_fract is not None and gt.visib_fract < 0.5:
                    continue
                R = Rotation.from_rotvec(rng.normal(0, 0.04, 3)).as_matrix() @ gt.R
                t = gt.t_mm + rng.normal(0, [3, 3, 15])
                lines.append(f"{scene},{im},{gt.obj_id},0.9,{' '.join(f'{v:.9f}' for v in R.ravel())},"
                             f"{' '.join(f'{v:.4f}' for v in t)},-1")
                pairs += 1
    results = root / "noisy_ycbv-test.csv"
    results.write_text("\n".join(lines) + "\n")
    return {"dataset": ds_dir, "results": results, "pairs": pairs, "bags": root / "bags"}


def run_cmd(tiny: dict, bag: str | None, *extra: str, bags: Path | None = None,
            plots: bool = False, margins: bool = False) -> list[str]:
    """`grasp-eval run` on the tiny inputs; without the report's PNGs unless ``plots`` and
    without the reference grasps' margins unless ``margins`` (the trials and tables are what
    these tests compare; test_graph draws the plots and measures one object's margins)."""
    return [GRASP_EVAL, "run", "--dataset", str(tiny["dataset"]), "--results", str(tiny["results"]),
            *(["--bag", bag] if bag else []), "--bags-dir", str(bags or tiny["bags"]), "--quiet",
            *([] if margins else ["--no-margins"]), *([] if plots else ["--no-plots"]), *extra]


def exactly_once(rows: list, pairs: int, grippers: tuple[str, ...]) -> None:
    keys = [r.id for r in rows]
    assert len(keys) == len(set(keys)), "a trial was written twice"
    assert len(rows) == pairs * len(grippers)
    for g in grippers:
        assert sum(r.gripper == g for r in rows) == pairs
    assert all(r.success is not None and r.te_mm is not None for r in rows)


def node_pids(run_dir: Path, node: str = "") -> list[int]:
    """Pids of the run's running node processes (all of them, or the one named `node`), from
    the pid files the graph writes (logs/<node>.pid) at each (re)start."""
    files = [run_dir / "logs" / f"{node}.pid"] if node else sorted((run_dir / "logs").glob("*.pid"))
    pids = []
    for f in files:
        try:
            pid = int(f.read_text())
        except (OSError, ValueError):
            continue
        if running(pid) and str(run_dir).encode() in _cmdline(pid):  # not a reused pid
            pids.append(pid)
    return pids


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def run_pids(run_dir: Path) -> list[int]:
    """Every process of a run: its node launcher and the nodes it forked (which share its
    command line), and any node started as a process of its own."""
    out = subprocess.run(["pgrep", "-f", str(run_dir)], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


def wait_rows(csv: Path, n: int, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if csv.exists() and len(csv.read_text().splitlines()) - 1 >= n:
            return
        assert proc.poll() is None, f"the run ended before {csv} had {n} rows"
        time.sleep(0.1)
    raise AssertionError(f"{csv} never reached {n} rows")


def proc_state(pid: int) -> str:
    """The state letter in /proc/PID/stat ("T": stopped), "" once the process is gone."""
    try:  # the state follows the ")" that closes the command name
        return Path(f"/proc/{pid}/stat").read_bytes().rpartition(b")")[2].split()[0].decode()
    except (OSError, IndexError):
        return ""


class BridgeHold:
    """The bridge's one-shot test hook (pose_estimate_bridge.node.hold_for_test), armed at
    `point`: HOLD_START (before it reads its inputs or says anything), HOLD_DONE
    (every trial is in the table, the end not announced yet) or HOLD_EXIT (the end
    announced and acknowledged, the bridge about to exit). The bridge that gets
    there stops itself with SIGSTOP, so the run cannot end before `release()`: a test makes
    its moment instead of racing for it. Start the run script with `env()`; arm holds
    through the `bridge_hold` fixture, which releases any left holding when the test ends."""

    def __init__(self, path: Path, point: str) -> None:
        assert point in (HOLD_START, HOLD_DONE, HOLD_EXIT), point
        self.path, self.point = path, point
        path.write_text(point)

    def env(self, base: dict[str, str] | None = None) -> dict[str, str]:
        """The run script's environment: it hands it on to every node (grasp_eval.graph)."""
        return {**(os.environ if base is None else base), TEST_HOLD_ENV: str(self.path)}

    @property
    def taken(self) -> bool:
        """A bridge has got to the point (it is stopped there, or stopping)."""
        return not self.path.exists()

    def disarm(self) -> bool:
        """No bridge holds from now on; False if one has taken the hold already."""
        try:
            self.path.unlink()  # the bridge claims the hold by renaming the file: one of us wins
            return True
        except FileNotFoundError:
            return False

    def bridges(self) -> list[int]:
        """Pids of the bridges that have claimed this hold (the bridge renames the file to
        <file>.<pid>; in any of test_multihost's host namespaces too: they share the files)."""
        return [int(p.suffix[1:]) for p in self.path.parent.glob(f"{self.path.name}.*")
                if p.suffix[1:].isdigit()]

    def wait_held(self, proc: subprocess.Popen | None = None, timeout: float = 120) -> int:
        """The pid of the bridge once it has stopped itself at the point; fails at once if
        `proc` (the run script) ends first."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.taken:
                held = [p for p in self.bridges() if proc_state(p) == "T"]
                if held:
                    return held[0]
            assert proc is None or proc.poll() is None, (
                f"the run ended before its bridge held at {self.point!r} "
                f"(did {TEST_HOLD_ENV} reach the bridge?)")
            time.sleep(0.05)
        raise AssertionError(f"no bridge held at {self.point!r} within {timeout:.0f} s")

    def release(self) -> None:
        """Let the run end: disarm the hook, or continue (SIGCONT) the bridge that holds."""
        if not self.disarm():
            os.kill(self.wait_held(), signal.SIGCONT)

    def close(self) -> None:
        """After the test, passed or failed: no bridge of this hook stays stopped."""
        self.disarm()
        for pid in self.bridges():
            if proc_state(pid) == "T":
                os.kill(pid, signal.SIGCONT)


@pytest.fixture
def bridge_hold(tmp_path: Path) -> Iterator[Callable[[str], BridgeHold]]:
    """`bridge_hold(point)` arms a BridgeHold; at the test's end, whatever its outcome, none
    is left holding a run (a failed test's run then ends by itself, as without the hook)."""
    holds: list[BridgeHold] = []

    def arm(point: str) -> BridgeHold:
        holds.append(BridgeHold(tmp_path / f"bridge-{len(holds)}.hold", point))
        return holds[-1]

    yield arm
    for hold in holds:
        hold.close()
