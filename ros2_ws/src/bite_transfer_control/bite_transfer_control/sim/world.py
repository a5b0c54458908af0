"""The fake hardware's world (node-free): the Panda with fork and food, the F/T sensor, and a
person who bites, on one PyBullet client owned by one thread.

* **Arm** (``fake_arm.FakeArm``): the commanded fork_tip twist (base frame) is clamped to the
  linear and angular speed limits and tracked through the Jacobian (damped least squares,
  joint-speed scaling, joint limits); the joints integrate at the fixed step.
* **Contacts**: the fork (three boxes: tines, neck, handle) and the food (its convex hull)
  against the person's head: the face slab with the planner's elliptical-tube mouth cut out
  (the model of ``MouthModel.obstacle_mesh``), built of convex pieces (:func:`head_pieces`).  PyBullet's
  ``getClosestPoints`` gives the deepest penetration d and the normal n of each pair; the
  person pushes back with a penalty force k d n at that point (k = ``contact_stiffness``).
  Each contact is named by where it is: ``lips`` (within ``lip_width`` of the mouth's rim on
  the face), ``mouth`` (inside the tube) or ``head``.
* **F/T** (``FakeArm.ft_raw``): the weight of fork + food at their joint centre of mass in the
  sensor frame, a constant bias, Gaussian noise, and the contact wrench (and the pull of a
  bite) carried to the fork tips.
* **Person**: the head at a pose that may move slowly (``motion_amplitude`` [m, base] x
  sin(2 pi t / ``motion_period``)), plus an offset (a fault: the head jerks).  The person bites
  when the food is past the face plane by ``bite_depth``, through the mouth's opening, and
  the fork has been still (below ``still_speed`` / ``still_rate``) for ``bite_dwell``: the part
  of the food inside the mouth is cut off (``bite_transfer_core.geometry.cut.bite``), the
  sensor sees a pull into the mouth (``pull_force`` for ``pull_duration``, half a sine), and
  the step reports a :class:`BiteEvent`.

Units: m, rad, s, N, N m, kg, m^3; poses are (4, 4) transforms in ``base``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pybullet as p
from bite_transfer_core.geometry import fork as fork_geo
from bite_transfer_core.geometry.cut import bite
from bite_transfer_core.geometry.foods import FoodModel
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.geometry.robot import PandaFork
from bite_transfer_core.transforms import invert_transform, matrix_to_quat

from bite_transfer_control.fake_arm import FakeArm, FakeArmParams, cross3
from bite_transfer_control.sim.config import BiteEvent, Contact, Person, StepOutput, WorldParams
from bite_transfer_control.sim.state import FoodSnapshot, SceneSnapshot

HEAD_EXTENT = 0.22     # [m] the face slab's side
HEAD_THICKNESS = 0.14  # [m] the slab's depth behind the face plane
CONTACT_RANGE = 0.35   # [m] contacts are looked for only when the fork tips are this near the mouth
HEAD_SEGMENTS = 24     # chords of the mouth's opening in the head's convex pieces (0.2 mm sagitta)


def head_pieces(mouth: MouthModel, extent: float, thickness: float, segments: int = HEAD_SEGMENTS) -> list[np.ndarray]:
    """The person's head as convex pieces (vertex arrays (8 or 10, 3) [m], mouth frame): the face
    slab (x, y in [-extent/2, extent/2], z in [-thickness, 0]) with the mouth's opening cut out,
    as ``segments`` prisms each between one chord of the opening and the slab's edge (a wedge of
    the square beyond a chord is convex), and the mouth's back wall (the opening's prism from
    z = -depth to -thickness).  Convex pieces give PyBullet volumetric penetration depths; a
    concave triangle mesh gives at most the penetrating body's own thickness."""
    a, b = mouth.semi_axes
    ang = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    rim = np.column_stack([a * np.cos(ang), b * np.sin(ang)])
    half = extent / 2.0

    def to_edge(d: np.ndarray) -> np.ndarray:  # where the ray from the centre along d leaves the square
        return d * (half / np.max(np.abs(d)))

    corners = np.array([[half, half], [-half, half], [-half, -half], [half, -half]])
    corner_ang = np.arctan2(corners[:, 1], corners[:, 0]) % (2 * math.pi)
    out = []
    for k in range(segments):
        p0, p1 = rim[k], rim[(k + 1) % segments]
        a0, a1 = math.atan2(p0[1], p0[0]) % (2 * math.pi), math.atan2(p1[1], p1[0]) % (2 * math.pi)
        span = (a1 - a0) % (2 * math.pi)
        inside = [c for c, ca in zip(corners, corner_ang) if 0 < (ca - a0) % (2 * math.pi) < span]
        poly = np.array([p0, to_edge(p0), *inside, to_edge(p1), p1])
        out.append(np.concatenate([np.column_stack([poly, np.zeros(len(poly))]),
                                   np.column_stack([poly, np.full(len(poly), -thickness)])]))
    out.append(np.concatenate([np.column_stack([rim, np.full(segments, -mouth.depth)]),
                               np.column_stack([rim, np.full(segments, -thickness)])]))
    return out


