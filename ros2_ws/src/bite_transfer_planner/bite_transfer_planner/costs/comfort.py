"""Comfort cost: personal space around the mouth (paper Section IV-B, Eq. 12-14, Fig. 4).

Eq. 12, spatial cost of a point h = (x, y, z) in the mouth frame (z along the mouth axis,
out of the mouth; (x, y) the offset in the face-plane cross section)::

    J_C^s(h) = 1 - exp(-alpha * (r_side * x^2 + r_v * y^2) / z^2),   r_v = r_up if y > 0 else r_down

an elliptical Gaussian per cross section whose width grows linearly with z (a cone from the
mouth), steeper upward (r_up > r_down: the visual field).  z is clamped to
``params.comfort_z_min`` (the cost is 0/0 on the face plane).

Eq. 13, the comfort of a food pose: cast an N x M grid of rays from the face plane (z = 0,
centred on the mouth, side ``ray_grid_extent``) along +z to ``ray_z_max`` against the robot
links, the fork and the food; average J_C^s over the hit points, with the number of rays as the
denominator (rays that hit nothing contribute 0)::

    J_C(p) = 1/(N M + n^2) * sum_{h in H} J_C^s(h)

Our departure: the n x n centre rays (``ray_centre_n``, ``ray_centre_pitch``) about the mouth
axis, where the cell-centred grid has none within half a cell (9 mm at 16 x 16 over 0.30 m): a fork
tine or a thin food on the axis was invisible.  ``ray_centre_n = 0`` is the paper's grid.

Eq. 14 uses J_C(p_j, p_{j+1}) = J_C at the midpoint of an edge (``ComfortEvaluator.edge_cost``);
the edge cost ||p_{j+1} - p_j|| (1 + gamma_C J_C) and the heuristic term beta_C J_C(p_g) are
assembled by the planner.

Ray casting uses static CONCAVE triangle-mesh copies (GEOM_FORCE_CONCAVE_TRIMESH, mass 0) of
every robot link mesh, the fork and the food, built in the robot's pybullet client; the URDF's
convex collision shapes are not used.  The copies sit in a collision group bit of their own
(``COMFORT_GROUP_BITS``, one per evaluator) and the rays use it as their mask, so rays only
see these copies (never the URDF robot, another evaluator's copies or a mouth/face body in
the same client).  pybullet applies that mask only after the narrow phase,
so during each cast the URDF robot (whose convex hulls would otherwise be ray-tested) is
parked far away and put back right after.  The copies are static: do not stepSimulation a
client that holds an evaluator.

The link poses are cached per q, so an evaluation where only the food moves skips the FK
(per-call timings: ``python -m bite_transfer_planner.bench.comfort``).
"""

from __future__ import annotations

import numpy as np
import pybullet as p
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.geometry.fork import T_HAND_FORKTIP, fork_mesh
from bite_transfer_core.geometry.robot import LINK_NAMES, PandaFork
from bite_transfer_core.transforms import matrix_to_quat, quat_slerp, quat_to_matrix

from bite_transfer_planner.params import PlannerParams

COMFORT_GROUP_BITS = tuple(1 << b for b in range(9, 31))
"""Collision group bits for the ray-cast copies, one per live evaluator in a client (pybullet
rays carry group 1, so the copies' mask is 1; each evaluator's rays use its bit as their
collisionFilterMask, so evaluators sharing a client never see each other's copies)."""

_USED_BITS: dict[int, set[int]] = {}  # client id -> group bits in use

_PARK = (0.0, 0.0, -1000.0)  # where the URDF robot waits during a ray cast [m]


def spatial_cost(points_mouth, params: PlannerParams) -> np.ndarray:
    """Eq. 12 at points (..., 3) in the mouth frame [m] -> costs (...) in [0, 1] (1 up to rounding).

    r_v = r_up where y > 0 (above the mouth), r_down otherwise; z clamped to >= comfort_z_min.
    """
    pts = np.asarray(points_mouth, dtype=float)
    if pts.shape[-1] != 3:
        raise ValueError(f"points_mouth: need (..., 3), got {pts.shape}")
    x, y, z = pts[..., 0], pts[..., 1], pts[..., 2]
    return spatial_cost_xyz(x, y, z, params)


