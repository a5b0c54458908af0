"""bite_execution.py: the plan checks, the stop conditions and the retreat, on a perfect
velocity-controlled fork (kinematic.integrate_twist)."""

import math

import numpy as np
import pytest
from bite_transfer_control import trajectory_follower_params as tp
from bite_transfer_control.bite_execution import BiteExecution, ExecutionLimits, Outcome, check_plan
from bite_transfer_control.follower import FollowerParams
from bite_transfer_control.kinematic import integrate_twist
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.parameters import defaults
from bite_transfer_core.transforms import invert_transform

DT = 0.002
M = DEFAULT_T_BASE_MOUTH


def straight_plan(start=0.06, end=-0.01, n=8) -> np.ndarray:
    """fork_tip poses (n, 4, 4) in base: along the mouth axis into the mouth, tines along -z_mouth."""
    t = np.eye(4)
    t[:3, :3] = M[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # fork +z = mouth -z
    out = []
    for d in np.linspace(start, end, n):
        p = t.copy()
        p[:3, 3] = M[:3, 3] + M[:3, 2] * d
        out.append(p)
    return np.array(out)


def run(execution, fork, steps=20000, mouth_at=None, **inputs):
    """Tick ``execution`` with the fork integrating its twists; ``mouth_at(k)``: the mouth at tick k
    (default M, still); ``inputs``: tick() keywords, values or functions of k."""
    base = {"mouth_lost_for": 0.0, "watchdog_fault": False, "watchdog_age": 0.005, "force": 0.1,
            "force_age": 0.002}
    ticks = []
    for k in range(steps):
        kw = {**base, **{name: (v(k) if callable(v) else v) for name, v in inputs.items()}}
        tick = execution.tick(fork, M if mouth_at is None else mouth_at(k), DT, **kw)
        ticks.append(tick)
        if tick.outcome is not None:
            break
        fork = integrate_twist(fork, tick.twist, DT)
    return fork, ticks


def test_the_schema_builds_the_library_defaults():
    follower, limits = tp.build(defaults(tp.SCHEMA))
    assert follower == FollowerParams() and limits == ExecutionLimits()


def test_a_plan_is_followed_to_its_goal_then_backed_out():
    plan = straight_plan()
    t_mouth_fork = check_plan(plan, M, plan[0], ExecutionLimits())
    execution = BiteExecution(t_mouth_fork, FollowerParams(), ExecutionLimits(), retract_distance=0.05)
    fork, ticks = run(execution, plan[0].copy())
    assert ticks[-1].outcome == Outcome.SUCCEEDED
    assert execution.final_distance < 0.002
    retract = [t for t in ticks if t.phase == "retract"]
    assert retract and max(np.linalg.norm(t.twist[:3]) for t in retract) <= 0.05 + 1e-9
    out = (invert_transform(M) @ fork)[:3, 3]
    assert out[2] == pytest.approx(-0.01 + 0.05, abs=0.003)  # backed out along the mouth axis
    assert max(np.linalg.norm(t.twist[:3]) for t in ticks) <= 0.05 + 1e-9
    assert ticks[-1].twist.tolist() == [0.0] * 6


@pytest.mark.parametrize("inputs, outcome", [
    ({"cancel": lambda k: k > 100}, Outcome.CANCELED),
    ({"watchdog_fault": lambda k: k > 100}, Outcome.ABORTED_WATCHDOG),
    ({"watchdog_age": lambda k: 0.005 if k <= 100 else 0.09}, Outcome.ABORTED_WATCHDOG),
    ({"force": lambda k: 0.1 if k <= 100 else 3.5}, Outcome.ABORTED_FORCE),
    ({"force": lambda k: 0.1 if k <= 100 else math.nan}, Outcome.ABORTED_FORCE),
    ({"force_age": lambda k: 0.002 if k <= 100 else 0.4}, Outcome.ABORTED_FORCE),
    ({"mouth_lost_for": lambda k: 0.0 if k <= 100 else 0.4}, Outcome.MOUTH_LOST),
    ({"mouth_lost_for": lambda k: 0.0 if k <= 100 else math.inf}, Outcome.MOUTH_LOST),
    ({"mouth_jump": lambda k: 0.0 if k <= 100 else 0.05}, Outcome.MOUTH_LOST),
])
def test_each_cause_stops_the_arm_on_that_tick(inputs, outcome):
    plan = straight_plan()
    execution = BiteExecution(check_plan(plan, M, plan[0], ExecutionLimits()), FollowerParams(), ExecutionLimits())
    _, ticks = run(execution, plan[0].copy(), **inputs)
    assert len(ticks) == 102  # ticks 0-100 move, tick 101 stops
    assert ticks[-1].outcome == outcome and ticks[-1].twist.tolist() == [0.0] * 6
    assert np.linalg.norm(ticks[-2].twist[:3]) > 0.01
    later = execution.tick(plan[0], M, DT, mouth_lost_for=0.0, watchdog_fault=False, watchdog_age=0.0, force=0.0,
                           force_age=0.0)
    assert later.outcome == outcome and not np.any(later.twist)  # it stays stopped


def test_a_watchdog_fault_names_its_cause():
    plan = straight_plan()
    execution = BiteExecution(check_plan(plan, M, plan[0], ExecutionLimits()), FollowerParams(), ExecutionLimits())
    cause = "FT_STALE: last F/T reading 0.210 s old (limit 0.2 s)"
    _, ticks = run(execution, plan[0].copy(), watchdog_fault=lambda k: cause if k > 10 else False)
    assert ticks[-1].outcome == Outcome.ABORTED_WATCHDOG and ticks[-1].message == f"watchdog FAULT: {cause}"


@pytest.mark.parametrize("change, words", [
    (lambda p: p[:0], "no waypoints"),
    (lambda p: np.where(np.arange(16).reshape(4, 4) == 3, np.nan, p), "plan.fork_poses"),
])
def test_bad_plans_are_refused(change, words):
    with pytest.raises(ValueError, match=words):
        check_plan(change(straight_plan()), M, straight_plan()[0], ExecutionLimits())


def test_a_start_far_from_the_fork_is_refused():
    plan = straight_plan()
    away = plan[0].copy()
    away[2, 3] += 0.05
    with pytest.raises(ValueError, match="50 mm"):
        check_plan(plan, M, away, ExecutionLimits())


def test_retract_only():
    plan = straight_plan()
    execution = BiteExecution(np.zeros((0, 4, 4)), FollowerParams(), ExecutionLimits(), retract_distance=0.03)
    fork, ticks = run(execution, plan[-1].copy())
    assert ticks[-1].outcome == Outcome.SUCCEEDED
    assert (invert_transform(M) @ fork)[2, 3] == pytest.approx(-0.01 + 0.03, abs=0.003)


def test_a_path_fixed_in_base_turns_the_fork_in_place():
    """base_frame: a perception view (the fork turned 60 deg about its own axis at the same tips),
    followed with T_base_mouth = identity; a retract is refused (no mouth axis)."""
    from bite_transfer_core.transforms import axis_angle_to_matrix

    start = straight_plan()[0]
    end = start.copy()
    end[:3, :3] = start[:3, :3] @ axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), math.radians(60.0))
    plan = np.array([start, end])
    execution = BiteExecution(check_plan(plan, np.eye(4), start, ExecutionLimits()), FollowerParams(),
                              ExecutionLimits(), base_frame=True)
    fork = start.copy()
    for _ in range(20000):
        tick = execution.tick(fork, np.eye(4), DT, mouth_lost_for=0.0, watchdog_fault=False, watchdog_age=0.005,
                              force=0.1, force_age=0.002)
        if tick.outcome is not None:
            break
        fork = integrate_twist(fork, tick.twist, DT)
    assert tick.outcome == Outcome.SUCCEEDED
    assert np.linalg.norm(fork[:3, 3] - start[:3, 3]) < 0.003
    assert np.degrees(np.arccos(np.clip((np.trace(end[:3, :3].T @ fork[:3, :3]) - 1) / 2, -1, 1))) < 2.0
    with pytest.raises(ValueError, match="retract_distance: must be 0"):
        BiteExecution(check_plan(plan, np.eye(4), start, ExecutionLimits()), FollowerParams(), ExecutionLimits(),
                      retract_distance=0.02, base_frame=True)


