"""A node's ROS parameters, declared from its frozen parameter dataclass (see
grasp_eval_core.params): the defaults live in the dataclass and nowhere else."""
from __future__ import annotations

from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor

from grasp_eval_core.params import from_values, ros_defaults

P = TypeVar("P")

# Typed by the dataclass, not by ROS: `-p fps:=4` (an integer) is read as the float 4.0, and
# `-p window:=eight` is an InputError naming the node and the parameter, not an rclpy
# exception from inside declare_parameter.
_CHECKED_BY_THE_DATACLASS = ParameterDescriptor(dynamic_typing=True)


def declare(node: Any, cls: type[P]) -> P:
    """Declare every field of `cls` as a parameter of `node` and return the values given."""
    values = {name: node.declare_parameter(name, default, _CHECKED_BY_THE_DATACLASS).value
              for name, default in ros_defaults(cls).items()}
    return from_values(cls, values, node=node.get_name())
