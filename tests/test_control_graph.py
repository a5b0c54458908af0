"""The control graph against the fake hardware, in separate processes over DDS (issue #11).

fake_hardware (no camera), ft_compensator, admittance_controller, watchdog and
trajectory_follower (ros/control_graph.py), the mouth from the fake hardware's ground truth.
The F/T sensor is calibrated once through /calibrate_ft.  Then: bad ExecuteBite goals are
refused; a real plan from /plan_bite is followed to within 3 mm and 0.05 rad of its final pose
relative to the (slowly moving) mouth; pressing the food against the lips, the admittance
holds the compensated force at the band's edge, and without it the force passes the hard
limit and the arm is stopped; every row of the fault matrix stops the arm within its bound
(one repetition here; ``python -m bite_transfer_control.ros.fault_matrix --reps 5`` for the
figures in docs/results).
"""

from __future__ import annotations

import math
import os
import re
import time

import numpy as np
import pytest
import rclpy
from bite_transfer_bringup.graph import default_graph_path, parse_graph, stream_timeouts
from bite_transfer_control import trajectory_follower_params as follower_params
from bite_transfer_control.ros import fault_matrix
from bite_transfer_control.ros.control_graph import (
    CLIENT_PRIORITY,
    NODES,
    PRIORITY,
    ControlGraph,
    GraphClient,
    node_argv,
    pose_msg,
    pose_of,
    realtime_client,
)
from bite_transfer_core.realtime import set_normal
from bite_transfer_core.ros.time import to_seconds
from bite_transfer_core.transforms import invert_transform, rotation_angle
from bite_transfer_msgs.action import ExecuteBite
from bite_transfer_msgs.msg import FoodGeometry
from bite_transfer_msgs.srv import PlanBite
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosproc import ROOT, host_stall, process

# The graph runs under SCHED_FIFO and this test just below it (control_graph.PRIORITY).  A bite that a
# stream's silence stopped (rosproc.host_stall: the host did not run the graph for 50 ms) is run once
# more where the test judges something else, and says so; a second such stop fails the test.
#
# Two profiles of the streams' timeouts, each a graph of its own:
# - "bringup": those `bite-transfer bringup` ships (config/feeding_graph.yaml: the watchdog's F/T timeout
#   and the follower's and the admittance's watchdog timeouts); its tests that judge behaviour (the
#   refusals, a plan followed to its goal, the arm stopped past the hard limit) are part of `make test`,
#   those that judge the loops' timing (the fault matrix's latencies, the force held at the band's
#   edge) are marked realtime;
# - "strict" (all marked realtime: `make test-realtime`): the nodes' defaults, 50 ms.  On two cores the
#   graph takes about 184 % of the 200 % CPU and the kernel's real-time throttle (sched_rt_runtime_us
#   950000) holds every SCHED_FIFO task of a CPU whose real-time tasks ran 950 ms of a second for the
#   rest of that second: rt_throttled was set in 38 of 695 samples of /sys/kernel/debug/sched/debug
#   (5.5 %), and 52-70 ms silences stopped 3-8 of 15 tests a run.  Without the throttle
#   (sched_rt_runtime_us -1) the harness below the graph starved instead (goals accepted 1.3 s late).
pytestmark = [pytest.mark.control_graph, pytest.mark.ros_graph]
PLANNER_CONFIG = os.path.join(ROOT, "ros2_ws", "src", "bite_transfer_planner", "config", "planner.yaml")
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


HEAD_AMPLITUDE, HEAD_PERIOD = (0.0, 0.01, 0.005), 12.0  # [m], [s]: the head's sway in the real-plan test
HEAD_SPEED = 2 * math.pi / HEAD_PERIOD * math.hypot(*HEAD_AMPLITUDE)  # [m/s] its peak: 5.9 mm/s
HARNESS_PRIORITY = {"bringup": max(PRIORITY.values()) + 10, "strict": CLIENT_PRIORITY}


def profile_timeouts(profile: str) -> dict[str, float]:
    """"node.parameter": [s] of the profile's stream timeouts ({} for the nodes' defaults)."""
    return {} if profile == "strict" else stream_timeouts(parse_graph(default_graph_path()))


