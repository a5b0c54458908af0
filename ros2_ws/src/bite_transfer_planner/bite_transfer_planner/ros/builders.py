"""Builders of the messages a plan answer is made of: Pose lists, trajectory points and the
BitePlan shell.

The plain builders use the generated constructors.  A plan and its alternatives are hundreds of
poses per answer, and rosidl's generated ``__init__`` builds default sub-messages that are thrown
away and goes through the property setters, so the fast builders fill the ``__slots__`` directly
instead, which roughly halves the response build (``bench_service``'s "result -> response" line).
They are used only when they give messages equal to the plain ones (checked once at import,
:func:`fast_builders_work`; a test holds them to it) and field checking
(ROS_PYTHON_CHECK_FIELDS=1) is off.
"""

from __future__ import annotations

import array
import os

from bite_transfer_core.frames import ARM_JOINT_NAMES, BASE_FRAME
from bite_transfer_core.ros.time import duration_msg, split_seconds
from bite_transfer_msgs.msg import BitePlan
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose
from geometry_msgs.msg import Quaternion as _Quaternion
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint


def _pose_msgs(pos: list, quat: list) -> list[Pose]:
    """Pose messages from positions [[x, y, z], ...] and quaternions [[x, y, z, w], ...]."""
    out = []
    for (px, py, pz), (qx, qy, qz, qw) in zip(pos, quat):
        p = Pose()
        a = p.position
        a.x, a.y, a.z = px, py, pz
        o = p.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        out.append(p)
    return out


def _traj_points(joints: list, times: list) -> list[JointTrajectoryPoint]:
    """JointTrajectoryPoints from positions [[q1..q7], ...] [rad] and times [s]."""
    out = []
    for q, t in zip(joints, times):
        pt = JointTrajectoryPoint()
        pt.positions = q
        pt.time_from_start = duration_msg(t)
        out.append(pt)
    return out


def _bite_plan(method: str, food_poses: list, fork_poses: list, points: list, values: tuple,
               stamp=None) -> BitePlan:
    """BitePlan shell (header and trajectory in base, panda_joint1..7) around built parts;
    ``values``: comfort, efficiency, distance and total cost, sampling, clustering and
    planning time."""
    msg = BitePlan()
    msg.header.frame_id = BASE_FRAME
    if stamp is not None:
        msg.header.stamp = stamp
    msg.method = method
    msg.food_poses, msg.fork_poses = food_poses, fork_poses
    traj = msg.joint_trajectory
    traj.header.frame_id = BASE_FRAME
    traj.joint_names = list(ARM_JOINT_NAMES)
    traj.points = points
    (msg.comfort_cost, msg.efficiency_cost, msg.distance_cost, msg.total_cost,
     msg.sampling_time, msg.clustering_time, msg.planning_time) = values
    return msg


def _pose_msgs_fast(pos: list, quat: list) -> list[Pose]:
    new_pose, new_point, new_quat = Pose.__new__, Point.__new__, _Quaternion.__new__
    out = []
    for (px, py, pz), (qx, qy, qz, qw) in zip(pos, quat):
        a = new_point(Point)
        a._check_fields = False
        a._x, a._y, a._z = px, py, pz
        o = new_quat(_Quaternion)
        o._check_fields = False
        o._x, o._y, o._z, o._w = qx, qy, qz, qw
        p = new_pose(Pose)
        p._check_fields = False
        p._position, p._orientation = a, o
        out.append(p)
    return out


def _traj_points_fast(joints: list, times: list) -> list[JointTrajectoryPoint]:
    new_point, new_duration = JointTrajectoryPoint.__new__, Duration.__new__
    out = []
    for q, t in zip(joints, times):
        d = new_duration(Duration)
        d._check_fields = False
        d._sec, d._nanosec = split_seconds(t)
        pt = new_point(JointTrajectoryPoint)
        pt._check_fields = False
        pt._positions = array.array("d", q)
        pt._velocities = array.array("d")
        pt._accelerations = array.array("d")
        pt._effort = array.array("d")
        pt._time_from_start = d
        out.append(pt)
    return out


def _header_fast(stamp) -> Header:
    t = Time.__new__(Time)
    t._check_fields = False
    t._sec, t._nanosec = (0, 0) if stamp is None else (stamp.sec, stamp.nanosec)
    h = Header.__new__(Header)
    h._check_fields = False
    h._stamp, h._frame_id = t, BASE_FRAME
    return h


def _bite_plan_fast(method: str, food_poses: list, fork_poses: list, points: list, values: tuple,
                    stamp=None) -> BitePlan:
    traj = JointTrajectory.__new__(JointTrajectory)
    traj._check_fields = False
    traj._header = _header_fast(None)
    traj._joint_names, traj._points = list(ARM_JOINT_NAMES), points
    msg = BitePlan.__new__(BitePlan)
    msg._check_fields = False
    msg._header, msg._method = _header_fast(stamp), method
    msg._food_poses, msg._fork_poses, msg._joint_trajectory = food_poses, fork_poses, traj
    (msg._comfort_cost, msg._efficiency_cost, msg._distance_cost, msg._total_cost,
     msg._sampling_time, msg._clustering_time, msg._planning_time) = (float(v) for v in values)
    return msg


def fast_builders_work() -> bool:
    """True when the fast builders give messages equal to the plain ones, also after a
    serialisation round trip, and field checking is off."""
    if os.environ.get("ROS_PYTHON_CHECK_FIELDS", "") == "1":
        return False
    try:
        from rclpy.serialization import deserialize_message, serialize_message

        pos, quat = [[0.1, -0.2, 0.3]], [[0.0, 0.6, 0.0, 0.8]]
        q, t = [[0.1 * i for i in range(7)]], [1.25]
        fast_p, plain_p = _pose_msgs_fast(pos, quat)[0], _pose_msgs(pos, quat)[0]
        fast_t, plain_t = _traj_points_fast(q, t)[0], _traj_points(q, t)[0]
        values = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
        fast_b = _bite_plan_fast("ce", [fast_p], [fast_p], [fast_t], values, Time(sec=3, nanosec=4))
        plain_b = _bite_plan("ce", [plain_p], [plain_p], [plain_t], values, Time(sec=3, nanosec=4))
        # (compare decoded messages: CDR padding bytes are not initialised, so bytes may differ)
        return (fast_p == plain_p and fast_t == plain_t and fast_b == plain_b
                and deserialize_message(serialize_message(fast_p), Pose) == plain_p
                and deserialize_message(serialize_message(fast_t), JointTrajectoryPoint) == plain_t
                and deserialize_message(serialize_message(fast_b), BitePlan) == plain_b)
    except (AttributeError, TypeError, ValueError):  # the generated classes changed: use the plain builders
        return False


FAST_MESSAGES = fast_builders_work()
pose_msgs = _pose_msgs_fast if FAST_MESSAGES else _pose_msgs
traj_points = _traj_points_fast if FAST_MESSAGES else _traj_points
bite_plan = _bite_plan_fast if FAST_MESSAGES else _bite_plan
