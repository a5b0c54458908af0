"""The planning scene: food on the fork, the Panda holding the fork, the mouth (Section III-A).

Inputs of the paper's problem formulation: the food mesh M, its constant pose on the fork
p_f (``T_fork_food``), the robot+fork kinematics and meshes M_R, the mouth pose (``T_base_mouth``)
and its open-mouth dimensions d_m (``MouthModel``).  Everything the planner does with them
goes through this class:

* food pose <-> fork pose:  T_base_forktip = T_base_mouth @ T_mouth_food @ inv(T_fork_food);
* food pose -> joint angles through IK (unreachable poses are reported, never accepted);
* C1 for goal batches: the fork and the Panda hand/fingers are rigid with respect to the
  food, so they are checked with the food in the projection check (``attached``);
* the exact constraint check of a goal (Appendix A, run on the medoids): C0 and C1 with
  python-fcl for the food, fork, hand and every other link at the IK solution.

The four carrot presets of the user study (Section V-A: vertical, horizontal, roll-left
pitch-up, yaw-left forward) are poses on the fork; their definition is ours (the paper
shows them only as photos) and is documented in :func:`pose_on_fork_preset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.geometry.foods import FOOD_TYPES, FoodModel, make_food
from bite_transfer_core.geometry.fork import fork_mesh, hand_mesh_in_forktip
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.geometry.robot import HAND_LINK_NAMES, IKResult, PandaFork
from bite_transfer_core.transforms import axis_angle_to_matrix, invert_transform, make_transform, validate_transforms

from bite_transfer_planner.constraints import combine_bodies, exact_check, projection_check
from bite_transfer_planner.costs.efficiency import volume_outside
from bite_transfer_planner.params import PlannerParams

PRESETS = ("vertical", "horizontal", "roll-pitch", "yaw")


def _rot(axis, deg: float) -> np.ndarray:
    return axis_angle_to_matrix(np.asarray(axis, float), math.radians(deg))


def pose_on_fork_preset(name: str, food: FoodModel) -> np.ndarray:
    """T_fork_food (4, 4) of a preset; the food's long axis is its z axis (geometry/foods.py).

    The user study's carrot poses (Appendix "User Study"), with the fork's tines along +z,
    its flat side spanning x (the four tines are side by side along x) and y normal to it;
    with the fork held tines-forward and flat, x is left-right and y up-down:

    * ``vertical``: "along the up-down axis, perpendicular to the fork": long axis along fork y,
      skewered through its middle, the tips 3 mm short of the far side.
    * ``horizontal``: "along the left-right axis, perpendicular to the fork": long axis along
      fork x, skewered through its middle.
    * ``roll-pitch``: the horizontal pose rolled 30 deg about the tines (fork z) and pitched up
      30 deg about fork y ("a roll angle left and pitch angle up").
    * ``yaw``: the horizontal pose rotated 45 deg about the up-down axis (fork y), so the long
      axis points forward-left, skewered a quarter of its length from its centre.
    """
    ext = food.extents  # along food x, y, z
    half_len = ext[2] / 2.0
    # centre: the tines cross the food along food x (food y for vertical), tips 3 mm short of its far side
    through = np.array([0.0, 0.0, -ext[0] / 2.0 + 0.003])
    # food z -> fork x; food x -> fork z; food y -> fork -y (right-handed)
    horizontal = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    if name == "vertical":
        # food z -> fork y; food x -> fork x; food y -> fork -z (so the tines cross food y)
        r = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
        t = np.array([0.0, 0.0, -ext[1] / 2.0 + 0.003])
    elif name == "horizontal":
        r, t = horizontal, through
    elif name == "roll-pitch":
        turn = _rot([0, 0, 1], 30.0) @ _rot([0, 1, 0], -30.0)
        r, t = turn @ horizontal, turn @ through
    elif name == "yaw":
        r = _rot([0, 1, 0], -45.0) @ horizontal
        t = through + r[:, 2] * (half_len / 2.0)
    else:
        raise ValueError(f"preset: unknown '{name}', expected one of {', '.join(PRESETS)}")
    return make_transform(r, t)


@lru_cache(maxsize=1)
def _rigid_meshes() -> tuple[np.ndarray, ...]:
    """Vertices, faces and edges of the fork and of the Panda hand in the fork_tip frame (read-only)."""
    out = []
    for mesh in (fork_mesh(), hand_mesh_in_forktip("collision")):
        for arr in (mesh.vertices, mesh.faces, mesh.edges_unique):
            a = np.array(arr)
            a.setflags(write=False)
            out.append(a)
    return tuple(out)


def _farthest_points(points: np.ndarray, k: int) -> np.ndarray:
    """k of the (V, 3) points by farthest-point sampling from the one farthest from the centroid."""
    pts = np.asarray(points, float)
    chosen = [int(np.argmax(np.linalg.norm(pts - pts.mean(axis=0), axis=1)))]
    dist = np.linalg.norm(pts - pts[chosen[0]], axis=1)
    for _ in range(min(k, len(pts)) - 1):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(pts - pts[chosen[-1]], axis=1))
    return pts[chosen]


@dataclass
class GoalCheck:
    """Outcome of the exact check of one goal: ``ok``, the IK solution ``q`` (7,) [rad] and
    a ``reason`` ("ok", "unreachable (...)", "collision: food/fork/hand", "collision: <link>")."""

    ok: bool
    q: np.ndarray
    reason: str


@dataclass
class Scene:
    """food (FoodModel), T_fork_food (4, 4) p_f, mouth (MouthModel), T_base_mouth (4, 4)."""

    food: FoodModel
    T_fork_food: np.ndarray
    mouth: MouthModel
    T_base_mouth: np.ndarray = field(default_factory=lambda: DEFAULT_T_BASE_MOUTH.copy())
    params: PlannerParams = field(default_factory=PlannerParams)
    _robot: PandaFork | None = field(default=None, repr=False)

    def __post_init__(self):
        self.T_fork_food = validate_transforms(self.T_fork_food, "pose_on_fork")
        self.T_base_mouth = validate_transforms(self.T_base_mouth, "mouth.pose")
        if self.T_fork_food.shape != (4, 4) or self.T_base_mouth.shape != (4, 4):
            raise ValueError("pose_on_fork/mouth.pose: expected single (4, 4) transforms")
        self.T_food_fork = invert_transform(self.T_fork_food)
        self.T_mouth_base = invert_transform(self.T_base_mouth)
        fork_v, fork_f, fork_e, hand_v, hand_f, hand_e = _rigid_meshes()
        self.fork_tri = (fork_v, fork_f)
        self.hand_tri = (hand_v, hand_f)
        # The fork and the hand in the FOOD frame, for the batched C1 check of sampling.
        r, t = self.T_food_fork[:3, :3], self.T_food_fork[:3, 3]
        self.attached = [(fork_v @ r.T + t, fork_e), (hand_v @ r.T + t, hand_e)]
        self._probe_vertices = _farthest_points(self.food.vertices, 8)
        self._food_radius = float(np.linalg.norm(self.food.vertices, axis=1).max())  # about the food origin
        self._attached_spheres = []
        for v, _ in self.attached:
            centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
            self._attached_spheres.append((centre, float(np.linalg.norm(v - centre, axis=1).max())))
        # food, fork and hand for the planner's edges (motion_batch_check): bounding spheres in the
        # food frame, and the bodies that reach behind the face plane stacked into one
        self._rigid_bodies = [(self.food.vertices, self.food.edges)] + list(self.attached)
        self._rigid_spheres = [(np.zeros(3), self._food_radius)] + list(self._attached_spheres)
        self._rigid_stacks: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}

    # --- construction --------------------------------------------------------------------
    @classmethod
    def build(cls, food_type: str = "carrot", preset: str = "vertical", scale=(1.0, 1.0, 1.0),
              size: dict | None = None, mouth_width: float | None = None,
              mouth_height: float | None = None, params: PlannerParams | None = None,
              T_base_mouth: np.ndarray | None = None) -> Scene:
        """A scene from a food type (``FOOD_TYPES``), a preset (``PRESETS``) and overrides."""
        params = params or PlannerParams()
        if food_type not in FOOD_TYPES:
            raise ValueError(f"food_type: unknown '{food_type}', expected one of {', '.join(FOOD_TYPES)}")
        food = make_food(food_type, size=size, scale=scale)
        mouth = MouthModel(params.mouth_width if mouth_width is None else mouth_width,
                           params.mouth_height if mouth_height is None else mouth_height,
                           params.mouth_depth)
        t_bm = DEFAULT_T_BASE_MOUTH.copy() if T_base_mouth is None else T_base_mouth
        return cls(food, pose_on_fork_preset(preset, food), mouth, t_bm, params)

    @property
    def robot(self) -> PandaFork:
        """The Panda+fork kinematics (created on first use: it opens a pybullet client)."""
        if self._robot is None:
            self._robot = PandaFork()
            self._owns_robot = True
        return self._robot

    def use_robot(self, robot: PandaFork) -> None:
        """Share an existing PandaFork (e.g. a BitePlanner's); ``close()`` leaves it open."""
        if self._robot is not None and getattr(self, "_owns_robot", False) and self._robot is not robot:
            self._robot.close()
        self._robot = robot
        self._owns_robot = False

    def close(self) -> None:
        """Close the robot's pybullet client if this scene created it."""
        if self._robot is not None and getattr(self, "_owns_robot", False):
            self._robot.close()
        self._robot = None

    # --- frames --------------------------------------------------------------------------
    def base_forktip(self, T_mouth_food: np.ndarray) -> np.ndarray:
        """Fork_tip poses in base (..., 4, 4) for food poses in the mouth frame (..., 4, 4)."""
        return self.T_base_mouth @ np.asarray(T_mouth_food, float) @ self.T_food_fork

    def mouth_forktip(self, T_mouth_food: np.ndarray) -> np.ndarray:
        """Fork_tip poses in the mouth frame (..., 4, 4)."""
        return np.asarray(T_mouth_food, float) @ self.T_food_fork

    def food_pose_at(self, q: np.ndarray) -> np.ndarray:
        """T_mouth_food (4, 4) with the robot at joint angles q (7,)."""
        return self.T_mouth_base @ self.robot.fk(q) @ self.T_fork_food

    # --- batched goal check (sampling) --------------------------------------------------
    def motion_batch_check(self, T_mouth_food: np.ndarray) -> np.ndarray:
        """C0 + C1 of the food, fork and hand at poses (B, 4, 4) (the planner's edges): the
        goal check without C2.  The bodies whose bounding sphere reaches behind the face plane
        at some pose go through one projection together (an edge's few poses: one call costs
        less than a stage per body); a body in front of the face passes either way, so the
        answer is the cascade's (goal_batch_check with require_inside=False)."""
        t = np.asarray(T_mouth_food, float)
        ok = np.ones(len(t), dtype=bool)
        rows = np.zeros(len(t), dtype=bool)
        need = []
        for k, (centre, radius) in enumerate(self._rigid_spheres):
            near = t[:, 2, :3] @ centre + t[:, 2, 3] - radius < 0.0
            if near.any():
                need.append(k)
                rows |= near
        if need:
            key = tuple(need)
            if key not in self._rigid_stacks:
                first, *rest = (self._rigid_bodies[k] for k in key)
                self._rigid_stacks[key] = combine_bodies(*first, rest)
            idx = np.flatnonzero(rows)
            ok[idx] = projection_check(self.mouth, *self._rigid_stacks[key], t[idx], margin=self.params.clearance)
        return ok

    def goal_batch_check(self, mouth: MouthModel, vertices: np.ndarray, edges: np.ndarray,
                         T_mouth_food: np.ndarray, require_inside: bool = True) -> np.ndarray:
        """The sampler's check (B,) bool for food poses T_mouth_food (B, 4, 4): Algorithm 1's
        projection for the food (C0; ``vertices``/``edges`` are the food's), C2 (at least
        ``min_inside_fraction`` of the food volume past the face plane), then C1 for the
        rigidly attached fork and hand.  A cascade, cheapest first: each stage only sees the
        survivors of the previous one, and an attached body whose bounding sphere lies wholly
        in front of the face plane passes without touching its vertices."""
        t = np.asarray(T_mouth_food, float)
        need = self.params.min_inside_fraction if require_inside else 0.0
        # Without C2, a food whose bounding sphere lies wholly in front of the face passes C0.
        if need > 0:
            idx = np.arange(len(t))
        else:
            idx = np.flatnonzero(t[:, 2, 3] - self._food_radius < 0.0)
        ok = np.ones(len(t), dtype=bool)
        if idx.size:
            # Stage 0, a necessary condition: a few extreme food vertices must not be in the face.
            probes = t[idx, None, :3, :3] @ self._probe_vertices[None, :, :, None]
            probes = probes[..., 0] + t[idx, None, :3, 3]
            ok[idx] = ~np.any(mouth.colliding_points(probes), axis=1)
            idx = idx[ok[idx]]
        if idx.size:
            ok[idx] = projection_check(mouth, vertices, edges, t[idx], margin=self.params.clearance)
        if need > 0 and np.any(ok):
            outside = volume_outside(self.food.vertices, self.food.faces, t[ok])
            ok[ok] = np.atleast_1d(outside) <= (1.0 - need) * self.food.volume
        for (v_att, e_att), (centre, radius) in zip(self.attached, self._attached_spheres):
            idx = np.flatnonzero(ok)
            if idx.size == 0:
                break
            z_centre = t[idx, 2, :3] @ centre + t[idx, 2, 3]
            near = idx[z_centre - radius < 0.0]
            if near.size:
                ok[near] = projection_check(mouth, v_att, e_att, t[near], margin=self.params.clearance)
        return ok

    # --- kinematics and exact checks -----------------------------------------------------
    def ik(self, T_mouth_food: np.ndarray, q_seed: np.ndarray | None = None, local: bool = False) -> IKResult:
        """Joint angles that put the food at T_mouth_food (4, 4); ``success`` False if unreachable.

        ``local``: only refine from ``q_seed`` (no restarts): a solution continuous with the
        seed or none, which is what a motion planner's edge needs (and fails fast)."""
        if local:
            return self.robot.ik(self.base_forktip(T_mouth_food), q_seed, max_iters=6, n_restarts=-1, n_null=0)
        return self.robot.ik(self.base_forktip(T_mouth_food), q_seed)

    def robot_bodies(self, q: np.ndarray, include_hand: bool = True) -> list[tuple]:
        """(vertices, faces, T_mouth_link) for every robot link mesh at q, in the mouth frame."""
        meshes = self._link_tris()
        poses = self.robot.fk_links(q)
        out = []
        for name, (v, f) in meshes.items():
            if not include_hand and name in HAND_LINK_NAMES:
                continue
            out.append((v, f, self.T_mouth_base @ poses[name], name))
        return out

    def _link_tris(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        if not hasattr(self, "_link_cache"):
            self._link_cache = {k: (np.asarray(m.vertices), np.asarray(m.faces))
                                for k, m in self.robot.link_meshes().items()}
        return self._link_cache

    def exact_goal_check(self, T_mouth_food: np.ndarray, q_seed: np.ndarray | None = None,
                         pull: bool = False) -> GoalCheck:
        """The exact constraint check of a goal (Appendix A): IK reachability, then C0 (food)
        and C1 (fork, hand, every link at the IK solution) against the mouth with python-fcl.
        ``pull`` (with ``params.goal_ik_pull`` and a seed): the IK solution is first moved along
        the arm's self-motion toward the seed, the exact check then runs on the pulled joints (on
        the first solution if those fail)."""
        res = self.ik(T_mouth_food, q_seed)
        if not res.success:
            return GoalCheck(False, res.q, f"unreachable (IK error {res.pos_err * 1e3:.1f} mm, "
                                           f"{math.degrees(res.rot_err):.1f} deg)")
        if pull and self.params.goal_ik_pull and q_seed is not None:
            pulled = self.robot.pull_toward(self.base_forktip(T_mouth_food), res, q_seed, self.params.goal_ik_pull)
            if pulled is not res:
                check = self.exact_state_check(T_mouth_food, pulled.q)
                if check.ok:
                    return check
        return self.exact_state_check(T_mouth_food, res.q)

    def exact_state_check(self, T_mouth_food: np.ndarray, q: np.ndarray) -> GoalCheck:
        """C0 and C1 with python-fcl for the food at T_mouth_food and the robot at q (7,)."""
        t_mf = np.asarray(T_mouth_food, float)
        rigid = [(self.food.vertices, self.food.faces, t_mf),
                 (*self.fork_tri, self.mouth_forktip(t_mf)),
                 (*self.hand_tri, self.mouth_forktip(t_mf))]
        if not exact_check(self.mouth, rigid):
            return GoalCheck(False, q, "collision: food/fork/hand")
        for v, f, t, name in self.robot_bodies(q, include_hand=False):
            if not exact_check(self.mouth, [(v, f, t)]):
                return GoalCheck(False, q, f"collision: {name}")
        return GoalCheck(True, q, "ok")
