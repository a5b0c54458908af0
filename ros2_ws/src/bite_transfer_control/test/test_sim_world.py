"""The fake hardware's world and loop without ROS (sim/world.py, sim/loop.py)."""

import math
import time

import numpy as np
import pytest
from bite_transfer_control.sim.config import Faults, Person, Rates, WorldParams
from bite_transfer_control.sim.loop import SimLoop
from bite_transfer_control.sim.world import HEAD_EXTENT, SimWorld, head_pieces
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.geometry.cut import volume_inside
from bite_transfer_core.geometry.foods import make_food
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.transforms import invert_transform

MOUTH = MouthModel(0.055, 0.045, 0.06)
DT = 0.001


def vertical_carrot():
    food = make_food("carrot")
    t = np.eye(4)
    t[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    t[2, 3] = -food.extents[1] / 2 + 0.003
    return food, t


@pytest.fixture
def world():
    food, t = vertical_carrot()
    w = SimWorld(WorldParams(), food, t, Person(DEFAULT_T_BASE_MOUTH, MOUTH))
    yield w
    w.close()


def drive(w, goal, t0=0.0, speed=0.05, steps=6000, gain=20.0):
    """P control of the tip to goal (3,) [m, base]; the sim time at the end and the outputs.
    The gain is high so that the tip does not creep (the person takes a slow creep for still)."""
    t, outs = t0, []
    for _ in range(steps):
        err = goal - w.T_base_fork[:3, 3]
        if np.linalg.norm(err) < 2e-4:
            break
        v = gain * err
        v = v if np.linalg.norm(v) < speed else v / np.linalg.norm(v) * speed
        t += DT
        outs.append(w.step(np.r_[v, 0, 0, 0], DT, t))
    return t, outs


def test_the_twist_is_clamped_to_the_speed_limits(world):
    start = world.T_base_fork[:3, 3].copy()
    for k in range(200):
        world.step([1.0, 0.0, 0.0, 0.0, 0.0, 0.0], DT, (k + 1) * DT)
    assert np.linalg.norm(world.T_base_fork[:3, 3] - start) == pytest.approx(0.25 * 0.2, rel=0.03)


def test_the_head_pieces_leave_the_opening_free():
    pieces = head_pieces(MOUTH, HEAD_EXTENT, 0.14)
    assert len(pieces) == 25
    opening = np.array([[0.0, 0.0, -0.01], [0.02, 0.0, -0.03], [0.0, 0.015, -0.05]])
    face = np.array([[0.0, 0.03, -0.01], [0.05, 0.0, -0.01], [0.0, 0.0, -0.07]])
    from scipy.spatial import Delaunay

    def inside(points):
        return np.any([Delaunay(v).find_simplex(points) >= 0 for v in pieces], axis=0)

    assert not inside(opening).any()
    assert inside(face).all()


def test_the_lips_push_back_harder_the_deeper_the_food(world):
    m = DEFAULT_T_BASE_MOUTH
    t, _ = drive(world, m[:3, 3] + m[:3, 2] * 0.03)
    depths, forces = [], []
    for d in (0.022, 0.018, 0.014):
        t, outs = drive(world, m[:3, 3] + m[:3, 2] * d, t0=t)
        c = [x for x in world.step(None, DT, t + DT).contacts if x.body == "food"]
        assert c and c[0].place == "lips"
        depths.append(c[0].depth)
        forces.append(float(np.linalg.norm(c[0].force)))
    assert np.all(np.diff(depths) > 0.0005) and np.all(np.diff(forces) > 0.2)
    assert forces[-1] == pytest.approx(400.0 * depths[-1])


def test_a_held_bite_takes_the_part_inside_and_lightens_the_fork(world):
    m = DEFAULT_T_BASE_MOUTH
    weight0 = world.arm.payload_mass
    t, _ = drive(world, m[:3, 3] + m[:3, 2] * 0.04)
    t, outs = drive(world, m[:3, 3] - m[:3, 2] * 0.012, t0=t)
    assert not any(o.bite for o in outs)
    inside = volume_inside(world.food, invert_transform(m) @ world.T_base_food)
    volume = world.food.volume
    events = []
    for k in range(int(world.params.bite_dwell / DT) + 300):
        out = world.step(None, DT, t + (k + 1) * DT)
        if out.bite is not None:
            events.append(out.bite)
    assert len(events) == 1
    assert events[0].volume_taken == pytest.approx(inside, rel=1e-6)
    assert world.food.volume == pytest.approx(volume - inside, rel=1e-6)
    assert world.arm.payload_mass == pytest.approx(weight0 - 1000.0 * inside, rel=1e-6)
    world.reset()
    assert world.food.volume == pytest.approx(volume) and world.bites == 0


def test_the_head_moves_and_jerks():
    food, t = vertical_carrot()
    person = Person(DEFAULT_T_BASE_MOUTH, MOUTH, np.array([0.0, 0.02, 0.0]), 2.0)
    assert person.mouth_pose(0.5)[1, 3] == pytest.approx(0.02)
    assert person.mouth_pose(1.5)[1, 3] == pytest.approx(-0.02)
    assert person.mouth_pose(0.0, [0.0, 0.0, 0.03])[2, 3] == pytest.approx(DEFAULT_T_BASE_MOUTH[2, 3] + 0.03)


class Recorder:
    """A Sink that keeps what the loop hands it."""

    def __init__(self):
        self.ft_msgs, self.states, self.bites, self.foods, self.clocks, self.frames = [], [], [], [], [], []
        self.stops = []

    def ft(self, stamp, force, torque):
        self.ft_msgs.append((stamp, np.array(force), time.monotonic()))

    def state(self, stamp, world):
        self.states.append((stamp, world.T_base_fork.copy()))

    def mouth(self, stamp, world, detected=True):
        pass

    def food(self, stamp, world):
        self.foods.append(stamp)

    def bite(self, stamp, event, world):
        self.bites.append(event)

    def clock(self, stamp):
        self.clocks.append(stamp)

    def camera(self, stamp, snapshot):
        self.frames.append(stamp)

    def diagnostics(self, stamp, counters):
        pass

    def stopped(self, stamp, reason):
        self.stops.append((stamp, reason))


def make_loop(rates=None):
    food, t = vertical_carrot()
    sink = Recorder()
    loop = SimLoop(lambda: SimWorld(WorldParams(), food, t, Person(DEFAULT_T_BASE_MOUTH, MOUTH)),
                   rates or Rates(use_sim_time=True, real_time_factor=0.0), sink)
    return loop, sink


def test_the_loop_obeys_fresh_commands_only_and_stops_without_them():
    loop, sink = make_loop(Rates())
    loop.start()
    try:
        time.sleep(0.3)
        assert loop.command([0.02, 0, 0, 0, 0, 0], loop.now, "base") is None
        assert loop.command([math.nan, 0, 0, 0, 0, 0], loop.now, "base") == "not finite"
        assert "from the clock" in loop.command([0.02, 0, 0, 0, 0, 0], loop.now - 1.0, "base")
        assert "not base" in loop.command([0.02, 0, 0, 0, 0, 0], loop.now, "fork_tip")
        time.sleep(0.4)
        c = loop.counters
        assert (c.commands, c.dropped_nan, c.dropped_stale, c.dropped_frame) == (1, 1, 1, 1)
        moved = sink.states[-1][1][0, 3] - sink.states[0][1][0, 3]
        assert moved == pytest.approx(0.02 * 0.1, rel=0.1)  # one command: 0.1 s of motion, then still
        assert len(sink.ft_msgs) == pytest.approx(500 * 0.7, rel=0.1)
        # the one motion ended by the command timeout (0.1 s after it came): one stop event
        assert [r for _, r in sink.stops] == ["command timeout"]
    finally:
        loop.stop()


def test_the_loop_reports_when_the_arm_is_told_to_stop_and_each_command_s_age():
    loop, sink = make_loop(Rates())
    loop.start()
    try:
        time.sleep(0.2)
        for _ in range(20):  # 40 ms of motion, then a zero twist
            assert loop.command([0.02, 0, 0, 0, 0, 0], time.time() - 0.003, "base") is None
            time.sleep(0.002)
        t_zero = time.time()
        loop.command([0.0] * 6, time.time(), "base")
        loop.command([0.0] * 6, time.time(), "base")  # still stopped: no second event
        time.sleep(0.05)
        assert len(sink.stops) == 1 and sink.stops[0][1] == "zero command"
        assert abs(sink.stops[0][0] - t_zero) < 0.01  # the wall time it arrived
        figures = loop.diagnostics()
        assert 2.5 <= figures["cmd_twist age median [ms]"] < 10.0  # stamped 3 ms before it was offered
        assert figures["cmd_twist rate median [Hz]"] > 100
    finally:
        loop.stop()


def test_the_stamps_follow_a_step_of_the_wall_clock(monkeypatch):
    """The wall clock steps 13 s ahead of the monotonic one (a VM paused and resumed did this to a browser test
    run: every stamp was then 13 s old and every command dropped as stale): the stamps follow, once, and a
    command stamped by the stepped clock is obeyed."""
    import bite_transfer_control.sim.loop as loop_module

    loop, sink = make_loop(Rates())
    loop.start()
    try:
        time.sleep(0.3)
        assert abs(sink.ft_msgs[-1][0] - time.time()) < 0.05
        step = 13.0
        monkeypatch.setattr(loop_module.time, "time", lambda real=time.time: real() + step)
        time.sleep(0.3)
        assert loop.counters.clock_steps == 1
        assert abs(sink.ft_msgs[-1][0] - loop_module.time.time()) < 0.05  # on the stepped clock
        assert loop.command([0.02, 0, 0, 0, 0, 0], loop_module.time.time(), "base") is None
        assert loop.counters.dropped_stale == 0
    finally:
        loop.stop()


def test_faster_than_real_time_with_the_clock():
    loop, sink = make_loop()
    loop.start()
    try:
        time.sleep(1.0)
    finally:
        loop.stop()
    assert sink.clocks[-1] > 1.0  # more than a sim second in a wall second
    assert np.all(np.diff(sink.clocks) > 0) and sink.ft_msgs[-1][0] <= sink.clocks[-1] + 1e-9


def test_faults_act_on_the_f_t_stream():
    loop, sink = make_loop(Rates())
    loop.start()
    try:
        time.sleep(0.2)
        loop.set_faults(Faults(ft_freeze=True))
        n = len(sink.ft_msgs)
        time.sleep(0.2)
        frozen = np.array([f for _, f, _ in sink.ft_msgs[n + 1:]])
        assert len(frozen) > 50 and np.ptp(frozen, axis=0).max() == 0.0
        loop.set_faults(Faults(ft_spike=10.0))
        n = len(sink.ft_msgs)
        time.sleep(0.2)
        z = np.array([f[2] for _, f, _ in sink.ft_msgs[n:]])
        assert 5 <= np.sum(z < np.median(z) - 9.0) <= 12  # 20 ms at 500 Hz
        loop.set_faults(Faults(ft_delay=0.1))
        n = len(sink.ft_msgs)
        time.sleep(0.3)
        late = [(w, s) for s, _, w in sink.ft_msgs[n + 60:]]
        lags = [w - (s - loop.origin) for w, s in late]
        assert np.median(np.diff([s for _, s in late])) == pytest.approx(0.002, abs=1e-6)
        assert len(late) > 20 and np.ptp(lags) < 0.05
    finally:
        loop.stop()