def _moved(dy: float) -> np.ndarray:
    t = M.copy()
    t[:3, 3] += np.array([0.0, dy, 0.0])
    return t


def test_the_hold_at_the_goal_follows_the_head_and_ends_when_it_runs_out():
    """hold_duration: at the goal the fork stays there relative to the mouth (the head moves 1 cm
    while the person bites: the fork goes with it); a lost mouth holds it still in base instead of
    ending the bite; the hold ends SUCCEEDED when it runs out."""
    plan = straight_plan()
    execution = BiteExecution(check_plan(plan, M, plan[0], ExecutionLimits()), FollowerParams(), ExecutionLimits(),
                              hold_duration=3.0)
    state = {"hold_k": None}

    def mouth_at(k):  # still until the hold; then 1 cm along base y over 0.5 s
        if state["hold_k"] is None and execution.phase == "hold":
            state["hold_k"] = k
        if state["hold_k"] is None:
            return M
        return _moved(0.01 * min(1.0, (k - state["hold_k"]) * DT / 0.5))

    def lost(k):  # the food hides the mouth for 0.5 s, 1.5 s into the hold
        h = state["hold_k"]
        return math.inf if h is not None and 1.5 <= (k - h) * DT < 2.0 else 0.0

    fork, ticks = run(execution, plan[0].copy(), mouth_at=mouth_at, mouth_lost_for=lost)
    assert ticks[-1].outcome == Outcome.SUCCEEDED and "held 3 s" in ticks[-1].message, ticks[-1].message
    held = [t for t in ticks if t.phase == "hold"]
    assert len(held) * DT == pytest.approx(3.0, abs=0.01)
    h = state["hold_k"]
    # the hold ran out with the fork at the goal of the moved mouth (within 2 mm)
    goal_now = _moved(0.01) @ invert_transform(M) @ plan[-1]
    assert execution.final_distance < 0.002
    assert np.linalg.norm(fork[:3, 3] - goal_now[:3, 3]) < 0.002
    lost_ticks = ticks[h + int(1.5 / DT) + 1:h + int(2.0 / DT) - 1]
    assert lost_ticks and all(t.twist.tolist() == [0.0] * 6 and t.outcome is None for t in lost_ticks)


