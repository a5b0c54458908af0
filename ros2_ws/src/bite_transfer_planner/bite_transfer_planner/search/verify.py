"""Independent exact check of a finished plan (python-fcl)."""

from __future__ import annotations

import math

import numpy as np
from bite_transfer_core.metric import pose_distance
from bite_transfer_core.transforms import interpolate_poses

from bite_transfer_planner.scene import Scene


def verify_plan(scene: Scene, plan, resolution: float = 0.005) -> tuple[bool, str]:
    """Independent exact check of a plan (python-fcl, scene.exact_state_check): every waypoint,
    and along every edge at ``resolution`` [m, pose metric] with the food pose interpolated as
    the planner does and the joints interpolated linearly; also the joints are continuous
    (no step above ``max_joint_step``) and reach each waypoint's food pose by FK.
    ``plan``: a pipeline.Plan (food_poses, joints). Returns (ok, reason)."""
    p = scene.params
    for i, (t, q) in enumerate(zip(plan.food_poses, plan.joints)):
        err = np.linalg.norm(scene.food_pose_at(q)[:3, 3] - t[:3, 3])
        if err > 2e-3:
            return False, f"waypoint {i}: joints do not reach the food pose ({err * 1e3:.1f} mm)"
        chk = scene.exact_state_check(t, q)
        if not chk.ok:
            return False, f"waypoint {i}: {chk.reason}"
    for i in range(len(plan.food_poses) - 1):
        ta, tb = plan.food_poses[i], plan.food_poses[i + 1]
        qa, qb = plan.joints[i], plan.joints[i + 1]
        if np.max(np.abs(qb - qa)) > p.max_joint_step + 1e-9:
            return False, f"edge {i}: joint step {np.max(np.abs(qb - qa)):.2f} rad"
        n = max(1, int(math.ceil(pose_distance(ta, tb, p.rotation_weight) / resolution)))
        for s, t in zip(np.arange(1, n) / n, interpolate_poses(ta, tb, np.arange(1, n) / n)):
            chk = scene.exact_state_check(t, qa + s * (qb - qa))
            if not chk.ok:
                return False, f"edge {i} at {s:.2f}: {chk.reason}"
    return True, "ok"
