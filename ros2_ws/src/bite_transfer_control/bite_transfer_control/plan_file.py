"""A bite plan read from the JSON file of ``bite-transfer plan --json`` (the planner's output),
so that control tools can follow a real plan without importing the planner.

The file holds the food poses (mouth frame), the fork_tip poses (base frame), the joint
waypoints and the food's pose on the fork; the mouth pose follows from any waypoint:
T_base_mouth = T_base_fork @ T_fork_food @ inv(T_mouth_food).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from bite_transfer_core.transforms import Pose, invert_transform


@dataclass
class PlanFile:
    """fork_poses (L, 4, 4) T_base_forktip; food_poses (L, 4, 4) T_mouth_food; joints (L, 7)
    [rad]; T_base_mouth (4, 4); T_fork_food (4, 4)."""

    fork_poses: np.ndarray
    food_poses: np.ndarray
    joints: np.ndarray
    T_base_mouth: np.ndarray
    T_fork_food: np.ndarray

    @property
    def mouth_fork_poses(self) -> np.ndarray:
        """(L, 4, 4) fork_tip waypoints in the mouth frame (what the follower takes)."""
        return invert_transform(self.T_base_mouth) @ self.fork_poses


def load_plan(path) -> PlanFile:
    """Read a plan JSON; ValueError naming the file and the key when it is not one."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        plan = data["plan"]
        fork = np.array([Pose.from_dict(p, "plan.fork_poses").matrix() for p in plan["fork_poses"]])
        food = np.array([Pose.from_dict(p, "plan.food_poses").matrix() for p in plan["food_poses"]])
        joints = np.asarray(plan["joint_waypoints"], float).reshape(-1, 7)
        t_fork_food = Pose.from_dict(data["pose_on_fork"], "pose_on_fork").matrix()
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read a plan JSON ({exc})") from None
    except KeyError as exc:
        raise ValueError(f"{path}: not a plan JSON of `bite-transfer plan --json` (no key {exc})") from None
    if len(fork) == 0 or len(fork) != len(food) or len(joints) != len(fork):
        raise ValueError(f"{path}: plan.fork_poses, plan.food_poses and plan.joint_waypoints must have "
                         f"the same non-zero length")
    t_base_mouth = fork[-1] @ t_fork_food @ invert_transform(food[-1])
    return PlanFile(fork, food, joints, t_base_mouth, t_fork_food)