@pytest.mark.parametrize("inputs, outcome", [
    ({"cancel": lambda k: k > 3000}, Outcome.CANCELED),
    ({"force": lambda k: 0.1 if k <= 3000 else 3.5}, Outcome.ABORTED_FORCE),
    ({"watchdog_fault": lambda k: k > 3000}, Outcome.ABORTED_WATCHDOG),
])
def test_the_hold_ends_on_a_cancel_or_a_fault(inputs, outcome):
    plan = straight_plan()
    execution = BiteExecution(check_plan(plan, M, plan[0], ExecutionLimits()), FollowerParams(), ExecutionLimits(),
                              hold_duration=30.0)
    _, ticks = run(execution, plan[0].copy(), **inputs)
    assert ticks[-1].outcome == outcome and ticks[-1].twist.tolist() == [0.0] * 6
    assert ticks[-2].phase == "hold"  # (the plan takes < 3000 ticks: it ended in the hold)


def test_a_bad_hold_is_refused():
    plan = straight_plan()
    t_mf = check_plan(plan, M, plan[0], ExecutionLimits())
    for bad in (-1.0, math.nan, 61.0):
        with pytest.raises(ValueError, match="hold_duration"):
            BiteExecution(t_mf, FollowerParams(), ExecutionLimits(), hold_duration=bad)
    with pytest.raises(ValueError, match="hold_duration"):
        BiteExecution(t_mf, FollowerParams(), ExecutionLimits(), base_frame=True, hold_duration=1.0)


