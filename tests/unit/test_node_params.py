"""Node parameters as frozen dataclasses: one source of defaults. The command line's
defaults are the dataclasses', the ROS parameters are declared from them, and a value of the
wrong type is an error naming the node and the parameter."""
from __future__ import annotations

import argparse
import dataclasses

import pytest

from grasp_eval_core.errors import InputError
from grasp_eval_core.params import as_ros_params, from_values, ros_defaults
from metrics_node.params import MetricsParams
from mujoco_grasp_sim.params import SimWorkerParams
from pose_estimate_bridge.params import (SOURCE_PARAMS, BridgeParams, DatasetSourceParams,
                                         LiveSourceParams, ReplaySourceParams, source_name)

NODE_PARAMS = (BridgeParams, DatasetSourceParams, LiveSourceParams, ReplaySourceParams,
               MetricsParams, SimWorkerParams)


@pytest.mark.parametrize("cls", NODE_PARAMS, ids=lambda c: c.__name__)
def test_every_node_parameter_has_one_default_and_travels_as_a_ros_value(cls) -> None:
    defaults = cls()
    with pytest.raises(dataclasses.FrozenInstanceError):
        defaults.__setattr__(dataclasses.fields(cls)[0].name, None)
    ros = as_ros_params(defaults)
    assert set(ros) == {f.name for f in dataclasses.fields(cls)} == set(ros_defaults(cls))
    for name, value in ros.items():
        assert isinstance(value, (bool, int, float, str, list)), (name, value)
        if isinstance(value, list):
            assert value and all(isinstance(v, type(value[0])) for v in value), (name, value)
    assert from_values(cls, ros) == defaults  # and back, empty tuples included


def test_values_are_checked_against_the_field_types() -> None:
    params = BridgeParams(grippers=("parallel",), window=3, min_visib=1)  # an int for a float
    ros = as_ros_params(params)
    assert ros["min_visib"] == 1.0 and isinstance(ros["min_visib"], float)
    assert ros["wait_for_nodes"] == [""]  # ROS cannot carry an untyped empty array
    assert from_values(BridgeParams, ros).wait_for_nodes == ()
    with pytest.raises(InputError, match=r"grasp_eval_bridge parameter window.*expected int, got 'eight'"):
        from_values(BridgeParams, {"window": "eight"}, node="grasp_eval_bridge")
    with pytest.raises(InputError, match=r"parameter visualize.*expected bool"):
        from_values(BridgeParams, {"visualize": 1}, node="grasp_eval_bridge")
    with pytest.raises(InputError, match=r"grippers.*expected a list"):
        from_values(BridgeParams, {"grippers": "parallel"})


def test_each_source_has_its_name() -> None:
    assert {source_name(cls()) for cls in SOURCE_PARAMS.values()} == {"dataset", "live", "replay"}
    with pytest.raises(TypeError):
        source_name(BridgeParams())


def test_an_unknown_source_is_refused_by_name() -> None:
    from pose_estimate_bridge.sources import make_source

    with pytest.raises(InputError, match=r"unknown source 'files'.*dataset, live or replay"):
        make_source("files")


def _parsed(module, argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return parser.parse_args(argv)


def test_the_command_lines_defaults_are_the_nodes() -> None:
    from grasp_eval import demo, run_graph

    run = _parsed(run_graph, ["--dataset", "d", "--live"])
    live = LiveSourceParams()
    assert run.min_visib == BridgeParams.min_visib == 0.5  # the paper's
    assert run.limit == DatasetSourceParams.limit
    assert (run.fps, run.estimator, run.frames, run.max_frames, run.late_after, run.grace,
            run.camera_frame) == (live.fps, live.estimator, live.frames, live.max_frames,
                                  live.late_after_s, live.grace_s, live.camera_frame)
    assert _parsed(run_graph, ["--dataset", "d", "--results", "r.csv"]).ortho_tol \
        == DatasetSourceParams.ortho_tol
    assert _parsed(demo, []).min_visib == BridgeParams.min_visib


def test_a_node_declares_its_ros_parameters_from_the_dataclass() -> None:
    import rclpy

    from grasp_eval_ros.params import declare

    context = rclpy.Context()
    # `fps:=4` is an integer on the command line: read as the float it is
    rclpy.init(args=["x", "--ros-args", "-p", "fps:=4", "-p", "estimate_topics:=['/a=1']"],
               context=context)
    try:
        node = rclpy.create_node("params_test", context=context)
        got = declare(node, LiveSourceParams)
        assert got == LiveSourceParams(fps=4.0, estimate_topics=("/a=1",))
        assert node.get_parameter("grace_s").value == LiveSourceParams.grace_s
        node.destroy_node()
        bad = rclpy.create_node("params_test_bad", context=context,
                                parameter_overrides=[rclpy.parameter.Parameter("max_pending", value="many")])
        with pytest.raises(InputError, match="params_test_bad parameter max_pending.*expected int, got 'many'"):
            declare(bad, LiveSourceParams)
        bad.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
