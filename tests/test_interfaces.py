"""bite_transfer_msgs: every type imports, round-trips through rclpy serialization with
non-default values, and decodes identically with rosbags (Stores.ROS2_JAZZY)."""

from __future__ import annotations

import array
import glob
import os

import bite_transfer_msgs.action as act
import bite_transfer_msgs.msg as msg
import bite_transfer_msgs.srv as srv
import numpy as np
import pytest
from ament_index_python.packages import get_package_share_directory
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

MESSAGES = [msg.FoodGeometry, msg.MouthState, msg.CostWeights, msg.BitePlan, msg.BiteEvent]
SERVICES = [srv.PlanBite, srv.PerceiveFood, srv.SetFood, srv.SetPerson]
ACTIONS = [act.CalibrateFT, act.ExecuteBite, act.Feed]


def all_types():
    out = list(MESSAGES)
    for s in SERVICES:
        out += [s.Request, s.Response]
    for a in ACTIONS:
        out += [a.Goal, a.Result, a.Feedback]
    return out


def type_name(cls) -> str:
    """ROS name of a generated class, e.g. bite_transfer_msgs/srv/PlanBite_Request."""
    module = cls.__module__.split(".")  # bite_transfer_msgs.srv._plan_bite
    return f"{module[0]}/{module[1]}/{cls.__name__}"


def fill(obj, depth: int = 0, counter=None):
    """Set every field of ``obj`` to a non-default value (recursively, one element per sequence)."""
    counter = counter if counter is not None else [0]
    for name, typ in obj.get_fields_and_field_types().items():
        counter[0] += 1
        k = counter[0]
        cur = getattr(obj, name)
        if "[" in typ and typ.endswith("]") and not typ.startswith("sequence<"):
            # fixed arrays, e.g. uint32[3]; checked first (a scalar there crashes rclpy's serializer)
            arr = np.asarray(cur)
            setattr(obj, name, (np.arange(arr.size) + k + 1).astype(arr.dtype))
        elif typ == "boolean":
            setattr(obj, name, True)
        elif typ in ("float", "double"):
            setattr(obj, name, 0.25 + k)
        elif typ.startswith(("int", "uint", "octet", "byte")):
            setattr(obj, name, (k % 7) + 1)
        elif typ == "string":
            setattr(obj, name, f"value_{k}")
        elif typ.startswith("sequence<"):
            inner = typ[len("sequence<"):-1].split(",")[0]
            if inner in ("float", "double"):
                setattr(obj, name, [0.5 + k, 1.5 + k])
            elif inner.startswith(("int", "uint")):
                setattr(obj, name, [k % 5 + 1, k % 3 + 1])
            elif inner == "string":
                setattr(obj, name, [f"s{k}", f"t{k}"])
            else:
                elem = _new_element(obj, name)
                fill(elem, depth + 1, counter)
                setattr(obj, name, [elem])
        else:
            fill(cur, depth + 1, counter)
    return obj


def _new_element(obj, name: str):
    """An instance of the element type of sequence field ``name`` of ``obj``."""
    slot_types = dict(zip(obj.__slots__, obj.SLOT_TYPES))
    nested = slot_types["_" + name].value_type
    mod = __import__(".".join(nested.namespaces), fromlist=[nested.name])
    return getattr(mod, nested.name)()


def assert_same(ros_obj, bag_obj, path="msg"):
    """rclpy message == rosbags dataclass, field by field."""
    for name in ros_obj.get_fields_and_field_types():
        a, b = getattr(ros_obj, name), getattr(bag_obj, name)
        where = f"{path}.{name}"
        if hasattr(a, "get_fields_and_field_types"):
            assert_same(a, b, where)
        elif isinstance(a, (list, tuple)) and a and hasattr(a[0], "get_fields_and_field_types"):
            assert len(a) == len(b), where
            for i, (x, y) in enumerate(zip(a, b)):
                assert_same(x, y, f"{where}[{i}]")
        elif isinstance(a, (list, tuple, array.array, np.ndarray)) and not isinstance(a, str):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where)
        else:
            assert a == b, f"{where}: {a!r} != {b!r}"


