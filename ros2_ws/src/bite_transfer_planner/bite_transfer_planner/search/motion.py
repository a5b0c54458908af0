"""Edge validity of the h-BiRRT (Algorithm 2, Appendix B): C0/C1 along an edge, IK continuity."""

from __future__ import annotations

import math

import numpy as np
from bite_transfer_core.geometry.robot import HAND_LINK_NAMES, LINK_NAMES
from bite_transfer_core.metric import pose_distance
from bite_transfer_core.transforms import interpolate_poses

from bite_transfer_planner.scene import Scene


def range_ok(joints, limit: float) -> bool:
    """True when no joint's range (max - min) over ``joints`` (L, 7) exceeds ``limit`` [rad]; 0: no limit."""
    q = np.asarray(joints, float)
    return not limit or float((q.max(axis=0) - q.min(axis=0)).max()) <= limit


class MotionChecker:
    """Edge validity: projection check of the rigid food+fork+hand along the edge, IK
    continuity, and the other links in front of the face plane (C1)."""

    def __init__(self, scene: Scene, params):
        self.scene = scene
        self.params = params
        meshes = scene._link_tris()
        verts, ids = [], []
        for k, name in enumerate(LINK_NAMES):
            if name in HAND_LINK_NAMES:
                continue  # rigid with the food: checked by the projection with the fork
            v = meshes[name][0]
            verts.append(v)
            ids.append(np.full(len(v), k))
        self.link_vertices = np.concatenate(verts)
        self.link_ids = np.concatenate(ids)
        # per-link bounding spheres (centre in the link frame, radius): most configurations
        # keep every link sphere in front of the face and need no vertex test
        self.sphere_links = np.array(sorted(set(self.link_ids.tolist())))
        self.sphere_centres = np.array([0.5 * (self.link_vertices[self.link_ids == k].min(0)
                                               + self.link_vertices[self.link_ids == k].max(0))
                                        for k in self.sphere_links])
        self.sphere_radii = np.array([np.linalg.norm(self.link_vertices[self.link_ids == k] - c, axis=1).max()
                                      for k, c in zip(self.sphere_links, self.sphere_centres)])
        self._vertices_of = {int(k): self.link_vertices[self.link_ids == k] for k in self.sphere_links}
        self.n_ik = 0
        self.n_edges = 0
        self.failures = {"rigid": 0, "ik": 0, "joint_step": 0, "links": 0}

    def rigid_ok(self, poses: np.ndarray) -> bool:
        """Food, fork and hand at poses (B, 4, 4): C0 and C1 by projection, all must pass."""
        return bool(np.all(self.scene.motion_batch_check(poses)))

    def links_ok(self, q_a: np.ndarray, q_b: np.ndarray) -> bool:
        """No non-hand link vertex behind the face plane along the joint interpolation."""
        n = max(1, int(math.ceil(np.max(np.abs(q_b - q_a)) / self.params.link_check_step)))
        robot = self.scene.robot
        face_row = self.scene.T_mouth_base[2]  # only the links' z in the mouth frame matters
        for s in np.linspace(1.0 / n, 1.0, n):
            z_rows = face_row @ robot.fk_links_array(q_a + s * (q_b - q_a))  # (L, 4)
            sl = z_rows[self.sphere_links]
            zc = np.einsum("nj,nj->n", sl[:, :3], self.sphere_centres) + sl[:, 3]
            behind = zc - self.sphere_radii <= 0.0
            # the vertices of only the links whose sphere reaches behind the face (the rest are in front)
            for k in self.sphere_links[behind]:
                if (self._vertices_of[k] @ z_rows[k, :3]).min() + z_rows[k, 3] <= 0.0:
                    return False
        return True

    def step_ok(self, q_a: np.ndarray, q_b: np.ndarray) -> bool:
        """IK continuity: no joint changes by more than max_joint_step from q_a to q_b."""
        if np.max(np.abs(np.asarray(q_b) - np.asarray(q_a))) > self.params.max_joint_step:
            self.failures["joint_step"] += 1
            return False
        return True

    def solve(self, q_a: np.ndarray, t_b: np.ndarray):
        """q_b for the food pose t_b by IK from q_a (local) within the joint step, or None: the cheap part of
        :meth:`edge`, for a caller that checks the whole edge (``edge`` with q_b) later."""
        self.n_ik += 1
        res = self.scene.ik(t_b, q_a, local=True)
        if not res.success:
            self.failures["ik"] += 1
            return None
        return res.q if self.step_ok(q_a, res.q) else None

    def edge(self, t_a, q_a, t_b, q_b=None):
        """(ok, q_b): validity of the motion from (t_a, q_a) to t_b; IK for q_b if not given."""
        self.n_edges += 1
        d = pose_distance(t_a, t_b, self.params.rotation_weight)
        n = max(1, int(math.ceil(d / self.params.edge_resolution)))
        if not self.rigid_ok(interpolate_poses(t_a, t_b, np.arange(1, n + 1) / n)):
            self.failures["rigid"] += 1
            return False, None
        if q_b is None:
            q_b = self.solve(q_a, t_b)
            if q_b is None:
                return False, None
        elif not self.step_ok(q_a, q_b):
            return False, None
        if not self.links_ok(q_a, q_b):
            self.failures["links"] += 1
            return False, None
        return True, q_b
