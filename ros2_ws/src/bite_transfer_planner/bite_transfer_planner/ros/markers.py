"""RViz markers of a planning result (the planner node's /bite_plan/markers)."""

from __future__ import annotations

import math

import numpy as np
from bite_transfer_core.frames import BASE_FRAME
from bite_transfer_core.transforms import make_transform
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from bite_transfer_planner.pipeline import PlanResult
from bite_transfer_planner.ros.conversions import matrix_to_pose_msg
from bite_transfer_planner.scene import Scene

_GREEN = ColorRGBA(r=0.1, g=0.8, b=0.2, a=1.0)
_RED = ColorRGBA(r=0.9, g=0.15, b=0.1, a=1.0)


def _marker(ns: str, mid: int, kind: int, stamp, frame: str = BASE_FRAME) -> Marker:
    m = Marker()
    m.header.frame_id = frame
    if stamp is not None:
        m.header.stamp = stamp
    m.ns = ns
    m.id = mid
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    return m


def _points(xyz: np.ndarray) -> list[Point]:
    return [Point(x=x, y=y, z=z) for x, y, z in np.asarray(xyz, float).reshape(-1, 3).tolist()]


def plan_markers(scene: Scene, result: PlanResult, stamp=None) -> MarkerArray:
    """RViz markers in ``base`` for a planning result.

    ns ``food_path`` (LINE_STRIP, green): the food centre along the chosen plan;
    ``fork_path`` (LINE_STRIP, blue): the fork tip along it; ``alternatives`` (LINE_STRIP,
    grey): the food centre along the other reached goals' paths; ``goal_medoids``
    (SPHERE_LIST): the k-medoids goals' food centres, green = passed the exact check, red =
    rejected; ``food_at_goal`` (TRIANGLE_LIST, orange): the food mesh at the plan's final pose;
    ``mouth`` (CYLINDER, translucent): the elliptical tube (width x height x depth) behind the
    face plane; ``mouth_opening`` (LINE_STRIP): the ellipse on the face plane; ``mouth_axis``
    (ARROW): mouth +z, the approach direction out of the mouth.  The first marker is a
    DELETEALL so that markers of an earlier plan disappear.
    """
    t_bm = np.asarray(scene.T_base_mouth, float)
    out = MarkerArray()
    clear = Marker()
    clear.action = Marker.DELETEALL
    clear.header.frame_id = BASE_FRAME
    out.markers.append(clear)

    def to_base(p_mouth):
        p = np.asarray(p_mouth, float).reshape(-1, 3)
        return p @ t_bm[:3, :3].T + t_bm[:3, 3]

    plan = result.plan
    if plan is not None and len(plan.food_poses):
        m = _marker("food_path", 0, Marker.LINE_STRIP, stamp)
        m.scale.x = 0.003
        m.color = _GREEN
        m.points = _points(to_base(np.asarray(plan.food_poses)[:, :3, 3]))
        out.markers.append(m)
        m = _marker("fork_path", 0, Marker.LINE_STRIP, stamp)
        m.scale.x = 0.002
        m.color = ColorRGBA(r=0.2, g=0.4, b=1.0, a=0.9)
        m.points = _points(np.asarray(plan.fork_poses)[:, :3, 3])
        out.markers.append(m)
        m = _marker("food_at_goal", 0, Marker.TRIANGLE_LIST, stamp)
        m.pose = matrix_to_pose_msg(t_bm @ np.asarray(plan.food_poses)[-1])
        m.scale.x = m.scale.y = m.scale.z = 1.0
        m.color = ColorRGBA(r=1.0, g=0.55, b=0.1, a=0.9)
        m.points = _points(scene.food.vertices[scene.food.faces].reshape(-1, 3))
        out.markers.append(m)
    for i, alt in enumerate(result.alternatives):
        if not len(alt.food_poses):
            continue
        m = _marker("alternatives", i, Marker.LINE_STRIP, stamp)
        m.scale.x = 0.0015
        m.color = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.6)
        m.points = _points(to_base(np.asarray(alt.food_poses)[:, :3, 3]))
        out.markers.append(m)
    goalset = result.goalset
    medoids = np.asarray(getattr(goalset, "medoids", np.zeros((0, 4, 4))), float) if goalset is not None \
        else np.zeros((0, 4, 4))
    if len(medoids):
        checks = list(getattr(goalset, "checks", []) or [])
        m = _marker("goal_medoids", 0, Marker.SPHERE_LIST, stamp)
        m.scale.x = m.scale.y = m.scale.z = 0.005
        m.color = _GREEN
        m.points = _points(to_base(medoids[:, :3, 3]))
        m.colors = [(_GREEN if (k >= len(checks) or getattr(checks[k], "ok", True)) else _RED)
                    for k in range(len(medoids))]
        out.markers.append(m)
    mouth = scene.mouth
    m = _marker("mouth", 0, Marker.CYLINDER, stamp)
    m.pose = matrix_to_pose_msg(t_bm @ make_transform(np.eye(3), [0.0, 0.0, -mouth.depth / 2.0]))
    m.scale.x, m.scale.y, m.scale.z = float(mouth.width), float(mouth.height), float(mouth.depth)
    m.color = ColorRGBA(r=0.95, g=0.5, b=0.55, a=0.35)
    out.markers.append(m)
    ang = np.linspace(0.0, 2.0 * math.pi, 49)
    ring = np.column_stack([mouth.width / 2 * np.cos(ang), mouth.height / 2 * np.sin(ang), np.zeros_like(ang)])
    m = _marker("mouth_opening", 0, Marker.LINE_STRIP, stamp)
    m.scale.x = 0.0015
    m.color = ColorRGBA(r=0.8, g=0.1, b=0.3, a=1.0)
    m.points = _points(to_base(ring))
    out.markers.append(m)
    m = _marker("mouth_axis", 0, Marker.ARROW, stamp)
    m.points = _points(to_base(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.05]])))
    m.scale.x, m.scale.y, m.scale.z = 0.003, 0.006, 0.01
    m.color = ColorRGBA(r=0.8, g=0.1, b=0.3, a=1.0)
    out.markers.append(m)
    return out