def spatial_cost_xyz(x, y, z, params: PlannerParams) -> np.ndarray:
    z = np.maximum(z, params.comfort_z_min)
    r_v = np.where(y > 0.0, params.r_up, params.r_down)
    return 1.0 - np.exp(-params.alpha * (params.r_side * x * x + r_v * y * y) / (z * z))


def ray_grid(params: PlannerParams) -> tuple[np.ndarray, np.ndarray]:
    """Ray origins on the face plane: (x (R,), y (R,)) [m] in the mouth frame, R = N*M + n^2.

    The cell-centred grid: N = ray_grid_n along mouth x, M = ray_grid_m along mouth y, square of
    side ray_grid_extent centred on the mouth centre, x varying fastest; then the centre grid:
    n = ray_centre_n (odd, 0 = none) rays a side at ray_centre_pitch about the mouth axis (the
    axis itself included), which the cell-centred grid misses by half a cell.
    """
    n, m, e = params.ray_grid_n, params.ray_grid_m, params.ray_grid_extent
    xs = (np.arange(n) + 0.5) / n * e - e / 2
    ys = (np.arange(m) + 0.5) / m * e - e / 2
    gx, gy = np.meshgrid(xs, ys)
    k = params.ray_centre_n
    c = (np.arange(k) - (k - 1) / 2) * params.ray_centre_pitch
    cx, cy = np.meshgrid(c, c)
    return np.concatenate([gx.ravel(), cx.ravel()]), np.concatenate([gy.ravel(), cy.ravel()])


def _pose_matrix(pos, quat) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(np.asarray(quat, float))
    t[:3, 3] = pos
    return t


def _concave_body(client: int, vertices: np.ndarray, faces: np.ndarray, group: int) -> int:
    shape = p.createCollisionShape(p.GEOM_MESH, vertices=np.asarray(vertices, float).tolist(),
                                   indices=np.asarray(faces, dtype=np.int64).ravel().tolist(),
                                   flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=client)
    if shape < 0:
        raise RuntimeError("pybullet could not create a concave mesh shape")
    body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape, baseVisualShapeIndex=-1,
                             basePosition=[0.0, 0.0, -100.0], physicsClientId=client)
    p.setCollisionFilterGroupMask(body, -1, group, 1, physicsClientId=client)
    return body


