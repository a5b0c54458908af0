"""Declarative node parameters: each parameter defined once, everything else generated.

A node's schema is a tuple of :class:`ParamDef` (name, type, default, description, unit,
valid range or choices, read_only), the pattern of ros2_controllers' ``*_parameters.yaml``
with generate_parameter_library.  From it come

* the validation of a value (:func:`check`: the reason it is refused, or None),
* the defaults (:func:`defaults`) and the ``config/<node>.yaml`` text (:func:`yaml_text`),
* the ROS ParameterDescriptors, the declaration and the on-set callback
  (:mod:`bite_transfer_core.ros.parameters`, the only part that imports rclpy).

Ranges are exact, with open or closed ends (``Range(0.0, 1.0, "()")`` for a probability);
a ROS descriptor can only hold a closed interval, so an open end is enforced here and
written into the descriptor's text.  Constraints between parameters (``n_clusters <=
n_samples``) belong to the node's own function that builds its configuration from all values;
``constraint`` documents them.  No ROS imports here: usable from plain Python and tests.
"""

from __future__ import annotations

import array
import json
import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

TYPES = ("bool", "int", "float", "str", "float_array", "str_array")
"""Parameter types (ROS: PARAMETER_BOOL, _INTEGER, _DOUBLE, _STRING, _DOUBLE_ARRAY, _STRING_ARRAY)."""

_ENDS = ("[]", "[)", "(]", "()")


@dataclass(frozen=True)
class Range:
    """The interval from ``lo`` to ``hi``; ``ends`` gives each end closed ``[ ]`` or open ``( )``.

    An infinite end is open whatever ``ends`` says (``Range(0.0, math.inf, "(]")`` is (0, inf)).
    """

    lo: float = -math.inf
    hi: float = math.inf
    ends: str = "[]"

    def __post_init__(self):
        if self.ends not in _ENDS:
            raise ValueError(f"Range.ends: one of {', '.join(_ENDS)}, got {self.ends!r}")
        if math.isnan(self.lo) or math.isnan(self.hi) or self.lo > self.hi:
            raise ValueError(f"Range: need lo <= hi, got {self.lo!r}, {self.hi!r}")

    @property
    def lo_open(self) -> bool:
        return self.ends[0] == "(" or math.isinf(self.lo)

    @property
    def hi_open(self) -> bool:
        return self.ends[1] == ")" or math.isinf(self.hi)

    def contains(self, x: float) -> bool:
        above = x > self.lo if self.lo_open else x >= self.lo
        below = x < self.hi if self.hi_open else x <= self.hi
        return above and below

    def __str__(self) -> str:
        return (f"{'(' if self.lo_open else '['}{_number(self.lo)}, "
                f"{_number(self.hi)}{')' if self.hi_open else ']'}")


POSITIVE = Range(0.0, math.inf, "()")
NON_NEGATIVE = Range(0.0, math.inf, "[)")


def _number(x: float) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    return f"{x:.10g}"


@dataclass(frozen=True)
class ParamDef:
    """One parameter of a node.

    type: one of :data:`TYPES`; default: a valid value of that type; description: what it is
    for (the unit goes in ``unit``: "m", "rad", "s", "m/s", ...; "" when it has none);
    range: the valid interval of an int or float, or of every element of a float_array;
    choices: the allowed values of a str or int; length: the exact element count of an
    array; constraint: what else is required, in words (checked by ``validator`` when set, or
    by the node's configuration function when it involves other parameters); validator:
    value -> reason or None, run after the type, length and range checks; read_only: fixed
    after start (the node builds something from it once).
    """

    name: str
    type: str
    default: object
    description: str
    unit: str = ""
    range: Range | None = None
    choices: tuple | None = None
    length: int | None = None
    read_only: bool = False
    constraint: str = ""
    validator: Callable[[object], str | None] | None = None

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f"{self.name}: type must be one of {', '.join(TYPES)}, got {self.type!r}")
        if self.range is not None and self.type not in ("int", "float", "float_array"):
            raise ValueError(f"{self.name}: a range needs an int, float or float_array parameter")
        if self.choices is not None and self.type not in ("str", "int"):
            raise ValueError(f"{self.name}: choices need a str or int parameter")
        if self.length is not None and not self.type.endswith("_array"):
            raise ValueError(f"{self.name}: a length needs an array parameter")
        if self.type.endswith("_array") and not self.default:
            # rclpy infers a BYTE_ARRAY from an empty default: give a typed default value.
            raise ValueError(f"{self.name}: an array parameter needs a non-empty default")
        reason = self.check(self.default)
        if reason:
            raise ValueError(f"{self.name}: invalid default: {reason}")

    def check(self, value) -> str | None:
        """Why ``value`` is not valid for this parameter (a message starting with its name), or None."""
        n = self.name
        if self.type == "bool":
            return None if isinstance(value, bool) else f"{n}: must be true or false, got {value!r}"
        if self.type in ("int", "float"):
            reason = self._check_number(n, value)
        elif self.type == "str":
            reason = None if isinstance(value, str) else f"{n}: must be a string, got {value!r}"
        else:
            reason = self._check_array(value)
        if reason is None and self.choices is not None and value not in self.choices:
            reason = f"{n}: unknown {value!r}, expected one of {', '.join(str(c) for c in self.choices)}"
        if reason is None and self.validator is not None:
            reason = self.validator(value)
        return reason

    def _check_number(self, n: str, value) -> str | None:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{n}: must be {'an integer' if self.type == 'int' else 'a number'}, got {value!r}"
        if self.type == "int" and not isinstance(value, int):
            return f"{n}: must be an integer, got {value!r}"
        if not math.isfinite(value):
            return f"{n}: must be finite, got {value!r}"
        if self.range is not None and not self.range.contains(value):
            return f"{n}: must be in {self.range}{_unit_suffix(self.unit)}, got {value!r}"
        return None

    def _check_array(self, value) -> str | None:
        n = self.name
        if not isinstance(value, (list, tuple, array.array)):
            return f"{n}: must be a list, got {value!r}"
        if self.length is not None and len(value) != self.length:
            return f"{n}: need {self.length} values, got {len(value)}: {list(value)!r}"
        for i, x in enumerate(value):
            if self.type == "str_array":
                if not isinstance(x, str):
                    return f"{n}[{i}]: must be a string, got {x!r}"
            elif isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                return f"{n}: every value must be a finite number, got {list(value)!r}"
            elif self.range is not None and not self.range.contains(x):
                return f"{n}[{i}]: must be in {self.range}{_unit_suffix(self.unit)}, got {x!r}"
        return None

    def valid_text(self) -> str:
        """What is valid, in words: range, choices, length, constraint ("" when anything of the type is)."""
        parts = []
        if self.range is not None:
            parts.append(("every value in " if self.type == "float_array" else "in ") + str(self.range))
        if self.choices is not None:
            parts.append("one of " + ", ".join(str(c) for c in self.choices))
        if self.length is not None:
            parts.append(f"{self.length} values")
        if self.constraint:
            parts.append(self.constraint)
        return "; ".join(parts)

    def full_description(self) -> str:
        """Description with unit, what is valid and read-only: the descriptor and YAML text."""
        text = self.description + (f" [{self.unit}]" if self.unit else "")
        valid = self.valid_text()
        if valid:
            text += f"; {valid}"
        if self.read_only:
            text += "; read-only (set at start)"
        return text


