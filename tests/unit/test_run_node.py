"""The graph's shared main loop (grasp_eval_ros.runtime.run_node) at the moment a signal shuts it down."""
from __future__ import annotations


def test_a_shutdown_between_the_check_and_the_wait_is_an_interrupt() -> None:
    # SIGTERM's shutdown can land after the loop's rclpy.ok() and before spin_once builds its
    # wait set; `done` makes that moment here instead of racing for it.
    import rclpy
    from rclpy.node import Node

    from grasp_eval_ros.runtime import run_node

    seen: list[str] = []

    def done(node: object) -> bool:
        if not seen:
            rclpy.shutdown()
            seen.append("shut down")
        return False

    code = run_node(lambda: Node("run_node_test"), "test", [], done=done,
                    on_interrupt=lambda node: seen.append("interrupt"))
    assert code == 130 and seen == ["shut down", "interrupt"]