class ComfortEvaluator:
    """J_C (Eq. 13) of the Panda + fork + food seen from the mouth.

    robot: a PandaFork (its client receives the ray-cast copies);
    food_vertices (V, 3) [m] and food_faces (F, 3) int: the food mesh in the food frame;
    T_base_mouth (4, 4): mouth frame in base (default ``DEFAULT_T_BASE_MOUTH``);
    params: PlannerParams (alpha, r_up, r_down, r_side, ray grid, comfort_z_min).

    ``body_names`` maps pybullet body ids of the copies to 'panda_link0'..., 'fork', 'food'.
    Use ``remove()`` (or a ``with`` block) to delete the copies from the client.
    """

    def __init__(self, robot: PandaFork, food_vertices, food_faces,
                 T_base_mouth: np.ndarray | None = None, params: PlannerParams | None = None):
        self.robot = robot
        self.params = params if params is not None else PlannerParams()
        self.client = robot.client
        t_bm = DEFAULT_T_BASE_MOUTH if T_base_mouth is None else np.asarray(T_base_mouth, float)
        if t_bm.shape != (4, 4) or not np.all(np.isfinite(t_bm)):
            raise ValueError("T_base_mouth: need a finite (4, 4) transform")
        self.T_base_mouth = t_bm.copy()
        fv = np.asarray(food_vertices, dtype=float)
        ff = np.asarray(food_faces, dtype=np.int64)
        if fv.ndim != 2 or fv.shape[1] != 3 or ff.ndim != 2 or ff.shape[1] != 3 or len(ff) == 0:
            raise ValueError("food mesh: need vertices (V, 3) and faces (F, 3)")

        used = _USED_BITS.setdefault(self.client, set())
        free = [b for b in COMFORT_GROUP_BITS if b not in used]
        if not free:
            raise RuntimeError(f"more than {len(COMFORT_GROUP_BITS)} ComfortEvaluators in one client")
        self.group = free[0]
        used.add(self.group)
        self._removed = False
        self._all_bodies: list[int] = []
        try:
            meshes = robot.link_meshes()
            self._link_bodies = []
            for n in LINK_NAMES:
                self._link_bodies.append(_concave_body(self.client, meshes[n].vertices, meshes[n].faces,
                                                       self.group))
                self._all_bodies.append(self._link_bodies[-1])
            fork = fork_mesh()
            self._fork_body = _concave_body(self.client, fork.vertices, fork.faces, self.group)
            self._all_bodies.append(self._fork_body)
            self._food_body = _concave_body(self.client, fv, ff, self.group)
            self._all_bodies.append(self._food_body)
        except Exception:
            self.remove()
            raise
        self.body_names: dict[int, str] = dict(zip(self._link_bodies, LINK_NAMES))
        self.body_names[self._fork_body] = "fork"
        self.body_names[self._food_body] = "food"

        # rays: precomputed once, in base
        self._gx, self._gy = ray_grid(self.params)
        n_rays = self._gx.size
        origins_m = np.stack([self._gx, self._gy, np.zeros(n_rays)], axis=1)
        ends_m = origins_m + np.array([0.0, 0.0, self.params.ray_z_max])
        r, t = t_bm[:3, :3], t_bm[:3, 3]
        self._ray_from = (origins_m @ r.T + t).tolist()
        self._ray_to = (ends_m @ r.T + t).tolist()
        self._n_rays = n_rays
        self._cost_norm = 1.0 / n_rays
        self._hand_k = LINK_NAMES.index("panda_hand")
        self._urdf_base = p.getBasePositionAndOrientation(robot.body, physicsClientId=self.client)
        self._last_q = None

    # --- posing -------------------------------------------------------------------------
    def _place(self, body: int, t: np.ndarray, quat=None) -> None:
        if quat is None:
            quat = matrix_to_quat(t[:3, :3])
        p.resetBasePositionAndOrientation(body, t[:3, 3].tolist(), quat.tolist(),
                                          physicsClientId=self.client)

    def pose(self, T_mouth_food: np.ndarray, q) -> None:
        """Place the copies: links and fork from FK at q (7,), food at T_base_mouth @ T_mouth_food."""
        t_mf = np.asarray(T_mouth_food, dtype=float)
        if t_mf.shape != (4, 4):
            raise ValueError("T_mouth_food: need (4, 4)")
        q = np.asarray(q, dtype=float)
        if self._last_q is None or not np.array_equal(q, self._last_q):
            pos, quat = self.robot.fk_links_poses(q)
            cid = self.client
            for body, pk, qk in zip(self._link_bodies, pos.tolist(), quat.tolist()):
                p.resetBasePositionAndOrientation(body, pk, qk, physicsClientId=cid)
            # fork_tip = panda_hand @ T_HAND_FORKTIP
            self._place(self._fork_body, _pose_matrix(pos[self._hand_k], quat[self._hand_k]) @ T_HAND_FORKTIP)
            self._last_q = q.copy()
        self._place(self._food_body, self.T_base_mouth @ t_mf)

    def _cast(self) -> tuple[np.ndarray, np.ndarray]:
        # pybullet applies the ray's collisionFilterMask only after the narrow phase, so the URDF
        # robot's convex hulls in the ray volume would be tested on every cast: park it far away
        # for the cast and put it back, so FK/IK and other users always see it at its pose.
        cid, body = self.client, self.robot.body
        p.resetBasePositionAndOrientation(body, _PARK, (0.0, 0.0, 0.0, 1.0), physicsClientId=cid)
        try:
            res = p.rayTestBatch(self._ray_from, self._ray_to, numThreads=1,
                                 collisionFilterMask=self.group, physicsClientId=cid)
        finally:
            p.resetBasePositionAndOrientation(body, self._urdf_base[0], self._urdf_base[1],
                                              physicsClientId=cid)
        ids = np.fromiter((r[0] for r in res), dtype=np.int64, count=self._n_rays)
        frac = np.fromiter((r[2] for r in res), dtype=float, count=self._n_rays)
        return ids, frac

    # --- costs --------------------------------------------------------------------------
    def cost(self, T_mouth_food: np.ndarray, q) -> float:
        """J_C (Eq. 13) for the food at T_mouth_food (4, 4) and the robot at q (7,) [rad]."""
        self.pose(T_mouth_food, q)
        ids, frac = self._cast()
        hit = ids >= 0
        if not hit.any():
            return 0.0
        c = spatial_cost_xyz(self._gx[hit], self._gy[hit], frac[hit] * self.params.ray_z_max, self.params)
        return float(c.sum() * self._cost_norm)

    def hits(self, T_mouth_food: np.ndarray, q) -> tuple[np.ndarray, np.ndarray]:
        """Hit points (H, 3) in the mouth frame [m] and the body ids (H,) they hit (for plots)."""
        self.pose(T_mouth_food, q)
        ids, frac = self._cast()
        hit = ids >= 0
        pts = np.stack([self._gx[hit], self._gy[hit], frac[hit] * self.params.ray_z_max], axis=1)
        return pts, ids[hit]

    def edge_cost(self, T_a: np.ndarray, q_a, T_b: np.ndarray, q_b) -> float:
        """J_C(p_a, p_b) of Eq. 14: J_C at the midpoint of two food poses (4, 4) in the mouth frame.

        Midpoint: position average, quaternion slerp at 1/2, joint vector average.
        """
        T_a, T_b = np.asarray(T_a, float), np.asarray(T_b, float)
        qa, qb = matrix_to_quat(T_a[:3, :3]), matrix_to_quat(T_b[:3, :3])
        t_mid = np.eye(4)
        t_mid[:3, :3] = quat_to_matrix(quat_slerp(qa, qb, 0.5))
        t_mid[:3, 3] = 0.5 * (T_a[:3, 3] + T_b[:3, 3])
        q_mid = 0.5 * (np.asarray(q_a, float) + np.asarray(q_b, float))
        return self.cost(t_mid, q_mid)

    # --- lifecycle ----------------------------------------------------------------------
    def remove(self) -> None:
        """Delete the copies from the client (idempotent; no-op once the client is closed)."""
        if self._removed:
            return
        self._removed = True
        _USED_BITS.get(self.client, set()).discard(self.group)
        if self.robot.client is None:
            return
        for b in self._all_bodies:
            try:
                p.removeBody(b, physicsClientId=self.client)
            except p.error:
                pass

    def __enter__(self) -> ComfortEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.remove()


class ComfortCache:
    """One ComfortEvaluator for a planning scene (it owns pybullet bodies in the scene's client)."""

    def __init__(self, scene):
        self.scene = scene
        self.evaluator = ComfortEvaluator(scene.robot, scene.food.vertices, scene.food.faces,
                                          scene.T_base_mouth, scene.params)

    def cost(self, T_mouth_food: np.ndarray, q: np.ndarray) -> float:
        """J_C (Eq. 13) with the food at T_mouth_food and the robot at joints q."""
        return float(self.evaluator.cost(T_mouth_food, q))

    def close(self) -> None:
        self.evaluator.remove()