def _unit_suffix(unit: str) -> str:
    return f" {unit}" if unit else ""


def find(defs: Iterable[ParamDef], name: str) -> ParamDef | None:
    """The definition of ``name`` in ``defs``, or None."""
    return next((d for d in defs if d.name == name), None)


def check(defs: Iterable[ParamDef], name: str, value) -> str | None:
    """Why ``value`` is not valid for parameter ``name`` of ``defs``, or None."""
    d = find(defs, name)
    if d is None:
        return f"{name}: not a parameter of this node"
    return d.check(value)


def check_all(defs: Iterable[ParamDef], values: Mapping[str, object]) -> str | None:
    """The first reason any of ``values`` (name -> value, names of ``defs`` only) is invalid, or None."""
    for name, value in values.items():
        reason = check(defs, name, value)
        if reason:
            return reason
    return None


def defaults(defs: Iterable[ParamDef]) -> dict[str, object]:
    """{name: default} in schema order (arrays as lists)."""
    return {d.name: list(d.default) if d.type.endswith("_array") else d.default for d in defs}


def unique(defs: tuple[ParamDef, ...]) -> tuple[ParamDef, ...]:
    """``defs`` after checking that no name appears twice (ValueError naming it)."""
    seen = set()
    for d in defs:
        if d.name in seen:
            raise ValueError(f"{d.name}: defined twice")
        seen.add(d.name)
    return defs


# ----------------------------------------------------------------------------- YAML
_PLAIN = re.compile(r"^[A-Za-z_][A-Za-z0-9_./-]*$")
_YAML_WORDS = {"true", "false", "yes", "no", "on", "off", "null", "y", "n", "~"}


def yaml_value(v, type_: str) -> str:
    """A value in ROS params-file YAML (floats always with a point: 1.0, 1.0e-05)."""
    if type_ == "bool":
        return "true" if v else "false"
    if type_ == "int":
        return str(int(v))
    if type_ == "float":
        r = repr(float(v))
        if "e" in r and "." not in r.split("e")[0]:
            mantissa, exponent = r.split("e")
            r = f"{mantissa}.0e{exponent if exponent[0] in '+-' else '+' + exponent}"
        return r
    if type_ == "str":
        s = str(v)
        return s if _PLAIN.match(s) and s.lower() not in _YAML_WORDS else json.dumps(s)
    element = "float" if type_ == "float_array" else "str"
    return "[" + ", ".join(yaml_value(x, element) for x in v) + "]"


def yaml_text(defs: Iterable[ParamDef], node_name: str, header: str = "") -> str:
    """The ROS params file of a node: ``node_name: ros__parameters:`` with every parameter at its
    default, each after a comment with its description, unit and valid values."""
    lines = [f"# {line}".rstrip() for line in header.strip("\n").splitlines()] if header else []
    lines += [f"{node_name}:", "  ros__parameters:"]
    for d in defs:
        lines.append(f"    # {d.full_description()}")
        lines.append(f"    {d.name}: {yaml_value(d.default, d.type)}")
    return "\n".join(lines) + "\n"
