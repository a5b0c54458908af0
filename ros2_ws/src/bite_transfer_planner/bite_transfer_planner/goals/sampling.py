"""Goal sampling: the goal distribution D_g and Algorithm 1's loop (paper Section III-B
"Sampling Food Objects with Projection", Appendix A).

* :class:`GoalDistribution` is D_g: fork orientations whose +z axis (the tines, fork_tip
  frame) lies in a spherical cap of half-angle ``cap_half_angle`` around the into-mouth
  axis (-z of the mouth frame), uniform on the cap, with a free roll about the fork axis;
  food-centre offsets uniform in a box in the mouth frame, optionally widened by the food's
  size (the Appendix A remark on large foods / small mouths).  A sample is a FOOD pose in
  the mouth frame, T_mouth_food = [R_fork @ R_fork_food | offset]; the fork pose follows as
  T_mouth_fork = T_mouth_food @ inv(T_fork_food).
* :func:`sample_feasible_goals` is the Algorithm 1 loop (until N accepted, the candidate
  budget, or the timeout), with the projection check of ``constraints.py`` by default.
Units: m, rad, s.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.transforms import validate_transforms

from bite_transfer_planner.constraints import combine_bodies, projection_check


# ----------------------------------------------------------------------------- D_g
@dataclass
class GoalDistribution:
    """D_g (Section III-B): fork-axis cap about -z_mouth and a food-centre offset box.

    cap_half_angle [rad]; offset_min, offset_max (3,) [m] in the mouth frame.
    roll_limit [rad]: with a ``reference`` (3, 3) (the start's fork_tip orientation in the mouth
    frame), the roll about the fork axis is drawn within +-roll_limit of the roll nearest the
    reference's (for each fork axis drawn), not over the full turn; pi (or no reference): the
    full turn, the paper's D_g.  Our departure for a calmer arm: the roll is what the wrist turns,
    and a food turned half a turn about the fork presents the same cross-section to the mouth.
    """

    cap_half_angle: float
    offset_min: np.ndarray
    offset_max: np.ndarray
    roll_limit: float = math.pi
    reference: np.ndarray | None = None

    def __post_init__(self):
        self.offset_min = np.asarray(self.offset_min, dtype=float).reshape(3)
        self.offset_max = np.asarray(self.offset_max, dtype=float).reshape(3)
        if not (math.isfinite(self.cap_half_angle) and 0.0 < self.cap_half_angle <= math.pi):
            raise ValueError(f"cap_half_angle: must be in (0, pi], got {self.cap_half_angle!r}")
        if not (np.all(np.isfinite(self.offset_min)) and np.all(np.isfinite(self.offset_max))):
            raise ValueError("offset_min/offset_max: must be finite")
        if np.any(self.offset_min > self.offset_max):
            raise ValueError("offset_min/offset_max: need offset_min <= offset_max")
        if not (math.isfinite(self.roll_limit) and 0.0 < self.roll_limit <= math.pi):
            raise ValueError(f"roll_limit: must be in (0, pi], got {self.roll_limit!r}")
        if self.reference is not None:
            self.reference = np.asarray(self.reference, dtype=float)
            if self.reference.shape != (3, 3) or not np.all(np.isfinite(self.reference)):
                raise ValueError(f"reference: need a finite (3, 3) rotation, got shape {self.reference.shape}")

    @classmethod
    def from_params(cls, params, food_extents=None, reference=None) -> GoalDistribution:
        """From PlannerParams; with ``params.widen_with_bbox`` and ``food_extents`` (3,) [m]
        the offset box grows by ``widen_fraction * max(food_extents) / 2`` on every side
        (the food's orientation in the mouth frame is not known in advance, so the largest
        half-extent is used on all axes; Appendix A).  ``reference``: the start's fork_tip
        orientation in the mouth frame, for ``params.roll_limit``."""
        lo = np.asarray(params.offset_min, dtype=float)
        hi = np.asarray(params.offset_max, dtype=float)
        if params.widen_with_bbox and food_extents is not None:
            ext = np.asarray(food_extents, dtype=float).reshape(3)
            w = params.widen_fraction * float(ext.max()) / 2.0
            lo, hi = lo - w, hi + w
        return cls(params.cap_half_angle, lo, hi, params.roll_limit, reference)

    def sample_fork_rotations(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3, 3) fork_tip orientations in the mouth frame: fork +z uniform on the cap
        about -z_mouth, roll about the fork axis uniform in [-pi, pi) (or within +-roll_limit of
        the reference's nearest roll: see the class)."""
        u = rng.random((n, 3))
        cos_t = np.clip(1.0 - u[:, 0] * (1.0 - math.cos(self.cap_half_angle)), -1.0, 1.0)  # uniform area
        sin_t = np.sqrt(1.0 - cos_t * cos_t)   # theta in [0, pi]: sin >= 0
        phi = 2.0 * math.pi * u[:, 1]
        psi = -math.pi + 2.0 * math.pi * u[:, 2]
        # R = R_tilt(theta about (sin phi, -cos phi, 0)) @ R_base @ Rz(psi), R_base = diag(1,-1,-1),
        # in closed form (Rodrigues for an axis in the xy plane): the columns T0, T1, T2 of R_tilt
        ax, ay = np.sin(phi), -np.cos(phi)
        one_c = 1.0 - cos_t
        t0 = np.stack([cos_t + ax * ax * one_c, ax * ay * one_c, -ay * sin_t], axis=1)
        t1 = np.stack([ax * ay * one_c, cos_t + ay * ay * one_c, ax * sin_t], axis=1)
        t2 = np.stack([ay * sin_t, -ax * sin_t, cos_t], axis=1)
        if self.reference is not None and self.roll_limit < math.pi:
            # the roll psi0 that brings R(psi) nearest the reference: max trace(ref^T R_tilt R_base Rz(psi))
            ref = self.reference
            m00, m10 = t0 @ ref[:, 0], t0 @ ref[:, 1]       # (ref^T R_tilt)[i, 0]
            m01, m11 = -(t1 @ ref[:, 0]), -(t1 @ ref[:, 1])  # (ref^T R_tilt R_base)[i, 1]
            psi0 = np.arctan2(m01 - m10, m00 + m11)
            psi = psi0 + self.roll_limit * (2.0 * u[:, 2] - 1.0)
        c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
        out = np.empty((n, 3, 3))
        out[:, :, 0] = c * t0 - s * t1      # R_tilt @ [[c, -s, 0], [-s, -c, 0], [0, 0, -1]]
        out[:, :, 1] = -s * t0 - c * t1
        out[:, :, 2] = -t2
        return out

    def sample_offsets(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) food-centre positions [m] in the mouth frame, uniform in the box."""
        return self.offset_min + rng.random((n, 3)) * (self.offset_max - self.offset_min)

    def sample_parts(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """The draws of :meth:`sample` before they are composed with the food's pose on the fork:
        fork_tip orientations (n, 3, 3) and food-centre offsets (n, 3) in the mouth frame (the
        same random stream: ``compose_goals(*sample_parts(n, rng), T) == sample(n, rng, T)``)."""
        return self.sample_fork_rotations(n, rng), self.sample_offsets(n, rng)

    def sample(self, n: int, rng: np.random.Generator, T_fork_food) -> np.ndarray:
        """(n, 4, 4) goal food poses T_mouth_food ~ D_g for the food held at T_fork_food (4,4)."""
        return compose_goals(*self.sample_parts(n, rng), T_fork_food)


def compose_goals(r_fork: np.ndarray, offsets: np.ndarray, T_fork_food) -> np.ndarray:
    """(n, 4, 4) T_mouth_food = [r_fork @ R_fork_food | offsets] from fork orientations (n, 3, 3)
    and food-centre offsets (n, 3) in the mouth frame."""
    t_ff = np.asarray(T_fork_food, dtype=float)
    out = np.zeros((len(r_fork), 4, 4))
    out[:, :3, :3] = r_fork @ t_ff[:3, :3]
    out[:, :3, 3] = offsets
    out[:, 3, 3] = 1.0
    return out


# ----------------------------------------------------------------------------- Algorithm 1
@dataclass
class SamplingResult:
    """Output of :func:`sample_feasible_goals`.

    goals: (n, 4, 4) accepted goal food poses T_mouth_food (n <= N);
    n_candidates: poses drawn from D_g; n_batches; elapsed [s];
    reason: "ok", "candidate budget exhausted" or "timeout";
    n_accepted: candidates that passed the check (>= len(goals): the last batch may
    overshoot N and the surplus is dropped).
    """

    goals: np.ndarray
    n_candidates: int
    n_batches: int
    elapsed: float
    reason: str
    n_accepted: int = 0

    @property
    def n_goals(self) -> int:
        return int(len(self.goals))

    @property
    def accepted_fraction(self) -> float:
        """Accepted / drawn candidates (counting the surplus of the last batch)."""
        return max(self.n_accepted, self.n_goals) / self.n_candidates if self.n_candidates else 0.0


def sample_feasible_goals(mouth: MouthModel, food, T_fork_food, params, rng: np.random.Generator,
                          attached=None, check=projection_check, distribution=None) -> SamplingResult:
    """Algorithm 1: draw batches of ``params.batch_size`` goals from D_g (``learned_batch_size``
    with the learned check) and keep the collision-free ones until ``params.n_samples`` are
    found, ``params.max_candidates`` were drawn ("candidate budget exhausted") or
    ``params.sampling_timeout`` passed ("timeout").

    food: FoodModel; T_fork_food (4,4) p_f; attached: rigid bodies in the food frame
    [(verts, edges or faces)]; check(mouth, vertices, edges, T (B,4,4)) -> bool (B,);
    distribution: a GoalDistribution (default: from params and the food's extents).
    Never loops forever; a food that cannot fit returns zero goals with the reason.
    A check with a ``check_parts(mouth, r_fork (B,3,3), offsets (B,3)) -> bool (B,)`` method (the
    learned check, bound to this food and T_fork_food) and a distribution with ``sample_parts``
    take a faster path: the candidates are judged before they are composed, and only the
    accepted ones become (4, 4) poses.  The random stream and the goals are the same.
    """
    t0 = time.perf_counter()
    t_ff = validate_transforms(T_fork_food, "T_fork_food")
    if t_ff.shape != (4, 4):
        raise ValueError(f"T_fork_food: expected shape (4, 4), got {t_ff.shape}")
    dist = distribution or GoalDistribution.from_params(params, food.extents)
    verts, edges = combine_bodies(food.vertices, food.edges, attached)
    need = int(params.n_samples)
    learned = getattr(check, "check_parts", None)
    by_parts = learned if hasattr(dist, "sample_parts") else None
    batch = params.batch_size if learned is None else params.learned_batch_size
    accepted: list[np.ndarray] = []
    n_acc = n_cand = n_batches = 0
    reason = "ok"
    while n_acc < need:
        if n_cand >= params.max_candidates:
            reason = "candidate budget exhausted"
            break
        if time.perf_counter() - t0 > params.sampling_timeout:
            reason = "timeout"
            break
        b = int(min(batch, params.max_candidates - n_cand))
        if by_parts is not None:
            r_fork, offsets = dist.sample_parts(b, rng)
            ok = by_parts(mouth, r_fork, offsets)
            good = compose_goals(r_fork[ok], offsets[ok], t_ff) if np.any(ok) else None
        else:
            cand = dist.sample(b, rng, t_ff)
            ok = check(mouth, verts, edges, cand)
            good = cand[ok] if np.any(ok) else None
        n_cand += b
        n_batches += 1
        if good is not None:
            accepted.append(good)
            n_acc += len(good)
    goals = np.concatenate(accepted)[:need] if accepted else np.zeros((0, 4, 4))
    return SamplingResult(goals, n_cand, n_batches, time.perf_counter() - t0, reason, n_acc)