@pytest.mark.parametrize("cls", all_types(), ids=type_name)
def test_rclpy_roundtrip(cls):
    original = fill(cls())
    data = serialize_message(original)
    back = deserialize_message(data, cls)
    assert back == original
    assert back != cls(), "filled message must differ from the default one"


def _definitions(share: str) -> dict[str, str]:
    """{ROS type name: .msg-format text} for every msg, srv part and action part of the package."""
    parts = {"msg": [""], "srv": ["_Request", "_Response"], "action": ["_Goal", "_Result", "_Feedback"]}
    out = {}
    for kind, suffixes in parts.items():
        for path in sorted(glob.glob(os.path.join(share, kind, f"*.{kind}"))):
            base = os.path.splitext(os.path.basename(path))[0]
            with open(path) as f:
                sections = f.read().split("\n---\n")
            assert len(sections) == len(suffixes), path
            for suffix, text in zip(suffixes, sections):
                out[f"bite_transfer_msgs/{kind}/{base}{suffix}"] = text
    return out


@pytest.fixture(scope="module")
def typestore():
    """A rosbags Jazzy typestore with our definitions, parsed from the installed .msg/.srv/.action."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    ours = [m.__name__ for m in MESSAGES]
    for name, text in _definitions(get_package_share_directory("bite_transfer_msgs")).items():
        # Relative references (e.g. "FoodGeometry food" in a .srv) made absolute; rosbags
        # would resolve them inside the srv/action namespace.
        lines = []
        for line in text.splitlines():
            first = line.split(" ")[0].rstrip("[]")
            lines.append(f"bite_transfer_msgs/msg/{line}" if first in ours else line)
        parsed = get_types_from_msg("\n".join(lines), name)
        # rosbags files every type under <pkg>/.../msg/<Name>: keep the ROS name.
        (value,) = parsed.values()
        types[name] = value
    store.register(types)
    return store


@pytest.mark.parametrize("cls", all_types(), ids=type_name)
def test_rosbags_decodes_rclpy_bytes(typestore, cls):
    original = fill(cls())
    data = bytes(serialize_message(original))
    decoded = typestore.deserialize_cdr(data, type_name(cls))
    assert_same(original, decoded)
    # ... and what rosbags writes, rclpy reads back as the same message (the bytes may differ
    # only in CDR padding, which Fast CDR leaves uninitialised).
    assert deserialize_message(bytes(typestore.serialize_cdr(decoded, type_name(cls))), cls) == original


def test_status_constants_are_named():
    assert (srv.PlanBite.Response.SUCCESS, srv.PlanBite.Response.INVALID_REQUEST,
            srv.PlanBite.Response.NO_FEASIBLE_GOALS, srv.PlanBite.Response.PLANNING_FAILED,
            srv.PlanBite.Response.TIMEOUT, srv.PlanBite.Response.BUSY) == (0, 1, 2, 3, 4, 5)
    r = act.ExecuteBite.Result
    assert len({r.SUCCEEDED, r.ABORTED_FORCE, r.ABORTED_WATCHDOG, r.MOUTH_LOST, r.CANCELED, r.INVALID}) == 6
    assert srv.PerceiveFood.Response.NO_FOOD_DETECTED != srv.PerceiveFood.Response.SUCCESS


def test_every_numeric_field_has_a_unit_comment():
    share = get_package_share_directory("bite_transfer_msgs")
    numeric = ("float64", "float32", "uint32", "int32")
    missing = []
    for path in glob.glob(os.path.join(share, "*", "*.msg")) + glob.glob(os.path.join(share, "*", "*.srv")) \
            + glob.glob(os.path.join(share, "*", "*.action")):
        for line in open(path):
            s = line.strip()
            if s.startswith(numeric) and "=" not in s.split("#")[0] and "#" not in s:
                missing.append(f"{os.path.basename(path)}: {s}")
    assert not missing, missing