def _executed(**kw):
    plan = straight_plan()
    return plan, BiteExecution(check_plan(plan, M, plan[0], ExecutionLimits()), FollowerParams(), ExecutionLimits(),
                               **kw)


def _distance_to_goal(plan, fork) -> float:
    return float(np.linalg.norm(fork[:3, 3] - plan[-1][:3, 3]))


def test_in_the_final_approach_a_lost_mouth_does_not_end_the_bite():
    """Within blind_distance (3 cm) of the goal on a path to the mouth, the food hides the mouth:
    "not detected" and silence let the fork go on to the goal relative to the last mouth seen;
    the watchdog is told the mouth is not required (mouth_watched false)."""
    plan, execution = _executed()
    assert execution.to_mouth and execution.mouth_watched
    watched, lost_at = [], []

    def lost(k):
        watched.append(execution.mouth_watched)
        if execution.approach and not lost_at:
            lost_at.append(k)
        return math.inf if lost_at else 0.0
    fork, ticks = run(execution, plan[0].copy(), mouth_lost_for=lost)
    assert ticks[-1].outcome == Outcome.SUCCEEDED, ticks[-1].message
    assert _distance_to_goal(plan, fork) < 0.003
    assert lost_at and watched[lost_at[0]] is False and watched[0] is True
    assert execution.mouth_watched is False  # done


def test_before_the_final_approach_a_lost_mouth_ends_the_bite():
    plan, execution = _executed()
    lost = lambda k: math.inf if execution.follower.s > 0.2 else 0.0  # noqa: E731  (1 cm along: 6 cm from the goal)
    fork, ticks = run(execution, plan[0].copy(), mouth_lost_for=lost)
    assert ticks[-1].outcome == Outcome.MOUTH_LOST and "not detected" in ticks[-1].message
    assert _distance_to_goal(plan, fork) > 0.05 and not execution.approach


def test_in_the_final_approach_a_mouth_jump_still_ends_the_bite():
    plan, execution = _executed()
    _, ticks = run(execution, plan[0].copy(), mouth_jump=lambda k: 0.05 if execution.approach else 0.0)
    assert ticks[-1].outcome == Outcome.MOUTH_LOST and "jumped" in ticks[-1].message


def test_on_the_way_out_neither_a_lost_mouth_nor_a_jump_ends_it():
    """A path away from the mouth (the back-out) starts with the food in the mouth, hiding it: the
    fork goes on out relative to the last mouth seen; the watchdog is not asked to watch it.  After a
    jump (the estimate 3 cm off from then on) it goes on relative to the last mouth trusted."""
    plan = straight_plan()[::-1].copy()   # out of the mouth
    execution = BiteExecution(check_plan(plan, M, plan[0], ExecutionLimits()), FollowerParams(), ExecutionLimits())
    assert not execution.to_mouth and not execution.mouth_watched
    fork, ticks = run(execution, plan[0].copy(), mouth_lost_for=lambda k: math.inf if k > 10 else 0.0)
    assert ticks[-1].outcome == Outcome.SUCCEEDED and _distance_to_goal(plan, fork) < 0.003
    execution = BiteExecution(check_plan(plan, M, plan[0], ExecutionLimits()), FollowerParams(), ExecutionLimits())
    jumped = M.copy()
    jumped[:3, 3] += [0.0, 0.03, 0.0]
    fork, ticks = run(execution, plan[0].copy(), mouth_jump=lambda k: 0.03 if k == 11 else 0.0,
                      mouth_at=lambda k: M if k <= 10 else jumped)
    assert ticks[-1].outcome == Outcome.SUCCEEDED and _distance_to_goal(plan, fork) < 0.003


def test_a_jump_on_the_way_in_ends_it():
    plan, execution = _executed()
    _, ticks = run(execution, plan[0].copy(), mouth_jump=lambda k: 0.05 if k > 10 else 0.0)
    assert ticks[-1].outcome == Outcome.MOUTH_LOST and "jumped" in ticks[-1].message


