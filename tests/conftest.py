"""Test-session setup shared by every test.

ROS isolation: each pytest session (and each of its xdist worker processes) gets its own
ROS_DOMAIN_ID (from domain_coordinator, which hands out ids no other live process holds)
and loopback-only discovery, before any test can start a node or a subprocess.
"""
from __future__ import annotations

import contextlib
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
# tools/run-tests looks in the same place to choose its number of processes
SHARED_DATA = Path(os.environ.get("GRASP_EVAL_SHARED", REPO_ROOT.parent / "shared")) / "data"


_domain_stack = contextlib.ExitStack()


def _reserve_ros_domain() -> int:
    """A ROS_DOMAIN_ID no other live test session holds, kept until the session ends."""
    from domain_coordinator import domain_id

    start = random.randrange(100)
    counter = iter(range(start, start + 100))
    return _domain_stack.enter_context(domain_id(lambda: next(counter) % 100 + 1))


def pytest_configure(config: pytest.Config) -> None:
    # Before any test starts a node or a subprocess: own domain, loopback-only discovery.
    os.environ["ROS_DOMAIN_ID"] = str(_reserve_ros_domain())
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_STATIC_PEERS", None)
    _own_simulator_cache(config)
    config.addinivalue_line("markers", "shared_data: optional test that needs ../shared/data")
    config.addinivalue_line("markers", "ros: integration test with real ROS 2 processes")


def _own_simulator_cache(config: pytest.Config) -> None:
    """Test processes side by side (tools/run-tests: pytest-xdist) each get a simulator cache
    of their own, so two never decompose or plan the same object into the same file at once.
    Each starts from a copy of one filled before they start (prewarm_cache.py): the demo
    objects' collision parts, which nearly every graph test needs, are then computed once
    per session (and kept for the next), not once per process."""
    base = Path(os.environ.get("GRASP_EVAL_CACHE", REPO_ROOT / ".cache"))
    seed = base / "test-seed"
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker:
        own = base / f"test-{worker}"
        if seed.is_dir():
            shutil.copytree(seed, own, dirs_exist_ok=True)
        os.environ["GRASP_EVAL_CACHE"] = str(own)
    elif getattr(config.option, "numprocesses", None) and not config.option.collectonly:
        done = subprocess.run([sys.executable, str(Path(__file__).with_name("prewarm_cache.py"))],
                              env={**os.environ, "GRASP_EVAL_CACHE": str(seed)},
                              capture_output=True, text=True, timeout=900)
        if done.returncode != 0:  # the tests that need it will say what is wrong
            print(f"conftest: prewarming {seed} failed:\n{done.stderr[-2000:]}", file=sys.stderr)


# The files that take longest, longest first (measured with --durations; the optional ones
# with ../shared). tools/run-tests hands whole files to its processes in collection order
# (--dist loadfile --no-loadscope-reorder): the long ones start first, so no process is left
# with a long file at the end while the other idles.
LONGEST_FIRST = (
    "optional/test_synthesis_ycb_extra.py", "optional/test_synthesised_grasps_real.py",
    "optional/test_lmo_end_to_end.py", "optional/test_leaderboard_rebuild.py",
    "integration/test_faults.py", "unit/test_grasp_synthesis_sim.py", "integration/test_graph.py",
    "integration/test_demo.py", "integration/test_grasp_planning.py",
    "integration/test_multihost.py", "integration/test_load.py", "integration/test_recorder.py",
    "unit/test_bad_input.py", "unit/test_pose_error.py", "integration/test_bad_input_cli.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}

    def order(item: pytest.Item) -> int:
        rel = Path(str(item.fspath)).relative_to(REPO_ROOT / "tests").as_posix()
        return rank.get(rel, len(rank))

    items.sort(key=order)  # stable: a file's tests keep their order


def pytest_unconfigure(config: pytest.Config) -> None:
    _domain_stack.close()


def pytest_report_header(config: pytest.Config) -> str:
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of ../shared/data; skips the test (with the reason) when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"optional: real data not found at {SHARED_DATA} (a fresh clone has none)")
    return SHARED_DATA


@pytest.fixture
def real_ycbv_dir(shared_data: Path, tmp_path: Path) -> Path:
    """A BOP dataset folder named ycbv whose models/ are the real YCB-V meshes of ../shared."""
    ds = tmp_path / "bop" / "ycbv"
    ds.mkdir(parents=True)
    (ds / "models").symlink_to(shared_data / "ycbv_models")
    return ds