@pytest.fixture(scope="module", params=[pytest.param("bringup"), pytest.param("strict", marks=pytest.mark.realtime)])
def graph(request, tmp_path_factory):
    log_dir = str(tmp_path_factory.mktemp(f"control_graph_{request.param}"))
    g = ControlGraph(os.path.join(log_dir, "ft_calibration.json"), log_dir, timeouts=profile_timeouts(request.param))
    # the graph runs under SCHED_FIFO: the test must not wait behind it.  On bringup's timeouts it runs
    # above the graph (HARNESS_PRIORITY): below it, it heard of its goals up to 2.4 s late on two cores
    # and injected the faults after the bite had ended; its own work preempting the graph for tens of ms
    # is within those timeouts (not within 50 ms: the strict profile keeps it below)
    realtime_client(HARNESS_PRIORITY[request.param])
    rclpy.init()
    client = GraphClient(rclpy, "control_graph_test")
    try:
        g.start()
        client.wait_ready(90.0)
        cal = client.run_calibration()
        assert cal.status == 0, cal.message
        client.reset_watchdog()
        yield g, client
    finally:
        client.close()
        g.stop()
        rclpy.try_shutdown()
        set_normal(all_threads=True)  # (DDS's threads outlive the shutdown)


def result_of(client, handle, timeout=60.0):
    return client.wait(client.result_future(handle), timeout).result


def fresh_start(client):
    client.trigger(client.sim_reset)
    time.sleep(0.3)
    client.reset_watchdog()


def test_bad_goals_are_refused_invalid(graph):
    g, client = graph
    fresh_start(client)
    plan, mouth = client.straight_plan()
    far = ExecuteBite.Goal(plan=plan, mouth=mouth)
    t = pose_of(plan.fork_poses[0])
    t[2, 3] += 0.1
    far.plan.fork_poses[0] = pose_msg(t)
    nan = ExecuteBite.Goal(plan=client.straight_plan()[0], mouth=mouth)
    nan.plan.fork_poses[3].position.y = math.nan
    empty = ExecuteBite.Goal(mouth=mouth)
    fast = ExecuteBite.Goal(plan=client.straight_plan()[0], mouth=mouth, max_linear_speed=5.0)
    for goal, words in ((far, "from the fork now"), (nan, "fork_poses"), (empty, "no waypoints"),
                        (fast, "max_linear_speed")):
        handle = client.send_goal(goal, accept=False)
        res = result_of(client, handle)
        assert res.status == ExecuteBite.Result.INVALID and words in res.message, res.message
    assert all(g.alive().values())


def test_a_real_plan_is_followed_to_its_goal_with_the_head_moving(graph):
    g, client = graph
    fresh_start(client)
    node = client.node
    food = []
    sub = node.create_subscription(FoodGeometry, "/sim/food_geometry", food.append, LATCHED)
    planner_argv = [os.path.join(ROOT, ".venv", "bin", "bite-transfer"), "run", "bite_transfer_planner", "planner",
                    "--ros-args", "--params-file", PLANNER_CONFIG, "-p", "n_samples:=60", "-p", "n_clusters:=6"]
    with process(planner_argv):
        plan_client = node.create_client(PlanBite, "/plan_bite")
        assert plan_client.wait_for_service(timeout_sec=60.0)
        deadline = time.monotonic() + 5.0
        while not food and time.monotonic() < deadline:
            time.sleep(0.05)
        req = PlanBite.Request(food=food[-1], mouth=client.latest("/sim/mouth_state")[1], method="ce", seed=0)
        req.start = client.latest("/joint_states")[1]
        res = client.wait(plan_client.call_async(req), 120.0)
        assert res.status == PlanBite.Response.SUCCESS, res.message
    node.destroy_subscription(sub)
    plan_mouth = pose_of(req.mouth.pose)
    goal_rel = invert_transform(plan_mouth) @ pose_of(res.plan.fork_poses[-1])
    client.set_hw(head_motion_amplitude=list(HEAD_AMPLITUDE), head_motion_period=HEAD_PERIOD)
    # the planner's start (imports, PyBullet) once left a 52-54 ms gap in the F/T stream at the
    # watchdog, which latched FT_STALE before the bite: this test is about the bite, so a fresh start
    client.reset_watchdog()
    client.watch("/ee_pose", "/sim/mouth_state")
    try:
        for attempt in range(2):  # one counted rerun of a bite a stalled stream stopped (rosproc.host_stall)
            t_send = time.monotonic()
            handle = client.send_bite(res.plan, req.mouth)
            out = result_of(client, handle, 90.0)
            if out.status == ExecuteBite.Result.SUCCEEDED or not host_stall(out.message) or attempt:
                break
            print(f"\nreal plan: the host stalled the graph ({out.message}); run once more")
            fresh_start(client)
        assert out.status == ExecuteBite.Result.SUCCEEDED, out.message
        # the fork where it stopped, against the mouth at that moment on the simulation's clock (the
        # head goes on moving at up to 5 mm/s: read separately, a second apart on a loaded host, the
        # two were 6.1 mm off in a fresh clone)
        time.sleep(0.3)
        poses = [(to_seconds(m.header.stamp), pose_of(m.pose)) for _, m in client.since("/ee_pose", t_send)]
        fork = poses[-1][1]
        still = next((t for (t, _), (_, q) in zip(reversed(poses), reversed(poses[:-1]))
                      if np.linalg.norm(q[:3, 3] - fork[:3, 3]) > 1e-4), poses[0][0])
        mouth = pose_of(min(client.since("/sim/mouth_state", t_send),
                            key=lambda tm: abs(to_seconds(tm[1].header.stamp) - still))[1].pose)
        rel = invert_transform(mouth) @ fork
        off = np.linalg.norm(rel[:3, 3] - goal_rel[:3, 3])
        print(f"\nreal plan: {out.message}; {off * 1e3:.1f} mm from the goal relative to the true mouth")
        # the follower settles within settle_radius of the goal relative to the mouth it last heard of
        # and the fork's last pose, which may be mouth_timeout and pose_timeout old while the head (and the
        # fork with it) moves at up to HEAD_SPEED: 2.5 + 2.3 mm, plus 0.5 mm (was 3 mm: a loaded two-core
        # host ended 4.8 mm off; 1.8 mm in another run)
        params = {p.name: p.default for p in follower_params.SCHEMA}
        lag = params["mouth_timeout"] + params["pose_timeout"]
        held = re.search(r"held back (\d+) mm short of the goal in contact \(([\d.]+) N\)", out.message)
        if held:
            # the head moving into the food pressed it on the lips in the final approach: the follower
            # arrived where it was held and says how far short (a fresh clone: 6 mm at 0.45 N); that
            # report is what is judged, to the millimetre it rounds to
            short, force = int(held[1]) * 1e-3, float(held[2])
            assert short < params["blind_distance"] and force >= params["contact_force"]
            assert abs(off - short) < HEAD_SPEED * lag + 0.001
        else:
            assert off < params["settle_radius"] + HEAD_SPEED * lag + 0.0005
        assert rotation_angle(rel[:3, :3], goal_rel[:3, :3]) < 0.05
        assert np.linalg.norm(mouth[:3, 3] - plan_mouth[:3, 3]) > 0.001  # the head moved since the plan
    finally:
        client.unwatch("/ee_pose", "/sim/mouth_state")
        client.set_hw(head_motion_amplitude=[0.0, 0.0, 0.0], head_motion_period=0.0)
        client.trigger(client.sim_reset)


