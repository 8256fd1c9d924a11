"""Node parameters as frozen dataclasses: declared once, defaults in one place.

Each node has one frozen dataclass of parameters. The command line fills it and passes it to
the node's process as ROS parameters (`as_ros_params`); the node declares its ROS parameters
from the same class and reads them back into it (`grasp_eval_ros.params.declare`, which uses
`from_values` here). Field types are the few ROS parameters carry: bool, int, float, str and
tuples of str or float. A value of the wrong type is an InputError naming the node and the
parameter, never a silent conversion.
"""
from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from .errors import InputError

P = TypeVar("P")

# ROS cannot declare an empty array parameter without a type: an empty tuple travels as
# this one-element array and reads back as ().
EMPTY_ARRAY_SENTINEL = ""


def _fields(cls: type) -> list[tuple[dataclasses.Field, Any]]:
    hints = typing.get_type_hints(cls)
    return [(f, hints[f.name]) for f in dataclasses.fields(cls) if f.init]


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    raise TypeError(f"parameter {f.name} has no default: every node parameter needs one")


def ros_value(value: Any) -> Any:
    """A field value as a ROS parameter value (tuples become lists; () the sentinel list)."""
    if isinstance(value, tuple):
        return list(value) if value else [EMPTY_ARRAY_SENTINEL]
    return value


def ros_defaults(cls: type) -> dict[str, Any]:
    """{parameter name: default as a ROS parameter value}, to declare the node's parameters."""
    return {f.name: ros_value(_default(f)) for f, _ in _fields(cls)}


def as_ros_params(params: Any) -> dict[str, Any]:
    """An instance as {name: ROS parameter value}, what a node's process is started with.
    Values are checked against the field types (an int given for a float becomes a float:
    ROS refuses a parameter whose type differs from the declared one)."""
    cls = type(params)
    return {f.name: ros_value(_coerce(getattr(params, f.name), kind, f"{cls.__name__}.{f.name}"))
            for f, kind in _fields(cls)}


def _coerce(value: Any, kind: Any, where: str) -> Any:
    origin = typing.get_origin(kind)
    if origin is tuple:
        item = typing.get_args(kind)[0]
        if not isinstance(value, (list, tuple)):
            raise InputError(f"expected a list, got {value!r}", source=where)
        items = [v for v in value if v != EMPTY_ARRAY_SENTINEL] if item is str else list(value)
        return tuple(_coerce(v, item, where) for v in items)
    if kind is bool:
        if isinstance(value, bool):
            return value
    elif kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif kind is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif kind is str:
        if isinstance(value, str):
            return value
    else:
        raise TypeError(f"{where}: unsupported parameter type {kind!r}")
    raise InputError(f"expected {kind.__name__}, got {value!r}", source=where)


def from_values(cls: type[P], values: Mapping[str, Any], node: str = "") -> P:
    """The parameters of `cls` from ROS parameter values (missing ones keep their default)."""
    out = {}
    for f, kind in _fields(cls):
        if f.name in values:
            out[f.name] = _coerce(values[f.name], kind, f"{node or cls.__name__} parameter {f.name}")
    return cls(**out)
