"""The multi-bite feeding loop (node-free): the paper's closed loop of Appendix C ("the robot
re-perceives the food after every bite and plans the next one", Sec. IV-D multi-bite
re-planning) as a sequence of stages over the parts of the graph.

:class:`FeedingLoop` runs one Feed goal: calibrate the F/T sensor (once), perceive the food, read
the mouth, plan, execute the transfer, wait for the bite (the pull on the fork, or the person's
bite event), back out along the executed path reversed, re-perceive, and repeat until the food is
gone (no food detected, or less than ``min_volume``) or ``max_bites``.  A goal starts by clearing
the watchdog's latched faults (/watchdog/reset: refused while a cause remains, which ends the
goal); a goal after one that ended with the fork at the person (stopped during the transfer) then
backs out along that goal's path before anything else moves.  Every call into the graph goes
through :class:`Parts` (the node implements it with its service and action clients); a part that
fails raises :class:`PartFailed` with its own status and message, which end the goal ABORTED as
``"<stage>: <status>: <message>"``.  Cancel: the node stops the arm at once (it cancels the running
/execute_bite goal); the loop then backs out if the fork was at the person.

Helpers: :func:`back_out_path` (the way out: the fork now, then the plan's waypoints reversed,
expressed for the mouth the plan was made for) and :class:`ForceMonitor` (peak and mean contact
force, and the bite's pull along the mouth axis, from compensated wrenches in base).
Units: m, s, N, m^3; poses 4x4 homogeneous in base.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum, StrEnum
from typing import Protocol

import numpy as np
from bite_transfer_core.transforms import invert_transform

MAX_BITES = 50  # a Feed goal's max_bites bound
PLAN_SEED_STRIDE = 1000  # try k of a bite's plan uses seed + index + k * this (apart from the other bites' seeds)


class FeedStatus(IntEnum):
    """Equal to bite_transfer_msgs/action/Feed Result constants."""

    SUCCEEDED = 0
    ABORTED = 1
    CANCELED = 2
    INVALID = 3

    def __str__(self) -> str:
        return self.name


class Stage(StrEnum):
    """The stage names of the Feed feedback."""

    START = "start"
    CALIBRATE = "calibrate"
    PERCEIVE = "perceive"
    MOUTH = "mouth"
    PLAN = "plan"
    EXECUTE = "execute"
    BITE = "bite"
    BACK_OUT = "back_out"
    DONE = "done"

    def __str__(self) -> str:
        return self.value


class BiteOutcome(IntEnum):
    """Equal to bite_transfer_msgs/msg/BiteRecord constants."""

    BITTEN = 0
    NO_BITE = 1


class PartFailed(Exception):
    """A part of the graph answered with a failure: its status name and message."""

    def __init__(self, status: str, message: str):
        super().__init__(f"{status}: {message}")
        self.status = status


class Canceled(Exception):
    """The goal was canceled while a part ran."""


@dataclass(frozen=True)
class FeedConfig:
    """The loop's settings (the node's parameters; units in the comments)."""

    max_bites: int = 5                  # bites of a goal that asks for 0
    method: str = "ce"                  # the planner method of a goal that gives none
    seed: int = 0                       # the planner seed of bite i is seed + i
    min_volume: float = 1e-6            # [m^3] less food than this is "gone"
    calibrate: str = "once"             # "once" (the node's first goal), "every_goal", "never"
    bite_timeout: float = 10.0          # [s] no bite this long at the person: NO_BITE, back out all the same
    after_bite: float = 0.5             # [s] the fork stays this long after the bite (the person lets go)
    plan_attempts: int = 2              # a PLANNING_FAILED is tried again with another seed, this many tries in all


@dataclass
class BiteLog:
    """One bite attempted (bite_transfer_msgs/msg/BiteRecord without the message types)."""

    index: int
    volume_before: float
    outcome: BiteOutcome = BiteOutcome.NO_BITE
    volume_after: float = float("nan")
    plan: object = None                 # the planner's BitePlan, as the parts return it
    food: object = None                 # the food message the planner got
    mouth: object = None                # the mouth message the planner got
    planning_time: float = 0.0          # [s]
    peak_force: float = 0.0             # [N]
    mean_force: float = 0.0             # [N]
    contact_time: float = 0.0           # [s]
    durations: dict = field(default_factory=dict)  # stage value -> [s]
    bite_mouth: object = None           # the mouth frame at the bite in fork_tip (the parts' message), or None


@dataclass
class FeedResult:
    status: FeedStatus
    message: str
    stage: Stage
    bites: int = 0
    initial_volume: float = 0.0
    remaining_volume: float = 0.0
    records: list = field(default_factory=list)


@dataclass(frozen=True)
class Food:
    """What perception returned: its message (to hand to the planner) and its volume [m^3]."""

    msg: object
    volume: float


class Parts(Protocol):
    """The graph as the loop uses it; each call raises PartFailed (or Canceled) on failure."""

    def reset_watchdog(self) -> None: ...  # clear latched faults whose cause is gone (refused otherwise)

    def calibrate(self) -> str: ...

    def perceive(self, bite_mouth=None) -> Food | None: ...  # None: no food detected; bite_mouth: bite_mouth()'s

    def bite_mouth(self, mouth) -> object | None: ...  # the mouth at the bite, in fork_tip (for perceive)

    def mouth(self) -> object: ...  # the latest detected mouth (its message)

    def plan(self, food: Food, mouth, seed: int, method: str,
             weights: tuple[float, float, float] | None = None) -> object: ...  # the BitePlan (weights: ce's)

    def execute(self, plan, mouth) -> None: ...  # the transfer, to the plan's goal

    def wait_bite(self, mouth, timeout: float) -> bool: ...  # True: the person bit

    def back_out(self, plan, mouth) -> None: ...

    def force_monitor(self) -> ForceMonitor: ...  # the monitor fed with the compensated wrenches

    def canceled(self) -> bool: ...


class ForceMonitor:
    """Compensated forces (base) while armed: peak and mean magnitude in contact, contact time,
    and the largest pull along a direction (the bite pulls the food into the mouth, along the
    mouth's -z).  ``add`` is called from the node's thread, the rest from the loop's: the
    arithmetic is on floats, a torn read costs at most one sample."""

    def __init__(self, contact_force: float = 0.25):
        self.contact_force = contact_force  # [N] above this the fork is in contact (the admittance's F_th)
        self.armed = False
        self.reset()

    def reset(self, pull_axis: np.ndarray | None = None) -> None:
        self.peak = 0.0
        self._sum = 0.0
        self._n_contact = 0
        self._last: float | None = None
        self.contact_time = 0.0
        self.latest = 0.0
        self.pull = 0.0
        self.pull_axis = None if pull_axis is None else np.asarray(pull_axis, float) / np.linalg.norm(pull_axis)

    def add(self, t: float, force: Sequence[float]) -> None:
        """One sample: its time [s] and force (3,) [N] in base."""
        fx, fy, fz = (float(x) for x in force)
        if not all(math.isfinite(x) for x in (fx, fy, fz)):
            return
        mag = math.sqrt(fx * fx + fy * fy + fz * fz)
        self.latest = mag
        if not self.armed:
            return
        self.peak = max(self.peak, mag)
        if mag > self.contact_force:
            self._sum += mag
            self._n_contact += 1
            if self._last is not None:
                self.contact_time += min(t - self._last, 0.05)
        self._last = t
        if self.pull_axis is not None:
            a = self.pull_axis
            self.pull = max(self.pull, fx * a[0] + fy * a[1] + fz * a[2])

    @property
    def mean(self) -> float:
        """[N] mean magnitude over the samples in contact (0 without contact)."""
        return self._sum / self._n_contact if self._n_contact else 0.0


def back_out_path(fork_now: np.ndarray, plan_poses: Sequence[np.ndarray], T_mouth_plan: np.ndarray,
                  T_mouth_now: np.ndarray) -> list[np.ndarray]:
    """The way out of the mouth: the fork now, then the plan's waypoints back to its start from the
    near end of the path segment the fork is nearest to, all as fork poses for the mouth the plan was
    made for (the follower re-anchors them to the mouth as it moves).  ``fork_now`` (4, 4) in base at
    the mouth ``T_mouth_now``; the plan's poses and ``T_mouth_plan`` in base.  A fork at the goal (or
    deeper, where the bite's pull moved it) goes back from the waypoint before the goal; one stopped
    part way (a stop during the transfer) goes back from the waypoint behind it, never first toward
    the mouth."""
    if len(plan_poses) < 2:
        raise ValueError("a plan of at least two waypoints is needed to back out along it")
    now_for_plan = T_mouth_plan @ invert_transform(T_mouth_now) @ fork_now
    pts = np.array([np.asarray(p, float)[:3, 3] for p in plan_poses])
    a, b, f = pts[:-1], pts[1:], now_for_plan[:3, 3]
    ab = b - a
    s = np.clip(np.einsum("ij,ij->i", f - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18), 0.0, 1.0)
    nearest = int(np.argmin(np.linalg.norm(a + s[:, None] * ab - f, axis=1)))  # the segment [w_i, w_i+1]
    return [now_for_plan, *[np.asarray(p, float) for p in reversed(plan_poses[:nearest + 1])]]


class FeedingLoop:
    """One Feed goal over ``parts``; ``report(stage, detail, bite_index, remaining)`` is the feedback."""

    def __init__(self, parts: Parts, config: FeedConfig, report: Callable[[Stage, str, int, float], None],
                 calibrated: bool = False, left_at_person: tuple | None = None):
        self.parts = parts
        self.config = config
        self.report = report
        self.calibrated = calibrated  # a calibration succeeded in this node's life
        self.stage = Stage.CALIBRATE
        self.weights: tuple[float, float, float] | None = None  # the goal's ce weights (None: the planner's)
        self.at_person = False  # the fork is at or toward the person (a cancel then backs out)
        self._plan = None
        self._mouth = None
        if left_at_person is not None:  # (plan, mouth) of an earlier goal that ended with the fork there
            self._plan, self._mouth = left_at_person
            self.at_person = True

    def left_at_person(self) -> tuple | None:
        """(plan, mouth) when the goal ended with the fork at or toward the person, not backed out
        (a stop during the transfer, a failed back-out): the next goal backs out along it first."""
        return (self._plan, self._mouth) if self.at_person and self._plan is not None else None

    def _enter(self, stage: Stage, detail: str, index: int, remaining: float) -> float:
        if self.parts.canceled():
            raise Canceled()
        self.stage = stage
        self.report(stage, detail, index, remaining)
        return time.monotonic()

    def run(self, max_bites: int, method: str, weights: tuple[float, float, float] | None = None) -> FeedResult:
        """The goal: ``max_bites`` (0: the config's), ``method`` ("": the config's), ``weights``
        (beta_e, beta_c, gamma_c) of every plan (None: the planner's)."""
        c = self.config
        self.weights = weights
        result = FeedResult(FeedStatus.SUCCEEDED, "", Stage.CALIBRATE)
        try:
            self._run(result, max_bites or c.max_bites, method or c.method)
        except Canceled:
            text = f"canceled during {self.stage}"
            result.status, result.message = FeedStatus.CANCELED, text + self._cancel_back_out(result)
        except PartFailed as exc:
            result.status, result.message = FeedStatus.ABORTED, f"{self.stage}: {exc}"
        result.stage = self.stage
        return result

    def _run(self, result: FeedResult, max_bites: int, method: str) -> None:
        c = self.config
        self._enter(Stage.START, "the watchdog's latched faults cleared (refused while a cause remains)", 0, 0.0)
        self.parts.reset_watchdog()
        if self.at_person:  # an earlier goal stopped with the fork at the person: out first, before anything moves
            self._enter(Stage.BACK_OUT, "the last goal left the fork at the person: out along its path first", 0, 0.0)
            self.parts.back_out(self._plan, self._mouth)
            self.at_person = False
        if c.calibrate == "every_goal" or (c.calibrate == "once" and not self.calibrated):
            self._enter(Stage.CALIBRATE, "the F/T sensor's gravity and bias", 0, 0.0)
            detail = self.parts.calibrate()
            self.calibrated = True
            self.report(Stage.CALIBRATE, detail, 0, 0.0)
        t = self._enter(Stage.PERCEIVE, "the food on the fork", 0, 0.0)
        food = self.parts.perceive()
        if food is None:
            raise PartFailed("NO_FOOD_DETECTED", "no food on the fork at the start")
        perceive_time = time.monotonic() - t
        result.initial_volume = result.remaining_volume = food.volume
        for index in range(1, max_bites + 1):
            if food.volume < c.min_volume:
                break
            log = BiteLog(index, food.volume)
            log.durations[Stage.PERCEIVE.value] = perceive_time
            result.records.append(log)
            self._bite(log, food, method)
            result.bites += log.outcome == BiteOutcome.BITTEN
            t = self._enter(Stage.PERCEIVE, "the food left on the fork", index, result.remaining_volume)
            food = self.parts.perceive(log.bite_mouth)  # (the face plane at the bite: the likely cut)
            perceive_time = time.monotonic() - t
            log.volume_after = food.volume if food is not None else 0.0
            result.remaining_volume = log.volume_after
            if food is None:
                break
        gone = result.remaining_volume < c.min_volume
        self._enter(Stage.DONE, "", result.bites, result.remaining_volume)
        result.message = (f"{result.bites} bite(s); " + ("the food is gone" if gone else
                          f"{result.remaining_volume * 1e6:.2f} cm^3 left after max_bites = {max_bites}"))

    def _bite(self, log: BiteLog, food: Food, method: str) -> None:
        c, parts = self.config, self.parts
        t = self._enter(Stage.MOUTH, "a detected mouth", log.index, food.volume)
        mouth = parts.mouth()
        log.food, log.mouth = food.msg, mouth
        t_plan = time.monotonic()
        for attempt in range(c.plan_attempts):
            # (h-BiRRT is randomised: a failed search is tried again with another seed, the next
            # bite's seeds untouched; any other failure of the planner ends the goal at once)
            seed = c.seed + log.index + PLAN_SEED_STRIDE * attempt
            again = f", try {attempt + 1} of {c.plan_attempts}" if attempt else ""
            self._enter(Stage.PLAN, f"method {method}, seed {seed}{again}", log.index, food.volume)
            try:
                plan = parts.plan(food, mouth, seed, method, self.weights)
                break
            except PartFailed as exc:
                if exc.status != "PLANNING_FAILED" or attempt + 1 == c.plan_attempts:
                    raise
        log.planning_time = time.monotonic() - t_plan
        log.plan = plan
        log.durations[Stage.PLAN.value] = time.monotonic() - t
        monitor = parts.force_monitor()
        monitor.reset(pull_axis=-mouth_axis(mouth))
        monitor.armed = True
        try:
            t = self._enter(Stage.EXECUTE, f"{len(plan.fork_poses)} waypoints", log.index, food.volume)
            parts.mouth()  # the mouth tracked again before the fork moves (planning may have starved the camera)
            self._plan, self._mouth, self.at_person = plan, mouth, True
            parts.execute(plan, mouth)
            log.durations[Stage.EXECUTE.value] = time.monotonic() - t
            t = self._enter(Stage.BITE, "waiting for the bite", log.index, food.volume)
            bitten = parts.wait_bite(mouth, c.bite_timeout)
            log.outcome = BiteOutcome.BITTEN if bitten else BiteOutcome.NO_BITE
            if bitten:
                log.bite_mouth = parts.bite_mouth(mouth)
                time.sleep(c.after_bite)
            log.durations[Stage.BITE.value] = time.monotonic() - t
            t = self._enter(Stage.BACK_OUT, "along the path reversed", log.index, food.volume)
            parts.back_out(plan, mouth)
            self.at_person = False
            log.durations[Stage.BACK_OUT.value] = time.monotonic() - t
        finally:
            monitor.armed = False
            log.peak_force, log.mean_force, log.contact_time = monitor.peak, monitor.mean, monitor.contact_time

    def _cancel_back_out(self, result: FeedResult) -> str:
        """After a cancel (the arm stopped by the node): back out if the fork was at the person;
        what to add to the result's message."""
        if not self.at_person or self._plan is None:
            return ""
        self.stage = Stage.BACK_OUT
        self.report(Stage.BACK_OUT, "canceled: backing out", len(result.records), result.remaining_volume)
        try:
            self.parts.back_out(self._plan, self._mouth)
            self.at_person = False
            return "; backed out"
        except (PartFailed, Canceled) as exc:
            return f"; the back-out failed: {exc}"


def mouth_axis(mouth) -> np.ndarray:
    """The mouth's +z (out of the mouth) in base, from a MouthState-like message."""
    o = mouth.pose.orientation
    x, y, z, w = o.x, o.y, o.z, o.w
    return np.array([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)])
