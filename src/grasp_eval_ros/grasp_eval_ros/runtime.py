"""How grasp_eval's nodes and short-lived ROS tools run: the node main loop, a one-node
session, and waiting on a condition while spinning (never a guessed sleep)."""
from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Callable


@contextmanager
def node_session(name: str) -> Iterator[tuple[object, Callable[[float], None]]]:
    """rclpy up with one node in a single-threaded executor, for a short-lived tool (doctor,
    benchmark publishers); yields the node and ``spin(seconds)``, and tears both down."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init(args=[])
    node = rclpy.create_node(name)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        yield node, lambda dt: executor.spin_once(timeout_sec=dt)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def wait_until(predicate: Callable[[], bool], timeout_s: float, spin: Callable[[float], None]) -> bool:
    """Spin until `predicate()` holds or `timeout_s` passes; returns whether it held.

    Used to wait for publisher/subscription matching instead of sleeping a guessed time.
    """
    deadline = time.monotonic() + timeout_s
    while not predicate():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return False
        spin(min(0.05, remaining))
    return True


def run_node(make_node: Callable[[], object], name: str, argv: list[str] | None = None, *,
             done: Callable[[object], bool] = lambda node: False,
             on_done: Callable[[object, Callable[[float], None]], None] | None = None,
             on_interrupt: Callable[[object], None] | None = None) -> int:
    """The main loop shared by the graph's nodes (the demo_nodes_py shape, once).

    Bad input while the node sets up is one line on stderr and exit 2; the node spins until
    `done(node)` (exit 0, after `on_done(node, spin)`, e.g. waiting for acknowledgements
    with ``wait_until(..., spin)``) or until SIGINT/shutdown (exit 130, after `on_interrupt`).
    """
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from grasp_eval_core.errors import InputError

    rclpy.init(args=argv)
    try:
        node = make_node()
    except InputError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not done(node):
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - see below
                # A signal's shutdown landing between the ok() check and the wait set makes
                # rclpy raise RCLError ("context is not valid"): that is the shutdown, too.
                if rclpy.ok():
                    raise
                raise ExternalShutdownException() from None
        if rclpy.ok() and on_done is not None:
            on_done(node, lambda dt: executor.spin_once(timeout_sec=dt))
        return 0 if rclpy.ok() else 130
    except (KeyboardInterrupt, ExternalShutdownException):
        if on_interrupt is not None:
            on_interrupt(node)
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
