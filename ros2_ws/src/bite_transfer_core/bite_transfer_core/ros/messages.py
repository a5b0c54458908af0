"""Library geometry -> standard ROS messages, shared by every package's nodes.

Only geometry_msgs and shape_msgs here (core never imports bite_transfer_msgs): the
FoodGeometry and MouthState fillers take the message to fill, so the packages that own those
messages pass them in.  Frames and units: ARCHITECTURE.md "Frames and units".
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point, Pose, Vector3
from shape_msgs.msg import Mesh, MeshTriangle

from bite_transfer_core.frames import BASE_FRAME, FORK_FRAME
from bite_transfer_core.geometry.foods import FoodModel
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.transforms import matrix_to_quat


def pose_msg(t: np.ndarray) -> Pose:
    """(4, 4) transform -> geometry_msgs/Pose (quaternion x, y, z, w)."""
    t = np.asarray(t, dtype=float)
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(x) for x in t[:3, 3])
    o = pose.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in matrix_to_quat(t[:3, :3]))
    return pose


def mesh_msg(vertices: np.ndarray, faces: np.ndarray) -> Mesh:
    """vertices (V, 3) [m], faces (F, 3) -> shape_msgs/Mesh."""
    msg = Mesh()
    msg.vertices = [Point(x=x, y=y, z=z) for x, y, z in np.asarray(vertices, float).tolist()]
    msg.triangles = [MeshTriangle(vertex_indices=np.asarray(tri, dtype=np.uint32))
                     for tri in np.asarray(faces, np.int64)]
    return msg


def fill_food_geometry(msg, food: FoodModel, T_fork_food: np.ndarray, stamp=None, mass: float = 0.0):
    """Fill a bite_transfer_msgs/FoodGeometry from a FoodModel and p_f = T_fork_food (4, 4)
    (frame fork_tip; mass [kg], 0 when unknown); returns ``msg``."""
    msg.header.frame_id = FORK_FRAME
    if stamp is not None:
        msg.header.stamp = stamp
    msg.food_type = food.food_type
    msg.mesh = mesh_msg(food.vertices, food.faces)
    msg.pose_on_fork = pose_msg(T_fork_food)
    ext = [float(x) for x in food.extents]
    msg.extents = Vector3(x=ext[0], y=ext[1], z=ext[2])
    msg.volume = float(food.volume)
    msg.mass = float(mass)
    return msg


def fill_mouth_state(msg, mouth: MouthModel, T_base_mouth: np.ndarray, stamp=None):
    """Fill a bite_transfer_msgs/MouthState: an open, detected mouth in base; returns ``msg``."""
    msg.header.frame_id = BASE_FRAME
    if stamp is not None:
        msg.header.stamp = stamp
    msg.detected = True
    msg.pose = pose_msg(T_base_mouth)
    msg.width = float(mouth.width)
    msg.height = float(mouth.height)
    msg.is_open = True
    msg.confidence = 1.0
    return msg


def diagnostics_msg(name: str, stamp, values: dict, level=None, message: str = ""):
    """A /diagnostics DiagnosticArray with one status ``name`` (OK unless ``level``) whose values
    are ``values`` as strings."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [DiagnosticStatus(level=DiagnosticStatus.OK if level is None else level, name=name,
                                   message=message, values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])]
    return msg
