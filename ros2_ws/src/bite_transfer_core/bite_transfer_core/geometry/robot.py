"""Franka Panda holding the fork: FK, verified IK and link meshes on a pybullet DIRECT client.

The planner works in food-pose space (Section III); every food pose p maps to a fork_tip pose
(T_base_forktip = T_base_mouth @ T_mouth_food @ inv(p_f)) and, through IK, to a joint vector
q, whose link poses are what the comfort ray cast (Eq. 12-13, "applied on both the food item
mesh and the entire simulated robot mesh and fork") and the collision checks need.

Scene convention (shared with scene.py): base = panda_link0 at the origin, gravity -z, the
person sits facing the robot along base +x.  ``DEFAULT_T_BASE_MOUTH`` puts the mouth 0.60 m in
front of the base at 0.50 m height with +z_mouth (out of the mouth) pointing back at the robot
(-x base), +y_mouth up (+z base), +x_mouth = y cross z = -y base.  Fork poses pointing into the
mouth (fork +z within 45 deg of base +x, tips at the mouth) are reachable there (test_robot.py;
59/60 random cone poses in a check), but with the 0.235 m fork the horizontal and upward ones
need the wrist near its limits (q4 ~ -2.8, q5 ~ +/-2.9 or q6 ~ 2.7-3.7); moving the mouth to
0.55-0.80 m or 0.40-0.60 m height did not change that, so the mouth stays at (0.60, 0, 0.50).

``ik`` verifies every pybullet solution by FK and restarts from other seeds before it gives up,
so an unreachable pose inside the reach bound is the slow case; poses beyond the reach bound are
refused at once (timings: ``python -m bite_transfer_planner.bench.comfort``).

Not thread-safe: FK and IK set the joint state of the client's robot.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
import pybullet as p
import pybullet_data
import trimesh

from bite_transfer_core.frames import ARM_JOINT_NAMES, HOME_Q
from bite_transfer_core.geometry.fork import GRASP_FINGER_OPENING, T_HAND_FORKTIP, fork_mesh, load_panda_mesh
from bite_transfer_core.transforms import _quat_to_matrix_single, matrix_to_quat, quat_to_matrix, rotation_angle

# Reach bound: the hand flange is never farther than this from the shoulder (joint 2 axis at
# z = 0.333): 0.3266 (upper arm) + 0.3928 (forearm) + 0.1385 (wrist to flange) m, plus margin.
_SHOULDER = np.array([0.0, 0.0, 0.333])
_MAX_REACH = 0.87

ARM_LINK_NAMES = tuple(f"panda_link{i}" for i in range(0, 8))
HAND_LINK_NAMES = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
LINK_NAMES = ARM_LINK_NAMES + HAND_LINK_NAMES
"""Keys of ``link_meshes()`` / ``fk_links()``; panda_link8 has no geometry and is left out."""

URDF_PATH = os.path.join(pybullet_data.getDataPath(), "franka_panda", "panda.urdf")


@dataclass
class IKResult:
    """Result of ``PandaFork.ik``.

    q: (7,) joint vector [rad] (the best found, even when ``success`` is False);
    success: pose reached within the tolerances and q within the joint limits (checked by FK);
    pos_err: [m] fork_tip position error of q; rot_err: [rad] fork_tip rotation error of q.
    """

    q: np.ndarray
    success: bool
    pos_err: float
    rot_err: float


class PandaFork:
    """The Panda with the fork on a private pybullet DIRECT client; the fork_tip is the end effector.

    Use as a context manager or call ``close()``.  ``client`` (int) and ``body`` (int) are public
    so that other modules (the comfort evaluator) can add bodies to the same client.
    """

    def __init__(self, client: int | None = None):
        self._own_client = client is None
        self.client = p.connect(p.DIRECT) if client is None else int(client)
        cid = self.client
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        self.body = p.loadURDF(URDF_PATH, basePosition=[0, 0, 0], useFixedBase=True,
                               physicsClientId=cid)
        name_to_index = {}
        child_to_index = {}
        for i in range(p.getNumJoints(self.body, physicsClientId=cid)):
            info = p.getJointInfo(self.body, i, physicsClientId=cid)
            name_to_index[info[1].decode()] = i
            child_to_index[info[12].decode()] = i
        self.joint_names: tuple[str, ...] = ARM_JOINT_NAMES
        self._joint_idx = [name_to_index[n] for n in ARM_JOINT_NAMES]
        infos = [p.getJointInfo(self.body, i, physicsClientId=cid) for i in self._joint_idx]
        self.lower = np.array([inf[8] for inf in infos])   # (7,) [rad]
        self.upper = np.array([inf[9] for inf in infos])   # (7,) [rad]
        self.home = HOME_Q.copy()
        self._hand_idx = child_to_index["panda_hand"]
        # link index for each mesh frame (-1: base); mesh frame = link frame, except the right
        # finger's mesh, turned by pi about z (URDF): fk_links_array
        self._mesh_link_idx = [-1] + [child_to_index[n] for n in LINK_NAMES[1:]]
        self._state_idx = [i for i in self._mesh_link_idx if i >= 0]
        self._right_finger = LINK_NAMES.index("panda_rightfinger")
        # fingers fixed at the grasp width; every movable DoF for the IK null space
        self._finger_idx = [name_to_index["panda_finger_joint1"], name_to_index["panda_finger_joint2"]]
        for j in self._finger_idx:
            p.resetJointState(self.body, j, GRASP_FINGER_OPENING, physicsClientId=cid)
        n_dof = len(self._joint_idx) + len(self._finger_idx)
        self._ik_lower = list(self.lower) + [GRASP_FINGER_OPENING] * 2
        self._ik_upper = list(self.upper) + [GRASP_FINGER_OPENING] * 2
        self._ik_range = list(self.upper - self.lower) + [1e-4] * 2
        self._ik_damping = [0.01] * n_dof
        self._t_hand_forktip = T_HAND_FORKTIP.copy()
        self._t_forktip_hand = np.linalg.inv(T_HAND_FORKTIP)
        self._p_hand_forktip = T_HAND_FORKTIP[:3, 3].tolist()
        # random restarts for ik(): a fixed bank, so a call's result never depends on history
        self._restart_bank = np.random.default_rng(0).uniform(self.lower, self.upper, (64, 7))
        self._meshes: dict[str, trimesh.Trimesh] | None = None
        self._q_set: list[float] | None = None  # the joints set_q last set

    # --- lifecycle ----------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the client (only if this object created it). Idempotent."""
        if self.client is not None and self._own_client:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
        self.client = None

    def __enter__(self) -> PandaFork:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - best effort at garbage collection
        try:
            self.close()
        except (AttributeError, TypeError, p.error):  # half-built object or interpreter shutdown
            pass

    # --- kinematics ---------------------------------------------------------------------
    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q: need 7 finite joint values, got shape {q.shape}")
        return q

    def set_q(self, q) -> None:
        """Set the client's arm joints to q (7,) [rad] (skipped when unchanged).  In plain floats:
        FK, IK and the comfort casts call it thousands of times a plan."""
        arr = np.asarray(q, dtype=float)
        v = arr.reshape(-1).tolist()
        if v == self._q_set:  # (a NaN is never equal: it is refused below)
            return
        if len(v) != 7 or not all(math.isfinite(x) for x in v):
            raise ValueError(f"q: need 7 finite joint values, got shape {arr.shape}")
        p.resetJointStatesMultiDof(self.body, self._joint_idx, [[x] for x in v], physicsClientId=self.client)
        self._q_set = v

    def _hand_pose(self) -> np.ndarray:
        st = p.getLinkState(self.body, self._hand_idx, computeForwardKinematics=1,
                            physicsClientId=self.client)
        t = np.eye(4)
        t[:3, :3] = quat_to_matrix(np.asarray(st[5]))
        t[:3, 3] = st[4]
        return t

    def fk(self, q) -> np.ndarray:
        """T_base_forktip (4, 4) at joint vector q (7,) [rad]."""
        self.set_q(q)
        return self._hand_pose() @ self._t_hand_forktip

    def jacobian(self, q) -> np.ndarray:
        """(6, 7) fork_tip Jacobian at q (7,) [rad], base frame: linear rows [m/rad] over
        angular rows [rad/rad] (pybullet's analytic ``calculateJacobian`` at the tine tips)."""
        q = self._check_q(q)
        self.set_q(q)
        dofs = [float(x) for x in q] + [GRASP_FINGER_OPENING] * len(self._finger_idx)
        zeros = [0.0] * len(dofs)
        lin, ang = p.calculateJacobian(self.body, self._hand_idx, self._t_hand_forktip[:3, 3].tolist(), dofs,
                                       zeros, zeros, physicsClientId=self.client)
        return np.vstack([np.asarray(lin)[:, :7], np.asarray(ang)[:, :7]])

    def fk_links(self, q) -> dict[str, np.ndarray]:
        """World (base) poses (4, 4) of each link's mesh frame at q (7,); keys = ``LINK_NAMES``."""
        return dict(zip(LINK_NAMES, self.fk_links_array(q)))

    def fk_links_array(self, q) -> np.ndarray:
        """Like ``fk_links`` as one (len(LINK_NAMES), 4, 4) array in ``LINK_NAMES`` order."""
        self.set_q(q)
        states = p.getLinkStates(self.body, self._state_idx, computeForwardKinematics=1,
                                 physicsClientId=self.client)
        pos = np.array([(0.0, 0.0, 0.0)] + [st[4] for st in states])  # fixed base at the origin
        quat = np.array([(0.0, 0.0, 0.0, 1.0)] + [st[5] for st in states])
        t = np.zeros((len(LINK_NAMES), 4, 4))
        t[:, :3, :3] = quat_to_matrix(quat)
        t[:, :3, 3] = pos
        t[:, 3, 3] = 1.0
        # mesh frame = link frame @ offset: only the right finger's differs (x, y negated)
        t[self._right_finger, :3, :2] *= -1.0
        return t

    def fk_links_poses(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Mesh-frame poses at q (7,) as pybullet gives them: positions (L, 3) [m] and
        quaternions (L, 4) (x, y, z, w), L = len(LINK_NAMES), in LINK_NAMES order; no matrix
        conversion (the fast path for re-posing pybullet bodies)."""
        self.set_q(q)
        states = p.getLinkStates(self.body, self._state_idx, computeForwardKinematics=1,
                                 physicsClientId=self.client)
        pos = np.empty((len(LINK_NAMES), 3))
        quat = np.empty((len(LINK_NAMES), 4))
        pos[0], quat[0] = 0.0, (0.0, 0.0, 0.0, 1.0)
        for k, st in enumerate(states, start=1):
            pos[k] = st[4]
            quat[k] = st[5]
        # right finger mesh: link frame turned by pi about z: q * (0, 0, 1, 0)
        k = self._right_finger
        x, y, z, w = quat[k]
        quat[k] = (y, -x, w, -z)
        return pos, quat

    def pose_error(self, q, t_target: np.ndarray) -> tuple[float, float]:
        """(position error [m], rotation error [rad]) of fk(q) w.r.t. T_base_forktip target (4, 4)."""
        t = self.fk(q)
        return (float(np.linalg.norm(t[:3, 3] - t_target[:3, 3])),
                float(rotation_angle(t[:3, :3], t_target[:3, :3])))

    def _errors(self, q, tip: list[float], hand_quat: list[float]) -> tuple[float, float]:
        """pose_error for ik's loop in plain floats: the fork tip's distance to ``tip`` (3,) [m]
        and the hand's rotation angle to ``hand_quat`` (x, y, z, w) [rad] (the same angle as the
        fork tip's, which is rigid with the hand)."""
        self.set_q(q)
        st = p.getLinkState(self.body, self._hand_idx, computeForwardKinematics=1, physicsClientId=self.client)
        r = _quat_to_matrix_single(np.asarray(st[5])).tolist()
        x, y, z = self._p_hand_forktip
        pos = [st[4][k] + r[k][0] * x + r[k][1] * y + r[k][2] * z - tip[k] for k in range(3)]
        # (pybullet's quaternion is unit only to about 1e-8: near 0 the angle needs it normalised)
        n = math.sqrt(sum(a * a for a in st[5]))
        dot = abs(sum(a * b for a, b in zip(st[5], hand_quat))) / n
        return math.sqrt(pos[0] ** 2 + pos[1] ** 2 + pos[2] ** 2), 2.0 * math.acos(min(dot, 1.0))

    def ik(self, t_base_forktip, q_seed=None, max_iters: int = 20, tol_pos: float = 1e-3,
           tol_rot: float = 1e-2, n_restarts: int = 24, n_null: int = 2) -> IKResult:
        """Joint vector reaching T_base_forktip (4, 4), verified by FK.

        pybullet's damped-least-squares IK with the joint limits as a null-space task
        (rest pose = the seed), refined ``max_iters`` times (reset the joints to the last
        solution and re-solve), clipped to the limits.  Seeds: ``q_seed`` (default ``home``),
        then ``home``, then ``n_restarts`` random configurations (a fixed bank of up to 64:
        deterministic); the first ``n_null`` solves per seed use the null space, the rest plain DLS
        (tight convergence).  A hand target beyond the arm's reach bound returns at once.
        success is True only if
        FK(q) is within tol_pos [m] and tol_rot [rad] of the target and q is within limits;
        otherwise the best q is returned with success=False.
        """
        t_target = np.asarray(t_base_forktip, dtype=float)
        if t_target.shape != (4, 4) or not np.all(np.isfinite(t_target)):
            raise ValueError("t_base_forktip: need a finite (4, 4) transform")
        t_hand = t_target @ self._t_forktip_hand
        pos = t_hand[:3, 3].tolist()
        quat = matrix_to_quat(t_hand[:3, :3]).tolist()
        tip = t_target[:3, 3].tolist()
        if np.linalg.norm(t_hand[:3, 3] - _SHOULDER) > _MAX_REACH:
            q0 = self.home if q_seed is None else self._check_q(q_seed)
            e_pos, e_rot = self.pose_error(q0, t_target)
            return IKResult(q0.copy(), False, e_pos, e_rot)
        seeds = [self.home if q_seed is None else self._check_q(q_seed)]
        if n_restarts >= 0:  # n_restarts < 0: a local solve from q_seed only (planner edges)
            seeds += [self.home] + list(self._restart_bank[:n_restarts])
        best = None
        for k, seed in enumerate(seeds):
            if k == 1 and q_seed is None:
                continue
            q = np.clip(seed, self.lower, self.upper)
            rest = list(q) + [GRASP_FINGER_OPENING] * 2
            seed_best, stall = np.inf, 0
            for it in range(max_iters):
                self.set_q(q)
                if it < n_null:  # null-space solve: joint limits, pulled toward the seed
                    sol = p.calculateInverseKinematics(
                        self.body, self._hand_idx, pos, quat,
                        lowerLimits=self._ik_lower, upperLimits=self._ik_upper,
                        jointRanges=self._ik_range, restPoses=rest, jointDamping=self._ik_damping,
                        maxNumIterations=50, residualThreshold=1e-6, physicsClientId=self.client)
                else:  # plain damped least squares from the current q: converges tightly
                    sol = p.calculateInverseKinematics(
                        self.body, self._hand_idx, pos, quat, jointDamping=self._ik_damping,
                        maxNumIterations=50, residualThreshold=1e-7, physicsClientId=self.client)
                q = np.clip(np.asarray(sol[:7]), self.lower, self.upper)
                e_pos, e_rot = self._errors(q, tip, quat)
                if best is None or e_pos + 0.1 * e_rot < best.pos_err + 0.1 * best.rot_err:
                    best = IKResult(q.copy(), False, e_pos, e_rot)
                if e_pos <= tol_pos and e_rot <= tol_rot:
                    return self._polish(IKResult(q.copy(), True, e_pos, e_rot), pos, quat, t_target)
                # abandon a seed that has stopped improving (stuck at a joint limit / local min)
                err = e_pos + 0.1 * e_rot
                stall = stall + 1 if err > 0.9 * seed_best else 0
                seed_best = min(seed_best, err)
                if it >= n_null and stall >= 3:
                    break
        return best

    def pull_toward(self, t_base_forktip, res: IKResult, q_ref, iterations: int = 20,
                    gain: float = 0.5) -> IKResult:
        """An IK solution moved along the arm's self-motion toward ``q_ref`` (7,): the fork tip stays
        at T_base_forktip while |q - q_ref|_1 shrinks (gradient projection: each step is
        ``gain * (q_ref - q)`` projected on the Jacobian's null space, then a local IK re-solve).
        Stops when a step gains under 1 mrad or a re-solve fails; never returns a solution farther
        from q_ref than ``res``.  An unsuccessful ``res`` comes back unchanged."""
        if not res.success:
            return res
        q_ref = self._check_q(q_ref)
        best = res
        for _ in range(iterations):
            jac = self.jacobian(best.q)
            step = gain * (q_ref - best.q)
            step -= np.linalg.pinv(jac) @ (jac @ step)
            trial = self.ik(t_base_forktip, np.clip(best.q + step, self.lower, self.upper), max_iters=6,
                            n_restarts=-1, n_null=0)
            if not trial.success or np.abs(trial.q - q_ref).sum() > np.abs(best.q - q_ref).sum() - 1e-3:
                break
            best = trial
        return best

    def _polish(self, res: IKResult, pos, quat, t_target, n: int = 2) -> IKResult:
        """A few plain DLS steps from an accepted solution; keeps the best within the limits."""
        for _ in range(n):
            if res.pos_err < 1e-6 and res.rot_err < 1e-5:
                break
            self.set_q(res.q)
            sol = p.calculateInverseKinematics(
                self.body, self._hand_idx, pos, quat, jointDamping=self._ik_damping,
                maxNumIterations=50, residualThreshold=1e-7, physicsClientId=self.client)
            q = np.clip(np.asarray(sol[:7]), self.lower, self.upper)
            e_pos, e_rot = self._errors(q, t_target[:3, 3].tolist(), quat)
            if e_pos + 0.1 * e_rot >= res.pos_err + 0.1 * res.rot_err:
                break
            res = IKResult(q, True, e_pos, e_rot)
        return res

    # --- geometry -----------------------------------------------------------------------
    def link_meshes(self) -> dict[str, trimesh.Trimesh]:
        """Triangle meshes (in each link's mesh frame, m) for ``LINK_NAMES``.

        pybullet_data's Panda collision OBJs: 32-1308 triangles each (the low-poly shells
        of the visual meshes, same bounds within 1 mm), which keeps exact checks and ray
        casts fast.  Copies; cached after the first call.
        """
        if self._meshes is None:
            meshes = {}
            for n in LINK_NAMES:
                file = {"panda_hand": "hand", "panda_leftfinger": "finger",
                        "panda_rightfinger": "finger"}.get(n, n.replace("panda_", ""))
                meshes[n] = load_panda_mesh(file, "collision")
            self._meshes = meshes
        return {k: v.copy() for k, v in self._meshes.items()}

    @staticmethod
    def fork_mesh() -> trimesh.Trimesh:
        """The fork in the fork_tip frame (see geometry.fork)."""
        return fork_mesh()