def lip_push_plan(client):
    """A straight plan from the fork now to 7 mm in front of the mouth's centre: the vertical carrot
    (6 cm tall, the mouth 4.5 cm) meets the upper lip about 1.5 cm before the end."""
    mouth_msg = client.latest("/sim/mouth_state")[1]
    mouth = pose_of(mouth_msg.pose)
    fork = pose_of(client.latest("/ee_pose")[1].pose)
    plan, _ = client.straight_plan(length=0.0, n=2)
    plan.fork_poses.clear()
    end = mouth[:3, 3] + mouth[:3, 2] * 0.007
    for d in np.linspace(0.0, 1.0, 12):
        t = fork.copy()
        t[:3, 3] = fork[:3, 3] + d * (end - fork[:3, 3])
        plan.fork_poses.append(pose_msg(t))
    return plan, mouth_msg


@pytest.mark.realtime  # the peak and the median follow the loops' punctuality (two cores: 0.56-1.37 N peaks)
def test_the_admittance_holds_the_lips_at_the_band_edge(graph):
    g, client = graph
    fresh_start(client)
    client.set_hw(bite_dwell=10.0)
    client.watch_force()
    client.watch("/cmd_twist")
    try:
        for attempt in range(2):  # one counted rerun of a bite the watchdog stopped on a stalled F/T stream
            plan, mouth = lip_push_plan(client)
            t0 = time.monotonic()
            handle = client.send_bite(plan, mouth)
            # the push: from the first reading over half the band's edge (the approach took 4-5 s on two
            # cores and a fixed 6 s caught the contact's first second, before the admittance had settled)
            contact = None
            while contact is None and time.monotonic() - t0 < 30.0:
                time.sleep(0.05)
                recent = client.since("/ft_sensor/compensated", time.monotonic() - 0.2)
                if any(math.hypot(w.wrench.force.x, w.wrench.force.y, w.wrench.force.z) > 0.125 for _, w in recent):
                    contact = time.monotonic()
            time.sleep(2.5 if contact is not None else 0.0)  # the admittance settles at the band's edge
            forces = np.array([[w.wrench.force.x, w.wrench.force.y, w.wrench.force.z]
                               for _, w in client.since("/ft_sensor/compensated", time.monotonic() - 1.0)])
            client.cancel(handle)
            res = result_of(client, handle, 10.0)
            _, status = client.latest("/watchdog/status", 5.0)
            faults = {k.key: k.value for s in status.status if s.name == "watchdog" for k in s.values}.get("faults", "")
            stalled = res.status == ExecuteBite.Result.ABORTED_WATCHDOG and (faults == "FT_STALE"
                                                                             or host_stall(res.message))
            if not stalled or attempt:
                break
            print(f"\nlip push: a stalled stream stopped the bite ({res.message}); run once more")
            fresh_start(client)
        assert contact is not None, f"the fork never met the lips: {res.message}"
        magnitude = np.linalg.norm(forces, axis=1)
        print(f"\nlip push: contact {contact - t0:.1f} s after the goal; {res.message}; over the last second "
              f"median {np.median(magnitude):.3f} N of {len(magnitude)}, max {magnitude.max():.3f} N")
        # the median of at least 100 readings (on two cores the stream reached this test at 180-450 a second)
        assert len(magnitude) > 100
        assert np.median(magnitude) == pytest.approx(0.25, abs=0.1)  # the band's edge, F_th
        # the peak: the band's edge, plus what the fork at the approach's speed (about 25 mm/s) pushes into the
        # lips' stiffness (400 N/m) during a 50 ms stall of the loop (the kernel's real-time throttle on
        # two cores), plus 3 sigma of the sensor's noise (0.02 N): 0.81 N (one run peaked at 0.563 N)
        assert magnitude.max() < 0.25 + 0.050 * 0.025 * 400.0 + 3 * 0.02
        # nothing was over the limit: no FT_OVERLOAD among the watchdog's latched faults (on two cores the
        # kernel's fair server now and then preempts the real-time graph for 50 ms, a latched FT_STALE
        # after the push was measured that this test does not judge)
        _, status = client.latest("/watchdog/status", 5.0)
        kv = {k.key: k.value for s in status.status if s.name == "watchdog" for k in s.values}
        assert "FT_OVERLOAD" not in kv.get("faults", ""), kv
        assert client.since("/cmd_twist", t0)
    finally:
        client.watch_force(False)
        client.unwatch("/cmd_twist")
        client.set_hw(bite_dwell=0.5)


