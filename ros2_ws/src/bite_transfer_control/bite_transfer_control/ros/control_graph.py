"""The control graph in separate processes, for system tests, the fault matrix and the benchmark.

``ControlGraph`` starts fake_hardware (camera off by default: the control loops need the CPU),
ft_compensator, admittance_controller, watchdog and trajectory_follower, each as
``python -m bite_transfer_control.nodes.<node>`` in its own process group (this shell's
ROS_DOMAIN_ID), with the mouth taken from the fake hardware's ground truth (/sim/mouth_state
remapped to /mouth_state: the stand-in for the mouth tracker until perception runs).
``GraphClient`` is this process's node: it calibrates (CalibrateFT), sends bites
(ExecuteBite), sets fault parameters, calls the watchdog's services, and records /cmd_twist,
/joint_states, /ee_pose and /watchdog/status with arrival times, spinning in its own thread.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence

import numpy as np
from bite_transfer_core.realtime import set_fifo, set_normal
from bite_transfer_core.ros.polling import PolledSubscription
from bite_transfer_core.ros.qos import best_effort
from bite_transfer_core.ros.time import to_seconds
from bite_transfer_core.transforms import matrix_to_quat, pose_to_matrix
from bite_transfer_msgs.action import CalibrateFT, ExecuteBite
from bite_transfer_msgs.msg import BitePlan, MouthState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Pose, PoseStamped, TwistStamped, WrenchStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger

# topic: (type, reliable).  /diagnostics is read best effort: the fake hardware publishes its
# diagnostics from the physics thread, and with this client's reliable reader watching (or just
# unwatched), its 1 kHz loop stalled for 100 ms every second or two (the watchdog then saw the F/T
# stream stale); a best-effort reader never makes a writer wait.
TOPICS = {
    "/cmd_twist": (TwistStamped, False), "/joint_states": (JointState, False), "/ee_pose": (PoseStamped, False),
    "/watchdog/status": (DiagnosticArray, False), "/sim/mouth_state": (MouthState, False),
    "/ft_sensor/compensated": (WrenchStamped, False), "/cmd_twist_nominal": (TwistStamped, False),
    "/diagnostics": (DiagnosticArray, False), "/sim/arm_stopped": (Header, True),
    "/sim/faults_set": (Header, True),
}
NODES = ("fake_hardware", "ft_compensator", "admittance_controller", "watchdog", "trajectory_follower")
MOUTH_REMAP = ["-r", "/mouth_state:=/sim/mouth_state"]

DRAIN_PERIOD = 0.01  # [s] the client moves what its readers hold into its logs this often
POLL_DEPTH = 500  # messages a watched reader holds (a 500 Hz stream for a second)
# SCHED_FIFO priorities (core realtime.py), as on a robot: the simulated hardware highest (a real
# F/T sensor and arm controller keep their clock whatever the computer does), then the watchdog,
# the 500 Hz loops, the follower; the test client and pytest under the normal policy.  Without the
# permission the nodes fall back to nice -5 (then the graph is not punctual on two cores).
PRIORITY = {"fake_hardware": 45, "watchdog": 40, "admittance_controller": 35, "ft_compensator": 35,
            "trajectory_follower": 35}


# The harness (test, benchmark): just below the graph's nodes, above every normal process.  Above
# the graph (50) its own work (a BitePlan to convert, a planner to start) took a core from the
# watchdog for 70 ms; at 20, while it still recorded /cmd_twist, a goal's acceptance reached it
# 1.4 s late now and then.  The fault matrix times the faults and stops on the fake hardware's
# clock (/sim/faults_set, /sim/arm_stopped) where it can.
CLIENT_PRIORITY = 30


def realtime_client(priority: int = CLIENT_PRIORITY) -> str:
    """Call before rclpy.init(): this process's main thread, and the threads it starts from now
    on (DDS's, the executor's), under SCHED_FIFO ``priority``.  Under the normal policy
    the harness waited hundreds of ms for a core behind the real-time graph, so it injected its
    faults and read its answers late.  ``set_normal(all_threads=True)`` (core realtime.py) undoes
    it.  The heap built so far is frozen first: a full collection of a big test process, at this
    priority, would take a core from the graph for tens of ms."""
    gc.collect()
    gc.freeze()
    return set_fifo(priority)


def _realtime(name: str):
    def preexec() -> None:
        """In the child before exec."""
        set_fifo(PRIORITY[name])
    return preexec


def node_argv(name: str, *ros_args: str) -> list[str]:
    argv = [sys.executable, "-m", f"bite_transfer_control.nodes.{name}"]
    return argv + (["--ros-args", *ros_args] if ros_args else [])


class ControlGraph:
    """The five processes; ``start()``, ``kill(name)``, ``restart(name)``, ``stop()``."""

    def __init__(self, calibration_file: str, log_dir: str, camera: bool = False, extra: dict | None = None,
                 realtime: bool = True, timeouts: dict[str, float] | None = None):
        """``extra``: more ROS arguments per node; ``timeouts``: "node.parameter": [s] of stream
        timeouts other than the nodes' defaults (fault_matrix.bound_of moves a row's bound with them)."""
        self.args = {
            "fake_hardware": [] if camera else ["-p", "camera_rate:=0.0"],
            "ft_compensator": ["-p", f"calibration_file:={calibration_file}"],
            "admittance_controller": [],
            "watchdog": list(MOUTH_REMAP),
            "trajectory_follower": list(MOUTH_REMAP),
        }
        self.timeouts = dict(timeouts or {})
        for key, value in self.timeouts.items():
            name, param = key.split(".")
            self.args[name] = self.args[name] + ["-p", f"{param}:={float(value)}"]
        for name, more in (extra or {}).items():
            self.args[name] = self.args[name] + list(more)
        self.log_dir = log_dir
        self.realtime = realtime
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, names: Sequence[str] = NODES) -> None:
        os.makedirs(self.log_dir, exist_ok=True)
        for name in names:
            log = open(os.path.join(self.log_dir, f"{name}.log"), "a")
            # (a node under the normal policy must not inherit a real-time harness's)
            boost = _realtime(name) if self.realtime and name in PRIORITY else set_normal
            self.procs[name] = subprocess.Popen(node_argv(name, *self.args[name]), stdout=log, stderr=subprocess.STDOUT,
                                                start_new_session=True, env={**os.environ, "PYTHONUNBUFFERED": "1"},
                                                preexec_fn=boost)

    def policy(self, name: str) -> str:
        """The node's scheduling policy in words."""
        pid = self.procs[name].pid
        if os.sched_getscheduler(pid) == os.SCHED_FIFO:
            return f"FIFO {os.sched_getparam(pid).sched_priority}"
        return f"nice {os.getpriority(os.PRIO_PROCESS, pid)}"

    def alive(self) -> dict[str, bool]:
        return {n: p.poll() is None for n, p in self.procs.items()}

    def kill(self, name: str) -> float:
        """SIGKILL one node; the monotonic time it was sent."""
        t = time.monotonic()
        os.killpg(self.procs[name].pid, signal.SIGKILL)
        self.procs[name].wait(5.0)
        return t

    def restart(self, name: str) -> None:
        """Start one node again in place.  Mind: after a SIGKILL, a node restarted in place may get
        nothing over Fast DDS's shared memory for many seconds (its readers stayed empty for more
        than 10 s in 1 of 4 restarts here; UDP-only recovers in 3-7 s at 10 % more CPU), so after a
        kill use ``restart_all``."""
        self.start([name])

    def restart_all(self, names: Sequence[str] = NODES) -> None:
        """Stop every node and start ``names`` afresh (the calibration comes back from its file)."""
        self.stop()
        self.procs = {}
        self.start(names)

    def stop(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        for p in self.procs.values():
            try:
                p.wait(8.0)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5.0)

    def log(self, name: str) -> str:
        with open(os.path.join(self.log_dir, f"{name}.log")) as f:
            return f.read()


