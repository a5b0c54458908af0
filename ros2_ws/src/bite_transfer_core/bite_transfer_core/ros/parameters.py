"""A parameter schema (bite_transfer_core.parameters) on an rclpy node: descriptors,
declaration and the on-set validation.

    values = declare(node, SCHEMA)            # ValueError with the reason for a bad value
    node.add_on_set_parameters_callback(on_set_callback(node, SCHEMA, build_config))

A descriptor carries the description (with unit and valid values), the type, read_only and,
where the valid values are an interval, a FloatingPointRange / IntegerRange.  ROS ranges are
closed, so an open end (a probability in (0, 1)) is given as its closed hull, spelt out in
``additional_constraints`` and enforced by the schema's check in the on-set callback.  A
one-sided range gets the type's largest value as its other end.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult

from bite_transfer_core.parameters import ParamDef

ROS_TYPES = {
    "bool": ParameterType.PARAMETER_BOOL,
    "int": ParameterType.PARAMETER_INTEGER,
    "float": ParameterType.PARAMETER_DOUBLE,
    "str": ParameterType.PARAMETER_STRING,
    "float_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "str_array": ParameterType.PARAMETER_STRING_ARRAY,
}
INT64_MAX = 2**63 - 1


def _closed_hull(lo: float, hi: float, biggest: float) -> tuple[float, float]:
    return (max(lo, -biggest), min(hi, biggest))


def descriptor(defn: ParamDef) -> ParameterDescriptor:
    """The ParameterDescriptor of one parameter."""
    d = ParameterDescriptor(name=defn.name, type=ROS_TYPES[defn.type], description=defn.full_description(),
                            read_only=defn.read_only)
    r = defn.range
    exact = True
    if r is not None and defn.type == "float":
        lo, hi = _closed_hull(r.lo, r.hi, sys.float_info.max)
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        exact = not (r.lo_open or r.hi_open)
    elif r is not None and defn.type == "int":
        # An integer interval with an open end is the closed one a step inside it.
        lo = -INT64_MAX if r.lo == float("-inf") else int(r.lo) + (1 if r.lo_open and float(r.lo).is_integer() else 0)
        hi = INT64_MAX if r.hi == float("inf") else int(r.hi) - (1 if r.hi_open and float(r.hi).is_integer() else 0)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    elif r is not None:
        exact = False  # float_array: ROS ranges do not apply to arrays
    if defn.choices is not None or defn.length is not None or defn.constraint or not exact:
        d.additional_constraints = defn.valid_text()
    return d


def declare(node, defs: Iterable[ParamDef]) -> dict[str, object]:
    """Declare every parameter of ``defs`` on ``node`` (overrides from the command line or a
    params file apply); {name: value}.  ValueError with the schema's reason when a value is
    invalid (rclpy raises its own exceptions for a wrong type or a value outside a range)."""
    values = {}
    for d in defs:
        default = [float(x) for x in d.default] if d.type == "float_array" else (
            float(d.default) if d.type == "float" else d.default)
        values[d.name] = node.declare_parameter(d.name, default, descriptor(d)).value
    for d in defs:
        reason = d.check(values[d.name])
        if reason:
            raise ValueError(reason)
    return values


def current_values(node, defs: Iterable[ParamDef]) -> dict[str, object]:
    """{name: the node's current value} for ``defs``."""
    return {d.name: node.get_parameter(d.name).value for d in defs}


def on_set_callback(node, defs: Iterable[ParamDef],
                    combine: Callable[[dict], object] | None = None) -> Callable[[list], SetParametersResult]:
    """An on-set-parameters callback: every changed parameter of ``defs`` must pass the
    schema's check; then ``combine`` (when given) is called with all values after the change
    and its ValueError is the reason for refusing it (constraints between parameters).
    Parameters outside ``defs`` (use_sim_time, ...) are left to rclpy."""
    defs = tuple(defs)
    by_name = {d.name: d for d in defs}

    def callback(params) -> SetParametersResult:
        changed = {}
        for p in params:
            d = by_name.get(p.name)
            if d is None:
                continue
            reason = d.check(p.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            changed[p.name] = p.value
        if combine is not None and changed:
            values = current_values(node, defs)
            values.update(changed)
            try:
                combine(values)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    return callback
