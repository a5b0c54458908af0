"""One bite's execution (node-free): the trajectory follower (follower.py, paper Appendix C
"Trajectory Following" and "Facial Keypoint Visual Servoing") plus the checks that stop it, and
the retreat along the mouth axis afterwards.

:func:`check_plan` refuses a plan before anything moves (no waypoints, NaN or non-rigid poses,
a start farther than ``start_tolerance`` / ``start_angle_tolerance`` from the fork now).
:class:`BiteExecution` is ticked by the node at its control rate with what it last heard:

* the fork pose (/ee_pose) and the mouth pose (/mouth_state): the path's waypoints are fork_tip
  poses relative to the mouth the plan was made for, re-anchored to the latest mouth every tick;
* the watchdog's level and age: a FAULT, or a status older than ``watchdog_timeout`` (the
  watchdog died), ends the bite ABORTED_WATCHDOG;
* the mouth: reported not detected (at once), silent for longer than ``mouth_timeout``, or
  jumping more than ``max_mouth_jump`` between two messages (a head jerk; tracking cannot be
  trusted) -> MOUTH_LOST; except in the final approach of a path to the mouth (its last waypoint
  nearer the mouth than its first): once the fork has come within ``blind_distance`` of the goal,
  the food and the fork in front of the mouth hide it from the camera (paper Appendix C: the
  external camera), so a mouth not detected or silent no longer ends the bite: the fork goes on to
  the goal relative to the last mouth seen (a jump still ends it), and :attr:`mouth_watched` turns
  false (the node then tells the watchdog that the mouth is not required, as in the hold).  On the
  way out (a path away from the mouth, the retreat) the same holds throughout: the fork starts in
  the mouth, hidden behind the food, and moving away is what a lost mouth calls for; a jump there
  (the tracker finding the face again 2 cm from its held estimate, seen in a demo) does not stop
  the fork in the mouth either: the rest of the way out is relative to the last mouth trusted;
* the compensated force: above ``max_force``, or none for ``force_timeout`` -> ABORTED_FORCE;
* no progress for ``stall_timeout`` while following or backing out (the reference along the path
  stands still and the fork gets no ``STALL_DISTANCE`` nearer the goal: the arm is held back, or
  does not follow its commands) -> STALLED; the hold at the goal is meant to stand still.  In the
  final approach (or at the end) of a path to the mouth, a fork held back with at least
  ``contact_force`` for ``contact_time`` without progress (the lips against the food) has arrived
  where it is: the hold keeps it there relative to the mouth (not pushing on), or the end follows;
* a cancel request -> CANCELED.

Every end is a zero twist on that same tick ("stop the arm at once").  At the goal, with a
``hold_duration``, the fork is held at the last waypoint relative to the latest mouth (phase
"hold": the head may move while the person bites, and the fork goes with it, compliant through the
admittance controller) until the hold runs out or the caller cancels; while the mouth is not
tracked in the hold (the food in the mouth hides it) the fork holds still in base instead of
ending the bite, the force and watchdog checks still apply.  Then, with a retract distance, the
fork backs out along the mouth's +z (out of the mouth) at the follower's speed bound, and the goal
ends.  Units: m, rad, s, N; twists (6,) in base.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from bite_transfer_core.transforms import invert_transform, pose_to_matrix, rotation_angle, validate_transforms

from bite_transfer_control.follower import FollowerParams, TrajectoryFollower


class Outcome(IntEnum):
    """Equal to bite_transfer_msgs/action/ExecuteBite Result constants."""

    SUCCEEDED = 0
    ABORTED_FORCE = 1
    ABORTED_WATCHDOG = 2
    MOUTH_LOST = 3
    CANCELED = 4
    INVALID = 5
    STALLED = 6

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class ExecutionLimits:
    """What ends a bite early (units in the comments)."""

    max_force: float = 3.0            # [N] compensated force above this: ABORTED_FORCE
    watchdog_timeout: float = 0.05    # [s] no watchdog status for this long: ABORTED_WATCHDOG
    mouth_timeout: float = 0.3        # [s] no /mouth_state this long: MOUTH_LOST (9 frames at 30 Hz)
    force_timeout: float = 0.3        # [s] no compensated force this long: ABORTED_FORCE (moving blind)
    start_tolerance: float = 0.03     # [m] the plan's first pose this near the fork now
    start_angle_tolerance: float = 0.3  # [rad]
    retract_speed: float = 0.05       # [m/s]
    max_mouth_jump: float = 0.02      # [m] the mouth moving this much between two of its messages: MOUTH_LOST
    stall_timeout: float = 10.0       # [s] no progress this long (following or backing out): STALLED
    blind_distance: float = 0.03      # [m] the final approach to the mouth: the fork this near the goal
    contact_force: float = 0.25       # [N] held back at the end of the path with this force ...
    contact_time: float = 3.0         # [s] ... and no progress this long: arrived (at the lips); a fork creeping
                                      # through the lips (under 1 mm a second) is still on its way

    def __post_init__(self):
        for name, v in self.__dict__.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {v!r}")


@dataclass(frozen=True)
class Tick:
    """One control tick's answer: the twist (6,) to command, an outcome when the bite ended, its
    message, progress in [0, 1], distance to the goal [m], the phase ("follow", "hold", "retract", "done")."""

    twist: np.ndarray
    outcome: Outcome | None
    message: str
    progress: float
    distance_to_goal: float
    phase: str


ZERO = np.zeros(6)
MAX_HOLD = 60.0  # [s] the longest hold at the goal (a bite's wait)
STALL_DISTANCE = 0.001  # [m] the fork this much nearer the goal than it has been is progress


def pose_matrices(poses) -> np.ndarray:
    """geometry_msgs/Pose list -> (L, 4, 4) (quaternions normalised; NaN stays NaN for the check)."""
    if len(poses) == 0:
        return np.zeros((0, 4, 4))
    pos = np.array([[p.position.x, p.position.y, p.position.z] for p in poses], dtype=float)
    quat = np.array([[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w] for p in poses])
    with np.errstate(invalid="ignore", divide="ignore"):
        quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    return pose_to_matrix(pos, quat)


def check_plan(T_base_fork_plan, T_base_mouth_plan, T_base_fork_now, limits: ExecutionLimits) -> np.ndarray:
    """The plan's fork_tip waypoints (L, 4, 4) in the frame of the mouth it was made for
    (T_base_mouth_plan (4, 4)); ValueError with the reason when it must be refused."""
    if T_base_fork_plan is None or len(T_base_fork_plan) == 0:
        raise ValueError("plan.fork_poses: no waypoints")
    poses = validate_transforms(np.asarray(T_base_fork_plan, dtype=float), "plan.fork_poses", allow_empty=False)
    mouth = validate_transforms(np.asarray(T_base_mouth_plan, dtype=float), "mouth.pose")
    now = validate_transforms(np.asarray(T_base_fork_now, dtype=float), "fork pose")
    gap = float(np.linalg.norm(poses[0, :3, 3] - now[:3, 3]))
    ang = float(rotation_angle(poses[0, :3, :3], now[:3, :3]))
    if gap > limits.start_tolerance or ang > limits.start_angle_tolerance:
        raise ValueError(f"plan.fork_poses[0]: {gap * 1e3:.0f} mm and {ang:.2f} rad from the fork now "
                         f"(tolerance {limits.start_tolerance * 1e3:.0f} mm, {limits.start_angle_tolerance:.2f} rad)")
    return invert_transform(mouth) @ poses


class BiteExecution:
    """Follow ``T_mouth_fork`` (L, 4, 4), then retract ``retract_distance`` [m] (0: none).
    ``base_frame``: the path is fixed in base (the caller ticks with T_base_mouth = identity and no
    mouth checks apply: a move away from the person, e.g. a perception view); no retract then.
    ``hold_duration`` [s]: the hold at the goal (see the module docstring); 0: none."""

    def __init__(self, T_mouth_fork, params: FollowerParams, limits: ExecutionLimits, retract_distance: float = 0.0,
                 base_frame: bool = False, hold_duration: float = 0.0):
        if base_frame and retract_distance != 0.0:
            raise ValueError("retract_distance: must be 0 for a path fixed in base (no mouth axis)")
        if not (math.isfinite(hold_duration) and 0.0 <= hold_duration <= MAX_HOLD):
            raise ValueError(f"hold_duration: must be in [0, {MAX_HOLD:g}] s, got {hold_duration!r}")
        if hold_duration > 0.0 and (base_frame or not len(T_mouth_fork)):
            raise ValueError("hold_duration: needs a path relative to the mouth (not base_frame, not empty)")
        self.hold_duration = float(hold_duration)
        self._held = 0.0
        self.base_frame = bool(base_frame)
        if not (math.isfinite(retract_distance) and 0.0 <= retract_distance <= 0.3):
            raise ValueError(f"retract_distance: must be in [0, 0.3] m, got {retract_distance!r}")
        self.follower = TrajectoryFollower(T_mouth_fork, params) if len(T_mouth_fork) else None
        self.params, self.limits = params, limits
        self.retract_distance = float(retract_distance)
        self.phase = "follow" if self.follower is not None else "retract"
        self._retract_from: np.ndarray | None = None  # the fork in the mouth frame when the retreat began
        self.final_distance = math.nan
        self.outcome: Outcome | None = None
        self._stall = (-1.0, math.inf, 0.0)  # (reference time, nearest distance to the goal, seconds without progress)
        ends = np.asarray(T_mouth_fork, dtype=float)[[0, -1], :3, 3] if len(T_mouth_fork) else np.zeros((2, 3))
        self.to_mouth = not self.base_frame and float(np.linalg.norm(ends[1])) < float(np.linalg.norm(ends[0]))
        self.approach = False  # the final approach: within blind_distance of the goal on a path to the mouth
        self.held_short = False  # arrived in contact short of the goal: the hold keeps the fork there
        self._trusted: np.ndarray | None = None  # the last mouth (4, 4) that came without a loss or a jump
        self._frozen: np.ndarray | None = None   # on the way out after a jump: the mouth used from then on
        self.arrival = ""      # how the path ended, in words ("at the goal (1.2 mm)", "held back ... at the lips")

    @property
    def mouth_watched(self) -> bool:
        '''Whether a lost mouth ends the bite now (and the watchdog should watch it): not for a path in
        base, not in the final approach (the food hides the mouth), not in the hold, and not on the way
        out (a path away from the mouth, the retreat: moving away is what a lost mouth calls for).'''
        return not self.base_frame and self.to_mouth and not self.approach and self.phase == "follow"

    def _end(self, outcome: Outcome, message: str, distance: float = math.nan) -> Tick:
        self.outcome, self.phase = outcome, "done"
        if math.isfinite(distance):
            self.final_distance = distance
        return Tick(ZERO.copy(), outcome, message, self._progress(), self.final_distance, "done")

    def _progress(self) -> float:
        if self.follower is None:
            return 1.0
        end = self.follower.duration
        return min(1.0, self.follower.s / end) if end > 0 else 1.0

    def tick(self, T_base_fork, T_base_mouth, dt: float, *, mouth_lost_for: float, watchdog_fault: bool | str,
             watchdog_age: float, force: float, force_age: float, cancel: bool = False,
             mouth_jump: float = 0.0) -> Tick:
        """The command for this tick (see the module docstring for the checks, in this order):
        T_base_mouth is the latest detected mouth, ``mouth_lost_for`` [s] the time since it came
        (0 while it comes; inf when the tracker said "not detected"), ``mouth_jump`` [m] the
        largest step of the mouth between two messages since the last tick, ages [s] since the
        last watchdog status and compensated force; ``watchdog_fault`` true, or the FAULT's message
        (which the bite's message then repeats)."""
        lim = self.limits
        if self.outcome is not None:
            return Tick(ZERO.copy(), self.outcome, "", self._progress(), self.final_distance, "done")
        if cancel:
            return self._end(Outcome.CANCELED, "cancelled")
        if watchdog_fault:
            return self._end(Outcome.ABORTED_WATCHDOG, "watchdog FAULT" if watchdog_fault is True
                             else f"watchdog FAULT: {watchdog_fault}")
        if not watchdog_age <= lim.watchdog_timeout:
            return self._end(Outcome.ABORTED_WATCHDOG, f"no watchdog status for {watchdog_age * 1e3:.0f} ms "
                                                       f"(limit {lim.watchdog_timeout * 1e3:.0f} ms)")
        if not (math.isfinite(force) and force <= lim.max_force):
            return self._end(Outcome.ABORTED_FORCE, f"force {force:.2f} N over the limit {lim.max_force:g} N")
        if not force_age <= lim.force_timeout:
            return self._end(Outcome.ABORTED_FORCE, f"no compensated force for {force_age * 1e3:.0f} ms "
                                                    "(moving blind)")
        lost = ""
        if math.isinf(mouth_lost_for):
            lost = "the mouth is not detected"
        elif not mouth_lost_for <= lim.mouth_timeout:
            lost = f"no mouth for {mouth_lost_for:.2f} s (limit {lim.mouth_timeout:g} s)"
        elif not mouth_jump <= lim.max_mouth_jump:
            lost = (f"the mouth jumped {mouth_jump * 1e3:.0f} mm between two messages (limit "
                    f"{lim.max_mouth_jump * 1e3:.0f} mm): not tracked")
        jumped = bool(lost) and not math.isinf(mouth_lost_for) and mouth_lost_for <= lim.mouth_timeout
        leaving = self.base_frame or not self.to_mouth or self.phase == "retract"
        if lost and self.phase != "hold" and not leaving and (jumped or self.mouth_watched):
            return self._end(Outcome.MOUTH_LOST, lost)
        if jumped and leaving and self._frozen is None and self._trusted is not None:
            self._frozen = self._trusted  # on the way out: go on relative to the last mouth trusted
        if self._frozen is not None:
            T_base_mouth = self._frozen
        elif not lost:
            self._trusted = np.asarray(T_base_mouth, dtype=float).copy()
        phase = self.phase
        out = self._advance(T_base_fork, T_base_mouth, dt, bool(lost))
        if phase == "follow" and self.to_mouth and out.distance_to_goal <= lim.blind_distance:
            self.approach = True
        if out.outcome is not None or out.phase == "hold":
            return out
        return self._watch_progress(out, phase, dt, force, T_base_fork, T_base_mouth)

    def _watch_progress(self, out: Tick, phase: str, dt: float, force: float, T_base_fork, T_base_mouth) -> Tick:
        """STALLED after ``stall_timeout`` without progress: the reference along the path moving on,
        or the fork ``STALL_DISTANCE`` nearer the goal than it has been in this phase.  At the end of
        a path to the mouth, held back in contact for ``settle_time`` without progress: arrived."""
        s = self.follower.s if phase == "follow" else 0.0
        last_s, nearest, idle = self._stall
        if out.phase != phase:  # a new phase (the retreat after the path): its own distances
            last_s, nearest = -1.0, math.inf
        if s > last_s or out.distance_to_goal < nearest - STALL_DISTANCE:
            self._stall = (s, min(nearest, out.distance_to_goal), 0.0)
            return out
        idle += dt
        self._stall = (s, nearest, idle)
        lim = self.limits
        if (out.phase == "follow" and self.to_mouth and (self.approach or self.follower.s >= self.follower.duration)
                and force >= lim.contact_force and idle >= lim.contact_time):
            # (the reference may stand a follow radius ahead, short of the path's end: the fork held back
            # over 1 cm short; the hold then keeps the fork where it arrived, not pushing on to the goal)
            how = (f"held back {out.distance_to_goal * 1e3:.0f} mm short of the goal in contact ({force:.2f} N): "
                   "at the lips")
            self.follower = TrajectoryFollower((invert_transform(T_base_mouth) @ T_base_fork)[None], self.params)
            self.held_short = True
            return self._arrive(out.distance_to_goal, T_base_fork, T_base_mouth, dt, how)
        if idle < lim.stall_timeout:
            return out
        what = "following the path" if out.phase == "follow" else "backing out"
        return self._end(Outcome.STALLED, f"no progress for {idle:.1f} s {what} (limit {lim.stall_timeout:g} s): "
                                          f"{out.distance_to_goal * 1e3:.0f} mm from the goal, the arm held back "
                                          "or not following", out.distance_to_goal)

    def _advance(self, T_base_fork, T_base_mouth, dt: float, lost: bool) -> Tick:
        if self.phase == "follow":
            cmd = self.follower.step(T_base_fork, T_base_mouth, dt)
            if not cmd.done:
                return Tick(cmd.twist, None, "", cmd.progress, cmd.distance_to_goal, "follow")
            return self._arrive(cmd.distance_to_goal, T_base_fork, T_base_mouth, dt,
                                f"at the goal ({cmd.distance_to_goal * 1e3:.1f} mm)")
        if self.phase == "hold":
            return self._hold(T_base_fork, T_base_mouth, dt, still=lost)
        return self._retract(T_base_fork, T_base_mouth, dt)

    def _arrive(self, distance: float, T_base_fork, T_base_mouth, dt: float, how: str) -> Tick:
        """The end of the path (``how``: in words): the hold, the retreat or the end."""
        self.final_distance, self.arrival = distance, how
        if self.hold_duration > 0:
            self.phase = "hold"
            return Tick(ZERO.copy(), None, "", 1.0, distance, "hold")
        if self.retract_distance <= 0:
            return self._end(Outcome.SUCCEEDED, how)
        self.phase = "retract"
        return self._retract(T_base_fork, T_base_mouth, dt)

    def _hold(self, T_base_fork, T_base_mouth, dt: float, still: bool) -> Tick:
        """At the goal: the last waypoint kept relative to the mouth (still in base when it is not tracked)."""
        self._held += dt
        if self._held >= self.hold_duration:
            done = f"{self.arrival}, held {self.hold_duration:g} s"
            if self.retract_distance <= 0:
                return self._end(Outcome.SUCCEEDED, done)
            self.phase = "retract"
            return self._retract(T_base_fork, T_base_mouth, dt)
        if still:
            return Tick(ZERO.copy(), None, "", 1.0, self.final_distance, "hold")
        cmd = self.follower.step(T_base_fork, T_base_mouth, dt)  # the reference is at the end: a correction only
        if not self.held_short:  # (held short: the distance to the plan's goal stays the one it arrived at)
            self.final_distance = cmd.distance_to_goal
        return Tick(cmd.twist, None, "", 1.0, cmd.distance_to_goal, "hold")

    def _retract(self, T_base_fork, T_base_mouth, dt: float) -> Tick:
        t_mouth_fork = invert_transform(T_base_mouth) @ np.asarray(T_base_fork, dtype=float)
        if self._retract_from is None:
            self._retract_from = t_mouth_fork.copy()
        goal = self._retract_from.copy()
        goal[2, 3] += self.retract_distance  # straight out along the mouth axis, orientation kept
        err = T_base_mouth[:3, :3] @ (goal[:3, 3] - t_mouth_fork[:3, 3])
        gap = float(np.linalg.norm(err))
        if gap <= self.params.goal_tolerance:
            return self._end(Outcome.SUCCEEDED, f"{self.arrival}, then backed out {self.retract_distance * 1e3:.0f} mm"
                             if self.arrival else f"backed out {self.retract_distance * 1e3:.0f} mm")
        v = self.params.kp_linear * err + T_base_mouth[:3, 2] * self.limits.retract_speed * min(1.0, gap / 0.01)
        speed = float(np.linalg.norm(v))
        cap = min(self.limits.retract_speed, self.params.max_linear_speed * 2, gap / dt)
        if speed > cap:
            v *= cap / speed
        r_err = goal[:3, :3] @ t_mouth_fork[:3, :3].T
        w = T_base_mouth[:3, :3] @ (self.params.kp_angular * 0.5 * np.array(
            [r_err[2, 1] - r_err[1, 2], r_err[0, 2] - r_err[2, 0], r_err[1, 0] - r_err[0, 1]]))
        return Tick(np.concatenate([v, w]), None, "", 1.0, gap, "retract")