def parameter(name: str, value) -> Parameter:
    """An rcl_interfaces Parameter of a bool, a float or a float array."""
    pv = ParameterValue()
    if isinstance(value, bool):
        pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, (list, tuple)):
        pv.type, pv.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, [float(x) for x in value]
    else:
        pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, float(value)
    return Parameter(name=name, value=pv)


def pose_of(msg_pose) -> np.ndarray:
    p, o = msg_pose.position, msg_pose.orientation
    return pose_to_matrix(np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w]))


def pose_msg(t: np.ndarray) -> Pose:
    m = Pose()
    m.position.x, m.position.y, m.position.z = (float(x) for x in t[:3, 3])
    m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = (float(x) for x in matrix_to_quat(t[:3, :3]))
    return m


class GraphClient:
    """This process's node on the graph (see the module docstring); rclpy must be initialised."""

    def __init__(self, rclpy_module, name: str = "control_graph_client"):
        self.node = rclpy_module.create_node(name)
        n = self.node
        self.lock = threading.Lock()
        self.logs: dict[str, list] = {k: [] for k in TOPICS}
        # only the fake hardware's events are always recorded; the others while watched (watch/unwatch,
        # and latest() subscribes for a moment): on 2 cores every Python subscriber takes CPU from the graph
        self._subs: dict[str, object] = {}
        self.watch("/sim/arm_stopped", "/sim/faults_set")  # (the events; the 500 Hz streams only when asked)
        self.execute = ActionClient(n, ExecuteBite, "/execute_bite")
        self.calibrate = ActionClient(n, CalibrateFT, "/calibrate_ft")
        self.estop_client = n.create_client(Trigger, "/watchdog/estop")
        self.reset_client = n.create_client(Trigger, "/watchdog/reset")
        self.sim_reset = n.create_client(Trigger, "/sim/reset")
        self.hw_params = n.create_client(SetParameters, "/fake_hardware/set_parameters")
        self.progress = 0.0  # the running ExecuteBite goal's latest feedback
        self.calibrated = False  # a calibration succeeded (saved: the compensator publishes after a restart)
        self.node.create_timer(DRAIN_PERIOD, self._drain)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        """Move what the watched readers hold into the logs, with each message's arrival (DDS's
        reception time): no Python callback per message, so watching a 500 Hz stream costs the
        graph little CPU, and the arrival times are those of the reception, not of this drain."""
        with self.lock:
            for topic, sub in list(self._subs.items()):
                log = self.logs[topic]
                log.extend((t, m) for m, t in sub.take_timed())
                if len(log) > 20000:
                    del log[:10000]

    def watch(self, *topics: str) -> None:
        """Record these topics (of TOPICS) from now on."""
        for topic in topics:
            if topic not in self._subs:
                typ, reliable = TOPICS[topic]
                qos = QoSProfile(depth=POLL_DEPTH) if reliable else best_effort(POLL_DEPTH)
                sub = PolledSubscription(self.node, typ, topic, qos)
                with self.lock:
                    self._subs[topic] = sub

    def unwatch(self, *topics: str) -> None:
        for topic in topics:
            with self.lock:
                sub = self._subs.pop(topic, None)
            if sub is not None:
                sub.destroy()

    def watch_force(self, on: bool = True) -> None:
        """Record /ft_sensor/compensated (or stop recording it)."""
        (self.watch if on else self.unwatch)("/ft_sensor/compensated")

    def close(self) -> None:
        self.executor.shutdown()
        self.unwatch(*list(self._subs))
        self.node.destroy_node()

    # --- reading ----------------------------------------------------------------------------
    def since(self, topic: str, t0: float) -> list:
        with self.lock:
            return [(t, m) for t, m in self.logs[topic] if t >= t0]

    def latest(self, topic: str, timeout: float = 10.0):
        """(arrival time, message) of the newest message; a topic not watched is watched until one
        arrives (a fresh one)."""
        watched = topic in self._subs
        since = -math.inf if watched else time.monotonic()
        self.watch(topic)
        try:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                with self.lock:
                    if self.logs[topic] and self.logs[topic][-1][0] >= since:
                        return self.logs[topic][-1]
                time.sleep(0.005)
            raise TimeoutError(f"nothing on {topic} within {timeout} s")
        finally:
            if not watched:
                self.unwatch(topic)

    def watchdog_level(self) -> tuple[bytes, str, float]:
        t, msg = self.latest("/watchdog/status", 5.0)
        st = next(s for s in msg.status if s.name == "watchdog")
        return st.level, st.message, time.monotonic() - t

    # --- acting -----------------------------------------------------------------------------
    def wait(self, future, timeout: float):
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.002)
        if not future.done():
            raise TimeoutError(f"no answer within {timeout} s")
        return future.result()

    def on_executor(self, fn, timeout: float = 10.0):
        """fn() run on the executor's thread, its return value.  rclpy's ActionClient registers a
        goal's future after sending the request: called from another thread, the answer can be
        taken first and dropped ("Ignoring unexpected goal response")."""
        task = self.executor.create_task(fn)
        self.executor.wake()
        return self.wait(task, timeout)

    def trigger(self, client, timeout: float = 5.0):
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f"{client.srv_name} not available")
        return self.wait(client.call_async(Trigger.Request()), timeout)

    def set_hw(self, **values) -> float:
        """Set fake_hardware parameters; the monotonic time they took effect: for fault parameters
        the fake hardware's /sim/faults_set event (its clock, not this client's late reception),
        else the time the answer came."""
        if not self.hw_params.wait_for_service(timeout_sec=5.0):
            raise TimeoutError("/fake_hardware/set_parameters not available")
        t0 = time.monotonic()
        req = SetParameters.Request(parameters=[parameter(k, v) for k, v in values.items()])
        res = self.wait(self.hw_params.call_async(req), 5.0)
        if not all(r.successful for r in res.results):
            raise RuntimeError(f"fake_hardware refused {values}: {[r.reason for r in res.results]}")
        answered = time.monotonic()
        if not any(k.startswith("fault_") for k in values):
            return answered
        offset = time.monotonic() - time.time()
        while time.monotonic() < answered + 2.0:
            for _, m in self.since("/sim/faults_set", -math.inf):
                t = to_seconds(m.stamp) + offset
                if t >= t0 and set(m.frame_id.split(",")) & set(values):
                    return t
            time.sleep(0.005)
        return answered

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Every server up, the watchdog publishing, and the follower receiving the pose, the
        watchdog and (once calibrated) the compensated force (a node just (re)started matches its
        readers in 1-3 s here; its /diagnostics say)."""
        deadline = time.monotonic() + timeout
        for client in (self.execute, self.calibrate):
            if not client.wait_for_server(timeout_sec=max(0.1, deadline - time.monotonic())):
                raise TimeoutError(f"{client._action_name} not available")
        # wait_for_server sees the server's readers; its answers need the server's writers to
        # have matched this client's readers too (a first CalibrateFT goal of a fresh graph once
        # got no answer within 10 s in a full `make test`): give discovery that time
        time.sleep(1.0)
        self.latest("/watchdog/status", max(0.1, deadline - time.monotonic()))
        self.latest("/ee_pose", max(0.1, deadline - time.monotonic()))
        watched = "/diagnostics" in self._subs
        self.watch("/diagnostics")
        t0 = time.monotonic()
        try:
            while time.monotonic() < deadline:
                for _, m in self.since("/diagnostics", t0):
                    for st in m.status:
                        v = {kv.key: kv.value for kv in st.values}
                        keys = ("ee_pose age [ms]", "watchdog status age [ms]") + \
                            (("force age [ms]",) if self.calibrated else ())
                        ages = (v.get(k, "inf") for k in keys)
                        if st.name == "trajectory_follower" and all(float(a) < 200.0 for a in ages):
                            return
                time.sleep(0.05)
            raise TimeoutError("the trajectory_follower does not receive /ee_pose, /watchdog/status"
                               + (" and /ft_sensor/compensated" if self.calibrated else ""))
        finally:
            if not watched:
                self.unwatch("/diagnostics")

    def reset_watchdog(self, timeout: float = 5.0) -> str:
        deadline = time.monotonic() + timeout
        res = None
        while time.monotonic() < deadline:
            res = self.trigger(self.reset_client)
            if res.success:
                level, _, _ = self.watchdog_level()
                if level in (DiagnosticStatus.OK, DiagnosticStatus.WARN):
                    return ""
            time.sleep(0.1)
        raise RuntimeError(f"watchdog reset refused: {res.message if res else 'no answer'}")

    def run_calibration(self, num_poses: int = 8, timeout: float = 120.0):
        goal = CalibrateFT.Goal(num_poses=num_poses)
        handle = self.wait(self.on_executor(lambda: self.calibrate.send_goal_async(goal)), 10.0)
        if not handle.accepted:
            raise RuntimeError("CalibrateFT goal rejected")
        result = self.wait(self.result_future(handle), timeout).result
        self.calibrated = self.calibrated or result.status == CalibrateFT.Result.SUCCEEDED
        return result

    def straight_plan(self, length: float = 0.06, n: int = 10) -> tuple[BitePlan, MouthState]:
        """A plan from the fork's pose now straight toward the mouth (along the mouth's -z),
        orientation kept, and the mouth it is for (the ground truth now)."""
        fork = pose_of(self.latest("/ee_pose")[1].pose)
        mouth_msg = self.latest("/sim/mouth_state")[1]
        mouth = pose_of(mouth_msg.pose)
        plan = BitePlan()
        plan.header.frame_id = "base"
        plan.method = "straight"
        for s in np.linspace(0.0, length, n):
            t = fork.copy()
            t[:3, 3] = fork[:3, 3] - mouth[:3, 2] * s
            plan.fork_poses.append(pose_msg(t))
        return plan, mouth_msg

    def send_bite(self, plan: BitePlan, mouth: MouthState, retract: float = 0.0):
        goal = ExecuteBite.Goal(plan=plan, mouth=mouth, retract_distance=float(retract))
        return self.send_goal(goal)

    def send_goal(self, goal, accept: bool = True):
        """Send an ExecuteBite goal (on the executor's thread); its handle.  ``self.progress`` then
        follows the goal's feedback (0 until the first)."""
        self.progress = 0.0

        def on_feedback(msg) -> None:
            self.progress = msg.feedback.progress
        handle = self.wait(self.on_executor(lambda: self.execute.send_goal_async(goal, feedback_callback=on_feedback)),
                           10.0)
        if accept and not handle.accepted:
            raise RuntimeError("ExecuteBite goal rejected")
        return handle

    def result_future(self, handle):
        return self.on_executor(handle.get_result_async)

    def cancel(self, handle):
        return self.on_executor(handle.cancel_goal_async)

    def first_stop(self, t0: float, wait: float = 2.0) -> tuple[float, str] | None:
        """(monotonic time, reason) of the first /sim/arm_stopped at or after t0 [s, monotonic]: when the
        fake hardware got the first zero twist after a motion, or its command timeout ran out (its
        own clock: a late reception here does not enter the figure).  None: none within ``wait``."""
        offset = time.monotonic() - time.time()
        deadline = time.monotonic() + wait
        while True:
            for _, m in self.since("/sim/arm_stopped", -math.inf):
                t = to_seconds(m.stamp) + offset
                if t >= t0:
                    return t, m.frame_id
            if time.monotonic() > deadline:
                return None
            time.sleep(0.01)

    def arm_still(self, t0: float) -> float | None:
        """Arrival time of the first /joint_states at or after t0 with every velocity zero."""
        for t, m in self.since("/joint_states", t0):
            if m.velocity and max(abs(v) for v in m.velocity) < 1e-9:
                return t
        return None