def _pose(t: np.ndarray) -> tuple[list, list]:
    return t[:3, 3].tolist(), matrix_to_quat(t[:3, :3]).tolist()


def _clamp(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v


class SimWorld:
    """Arm, fork, food, F/T and person on a private PyBullet DIRECT client (not thread-safe)."""

    def __init__(self, params: WorldParams, food: FoodModel, T_fork_food: np.ndarray, person: Person,
                 q0=None, seed: int = 0):
        self.params = params
        self.robot = PandaFork()
        self.client = self.robot.client
        self._q0 = None if q0 is None else np.asarray(q0, dtype=float)
        self._seed = seed
        self._food_whole, self._t_ff_whole = food, np.asarray(T_fork_food, dtype=float)
        self._fork_body = self._make_fork_body()
        self._food_body = None
        self._head_body = None
        self.person = person
        self.reset()

    # --- setup --------------------------------------------------------------------------
    def _make_fork_body(self) -> int:
        g = fork_geo
        tines_w = 3 * g.TINE_PITCH + g.TINE_WIDTH
        boxes = [  # (half extents, centre) in fork_tip: tines, neck, handle
            ((tines_w / 2, g.TINE_THICKNESS / 2, (g.TINE_LENGTH + g.BRIDGE_LENGTH) / 2),
             (0.0, 0.0, -(g.TINE_LENGTH + g.BRIDGE_LENGTH) / 2)),
            ((g.NECK_WIDTH / 2, g.NECK_THICKNESS / 2, g.NECK_LENGTH / 2),
             (0.0, 0.0, -(g.TINE_LENGTH + g.BRIDGE_LENGTH + g.NECK_LENGTH / 2))),
            ((g.HANDLE_WIDTH / 2, g.HANDLE_THICKNESS / 2, g.HANDLE_LENGTH / 2),
             (0.0, 0.0, -(g.FORK_LENGTH - g.HANDLE_LENGTH / 2))),
        ]
        shape = p.createCollisionShapeArray([p.GEOM_BOX] * 3, halfExtents=[list(b[0]) for b in boxes],
                                            collisionFramePositions=[list(b[1]) for b in boxes],
                                            physicsClientId=self.client)
        return p.createMultiBody(0.0, shape, physicsClientId=self.client)

    def _make_food_body(self, food: FoodModel) -> int:
        if self._food_body is not None:
            p.removeBody(self._food_body, physicsClientId=self.client)
        shape = p.createCollisionShape(p.GEOM_MESH, vertices=food.vertices.tolist(), physicsClientId=self.client)
        return p.createMultiBody(0.0, shape, physicsClientId=self.client)

    def _make_head_body(self, mouth: MouthModel) -> int:
        if self._head_body is not None:
            p.removeBody(self._head_body, physicsClientId=self.client)
        pieces = head_pieces(mouth, HEAD_EXTENT, max(HEAD_THICKNESS, mouth.depth + 0.02))
        cid = self.client
        shapes = [p.createCollisionShape(p.GEOM_MESH, vertices=v.tolist(), physicsClientId=cid) for v in pieces]
        n = len(shapes) - 1  # one body: the first piece is its base, the others fixed links at its origin
        return p.createMultiBody(0.0, shapes[0], linkMasses=[0.0] * n, linkCollisionShapeIndices=shapes[1:],
                                 linkVisualShapeIndices=[-1] * n, linkPositions=[[0.0, 0.0, 0.0]] * n,
                                 linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
                                 linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
                                 linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
                                 linkParentIndices=[0] * n, linkJointTypes=[p.JOINT_FIXED] * n,
                                 linkJointAxis=[[0.0, 0.0, 1.0]] * n, physicsClientId=cid)

    # --- state changes (the owner's thread only) ----------------------------------------
    def reset(self) -> None:
        """The arm back home (still), the food whole again, the person at rest, no bite pending."""
        prm = self.params
        arm_params = FakeArmParams(force_bias=prm.force_bias, torque_bias=prm.torque_bias,
                                   force_noise=prm.force_noise, torque_noise=prm.torque_noise,
                                   max_joint_speed=prm.max_joint_speed)
        self.arm = FakeArm(self.robot, q0=self._q0, params=arm_params, seed=self._seed)
        self.set_food(self._food_whole, self._t_ff_whole, whole=False)
        self.set_person(self.person)
        self.bites = 0
        self.T_base_fork = self.arm.fork_pose()

    def set_food(self, food: FoodModel, T_fork_food, whole: bool = True) -> None:
        """A new food item at T_fork_food (4, 4); ``whole``: what reset() brings back."""
        t = np.asarray(T_fork_food, dtype=float)
        if t.shape != (4, 4) or not np.all(np.isfinite(t)):
            raise ValueError("pose_on_fork: need a finite (4, 4) transform")
        if whole:
            self._food_whole, self._t_ff_whole = food, t
        self._set_food_state(food, t)
        self._still_since = None
        self._pull_until = -1.0

    def _set_food_state(self, food: FoodModel | None, t: np.ndarray | None) -> None:
        self.food, self.T_fork_food = food, t
        self.food_version = getattr(self, "food_version", 0) + 1
        if food is None:
            if self._food_body is not None:
                p.removeBody(self._food_body, physicsClientId=self.client)
            self._food_body = None
        else:
            self._food_body = self._make_food_body(food)
        self._update_payload()

    def set_person(self, person: Person) -> None:
        self.person = person
        self._head_body = self._make_head_body(person.mouth)
        self.head_offset = np.zeros(3)
        self.T_base_mouth = person.mouth_pose(0.0)
        self._place(self._head_body, self.T_base_mouth)
        self._still_since = None

    def _update_payload(self) -> None:
        prm = self.params
        t_sensor_fork = self.arm.t_sensor_forktip
        mass, moment = prm.fork_mass, prm.fork_mass * np.asarray(prm.fork_com, dtype=float)
        if self.food is not None:
            m_food = prm.food_density * float(self.food.volume)
            com_food = (t_sensor_fork @ self.T_fork_food)[:3, 3]  # the food frame's origin is its centroid
            mass, moment = mass + m_food, moment + m_food * com_food
        self.arm.set_payload(mass, moment / mass if mass > 0 else np.zeros(3))

    def _place(self, body: int | None, t: np.ndarray) -> None:
        if body is not None:
            pos, quat = _pose(t)
            p.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=self.client)

    # --- the step -----------------------------------------------------------------------
    def step(self, twist, dt: float, t: float, sense: bool = True) -> StepOutput | None:
        """Advance by dt [s] to sim time t [s] under the fork_tip twist (6,) [m/s, rad/s, base]
        (None: hold still).  With ``sense``: also the contacts, the person and the F/T reading
        (the raw wrench, the contacts, a bite if one happened); without (a step between two F/T
        samples): only the arm moves, and None is returned."""
        prm = self.params
        if twist is None:
            tw = np.zeros(6)
        else:
            tw = np.asarray(twist, dtype=float)
            tw = np.concatenate([_clamp(tw[:3], prm.max_linear_speed), _clamp(tw[3:], prm.max_angular_speed)])
        self.arm.step(tw, dt)
        self.T_base_fork = self.arm.fork_pose()
        if not sense:
            return None
        self.T_base_mouth = self.person.mouth_pose(t, self.head_offset)
        self._place(self._head_body, self.T_base_mouth)
        self._place(self._fork_body, self.T_base_fork)
        t_base_food = self.T_base_fork @ self.T_fork_food if self.food is not None else None
        if t_base_food is not None:
            self._place(self._food_body, t_base_food)
        contacts = self._contacts()
        event = self._person(t, self._since_sense(t), t_base_food)
        f_ext, tau_ext = self._external_wrench(contacts, t, t_base_food)
        force, torque = self.arm.ft_raw(f_ext, external_torque=tau_ext)
        return StepOutput(force, torque, contacts, event)

    def _since_sense(self, t: float) -> float:
        last, self._last_sense = getattr(self, "_last_sense", t), t
        return t - last

    def _contacts(self) -> list[Contact]:
        tip = self.T_base_fork[:3, 3]
        if np.linalg.norm(tip - self.T_base_mouth[:3, 3]) > CONTACT_RANGE:
            return []
        out = []
        t_mouth_base = invert_transform(self.T_base_mouth)
        a, b = self.person.mouth.semi_axes
        for name, body in (("fork", self._fork_body), ("food", self._food_body)):
            if body is None:
                continue
            pts = p.getClosestPoints(body, self._head_body, 0.0, physicsClientId=self.client)
            if not pts:
                continue
            deepest = min(pts, key=lambda c: c[8])
            depth = -float(deepest[8])
            if depth <= 0:
                continue
            normal = np.asarray(deepest[7], dtype=float)  # on the head, pointing at the fork/food
            point = np.asarray(deepest[5], dtype=float)
            pm = t_mouth_base[:3, :3] @ point + t_mouth_base[:3, 3]
            rim = math.hypot(pm[0] / a, pm[1] / b)  # 1 on the ellipse
            if pm[2] < -self.params.lip_width and rim < 1.0:
                place = "mouth"
            elif abs(rim - 1.0) * min(a, b) <= self.params.lip_width and pm[2] > -self.params.lip_width:
                place = "lips"
            else:
                place = "head"
            out.append(Contact(place, name, point, self.params.contact_stiffness * depth * normal, depth))
        return out

    def _external_wrench(self, contacts, t: float, t_base_food) -> tuple[np.ndarray, np.ndarray]:
        """The contacts' and the pull's force (3,) [N] and torque about the fork tips (3,) [N m], base."""
        tip = self.T_base_fork[:3, 3]
        f, tau = np.zeros(3), np.zeros(3)
        for c in contacts:
            f += c.force
            tau += cross3(c.point - tip, c.force)
        if t < self._pull_until and t_base_food is not None:
            phase = 1.0 - (self._pull_until - t) / self.params.pull_duration
            pull = -self.T_base_mouth[:3, 2] * self.params.pull_force * math.sin(math.pi * phase)
            f += pull
            tau += cross3(t_base_food[:3, 3] - tip, pull)
        return f, tau

    def _person(self, t: float, dt: float, t_base_food) -> BiteEvent | None:
        prm = self.params
        if self.food is None:
            return None
        if np.linalg.norm(self.T_base_fork[:3, 3] - self.T_base_mouth[:3, 3]) > CONTACT_RANGE:
            self._still_since = None
            return None
        twist = self.arm.tip_twist()
        lin, ang = float(np.linalg.norm(twist[:3])), float(np.linalg.norm(twist[3:]))
        t_mouth_food = invert_transform(self.T_base_mouth) @ t_base_food
        v = self.food.vertices @ t_mouth_food[:3, :3].T + t_mouth_food[:3, 3]
        # past the face plane by bite_depth, through the opening (the centroid or a vertex behind
        # the face plane inside the ellipse: a coarse mesh may have no vertex inside it)
        mouth = self.person.mouth
        deep = bool(np.any(v[:, 2] < -prm.bite_depth))
        through = bool(mouth.inside_ellipse(t_mouth_food[:2, 3])) or bool(
            np.any(mouth.inside_ellipse(v[:, :2]) & (v[:, 2] < 0.0)))
        if not (deep and through) or lin > prm.still_speed or ang > prm.still_rate:
            self._still_since = None
            return None
        if self._still_since is None:
            self._still_since = t
        if t - self._still_since < prm.bite_dwell:
            return None
        self._still_since = None
        volume = float(self.food.volume)
        rest, t_new = bite(self.food, t_mouth_food, return_transform=True)
        left = float(rest.volume) if rest is not None else 0.0
        if volume - left < prm.min_bite_volume:
            return None
        self.bites += 1
        self._set_food_state(rest, self.T_fork_food @ t_new if rest is not None else None)
        self._pull_until = t + prm.pull_duration
        return BiteEvent(self.bites, t, volume - left, left)

    # --- what others read ---------------------------------------------------------------
    @property
    def food_type(self) -> str:
        return self._food_whole.food_type

    @property
    def initial_volume(self) -> float:
        """[m^3] the whole food item (before its first bite)."""
        return float(self._food_whole.volume)

    @property
    def T_base_food(self) -> np.ndarray | None:
        return None if self.food is None else self.T_base_fork @ self.T_fork_food

    def snapshot(self, t: float) -> SceneSnapshot:
        food = None
        if self.food is not None:
            food = FoodSnapshot(self.food.food_type, self.food.vertices, self.food.faces, self.food_version)
        m = self.person.mouth
        return SceneSnapshot(t, self.arm.q.copy(), self.T_base_food, food, self.T_base_mouth.copy(),
                             m.width, m.height, m.depth)

    def with_params(self, **changes) -> None:
        """Change WorldParams fields (the noise, limits, ...) in place; the bias/noise go to the sensor."""
        self.params = replace(self.params, **changes)
        ap = self.arm.params
        self.arm.params = replace(ap, force_bias=self.params.force_bias, torque_bias=self.params.torque_bias,
                                  force_noise=self.params.force_noise, torque_noise=self.params.torque_noise,
                                  max_joint_speed=self.params.max_joint_speed)
        self._update_payload()

    def close(self) -> None:
        self.robot.close()