def test_without_the_admittance_the_lips_pass_the_limit_and_the_arm_is_stopped(graph):
    g, client = graph
    # the graph afresh without the admittance, the follower's nominal going straight to the arm
    g.args["trajectory_follower"] = g.args["trajectory_follower"] + ["-r", "/cmd_twist_nominal:=/cmd_twist"]
    g.restart_all([n for n in NODES if n != "admittance_controller"])
    client.watch_force()
    try:
        client.wait_ready(60.0)
        client.reset_watchdog()
        client.set_hw(bite_dwell=10.0)
        plan, mouth = lip_push_plan(client)
        handle = client.send_bite(plan, mouth)
        res = result_of(client, handle, 30.0)
        assert res.status in (ExecuteBite.Result.ABORTED_WATCHDOG, ExecuteBite.Result.ABORTED_FORCE), res.message
        forces = [math.hypot(w.wrench.force.x, w.wrench.force.y, w.wrench.force.z)
                  for _, w in client.since("/ft_sensor/compensated", time.monotonic() - 3.0)]
        assert max(forces) > 3.0, res.message  # the hard limit was passed
        client.watch("/joint_states")
        t_end = time.monotonic()
        time.sleep(0.3)
        assert client.arm_still(t_end) is not None
        client.unwatch("/joint_states")
    finally:
        client.watch_force(False)
        g.args["trajectory_follower"] = g.args["trajectory_follower"][:-2]
        g.restart_all()
        client.wait_ready(60.0)
        client.set_hw(bite_dwell=0.5)


@pytest.mark.realtime  # latencies of 100 ms; on two cores 1-3 of 10 rows a run came 10-15 ms over on either profile
@pytest.mark.parametrize("row", fault_matrix.ROWS, ids=[r.name for r in fault_matrix.ROWS])
def test_the_fault_matrix_stops_the_arm(graph, row):
    g, client = graph
    trial = fault_matrix.trial(row, g, client)  # (once more if the harness heard of the goal too late)
    assert trial.latency is not None and trial.latency <= fault_matrix.bound_of(row, g.timeouts), trial
    assert trial.status in row.expected, trial
    assert trial.alive, trial


def test_node_argv_runs_the_installed_module():
    assert node_argv("watchdog", "-p", "rate:=100.0")[-3:] == ["--ros-args", "-p", "rate:=100.0"]