def _held_back(fork, twist, stop_depth):
    """A fork that cannot pass ``stop_depth`` [m] along the mouth axis (the lips)."""
    moved = integrate_twist(fork, twist, DT)
    z = (invert_transform(M) @ moved)[2, 3]
    if z < stop_depth:
        moved[:3, 3] += M[:3, 2] * (stop_depth - z)
    return moved


def _run_held(execution, fork, force, steps=12000, stop_depth=0.0, hold_steps=0):
    """Tick until the goal ends or (after ``hold_steps`` more) holds; the fork held at ``stop_depth``."""
    ticks = []
    for _ in range(steps):
        tick = execution.tick(fork, M, DT, mouth_lost_for=0.0, watchdog_fault=False, watchdog_age=0.005,
                              force=force, force_age=0.002)
        ticks.append(tick)
        if tick.outcome is not None or (tick.phase == "hold" and hold_steps <= 0):
            break
        hold_steps -= tick.phase == "hold"
        fork = _held_back(fork, tick.twist, stop_depth)   # the goal is at z = -0.01
    return ticks, fork


@pytest.mark.parametrize("stop_depth, short", [(0.0, 10), (0.008, 18)])
def test_a_fork_held_back_at_the_lips_in_contact_arrives(stop_depth, short):
    """10 mm short: the reference at the path's end; 18 mm: it waits a follow radius ahead. Either
    way, in the final approach and in contact, the fork has arrived, and the hold keeps it there."""
    plan, execution = _executed(hold_duration=5.0)
    ticks, fork = _run_held(execution, plan[0].copy(), force=0.6, stop_depth=stop_depth, hold_steps=500)
    assert ticks[-1].phase == "hold" and ticks[-1].outcome is None
    assert f"held back {short} mm short" in execution.arrival and "at the lips" in execution.arrival
    assert execution.final_distance == pytest.approx(short * 1e-3, abs=0.001)
    hold = [t for t in ticks if t.phase == "hold"]
    assert len(hold) > 400 and max(np.linalg.norm(t.twist[:3]) for t in hold[10:]) < 1e-3  # not pushing on


def test_a_fork_held_back_without_contact_ends_stalled():
    """No force at the fork and no progress: the arm does not follow; STALLED after stall_timeout."""
    plan = straight_plan()
    limits = ExecutionLimits(stall_timeout=2.0)
    execution = BiteExecution(check_plan(plan, M, plan[0], limits), FollowerParams(), limits, hold_duration=5.0)
    ticks, _ = _run_held(execution, plan[0].copy(), force=0.05)
    assert ticks[-1].outcome == Outcome.STALLED, ticks[-1].message
    assert "no progress for 2.0 s following the path" in ticks[-1].message
    assert "10 mm from the goal" in ticks[-1].message
    assert ticks[-1].twist.tolist() == [0.0] * 6
    stalled_at = len(ticks) * DT
    assert 1.4 + 2.0 - 0.05 < stalled_at < 1.4 + 2.0 + 0.5   # the path (1.4 s at 5 cm/s), then 2 s without progress


def test_a_fork_that_does_not_move_ends_stalled_while_backing_out():
    limits = ExecutionLimits(stall_timeout=1.0)
    execution = BiteExecution(np.zeros((0, 4, 4)), FollowerParams(), limits, retract_distance=0.05)
    fork = straight_plan()[-1]
    ticks = [execution.tick(fork, M, DT, mouth_lost_for=0.0, watchdog_fault=False, watchdog_age=0.005, force=0.1,
                            force_age=0.002) for _ in range(int(1.2 / DT))]
    ends = [t for t in ticks if t.outcome is not None]
    assert ends and ends[0].outcome == Outcome.STALLED and "backing out" in ends[0].message
    assert [t.outcome is not None for t in ticks].index(True) * DT == pytest.approx(1.0, abs=0.01)
