"""The fake hardware's topics: the publishers and the messages they carry (the loop's sink).

Topic names and types are those of ARCHITECTURE.md "Node graph": what a Panda driver, an ATI
driver and a RealSense driver publish, plus the ``/sim/*`` ground truth.  QoS per stream:
sensor data (F/T, joint states, pose) best effort with a small depth (the images come from
ros/camera_publisher.py), the F/T stream
offers a deadline (its staleness matters: 5 periods); the ground-truth food geometry is
latched (transient local, depth 1); bites are reliable with history.

Called from the physics and camera threads (rclpy publishers are thread-safe).  The reliable
streams (the bites, the latched food geometry, the arm-stopped and faults-set events, the
diagnostics) leave from a thread of their own (:class:`Outbox`): a reliable writer may block its
caller while a reader is slow to acknowledge (Fast DDS: up to 100 ms), and the 1 kHz physics loop
must not wait for that (at a bite, the F/T stream went silent 120 ms and the watchdog faulted).
"""

from __future__ import annotations

import queue
import threading

from bite_transfer_core.frames import ARM_JOINT_NAMES, BASE_FRAME, FORK_FRAME, FT_FRAME
from bite_transfer_core.ros import messages
from bite_transfer_core.ros.cdr import encode_stamped6
from bite_transfer_core.ros.qos import LATCHED, best_effort
from bite_transfer_core.ros.time import split_seconds
from bite_transfer_msgs.msg import BiteEvent, FoodGeometry, MouthState
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header


def stamp_msg(t: float) -> Time:
    sec, nsec = split_seconds(t)
    return Time(sec=sec, nanosec=nsec)


EVENTS = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
def food_msg(world, stamp: float) -> FoodGeometry:
    """The food on the fork now (ground truth; all eaten: no mesh, volume 0)."""
    msg = FoodGeometry()
    msg.header.stamp = stamp_msg(stamp)
    if world.food is None:
        msg.header.frame_id = FORK_FRAME
        msg.food_type = world.food_type
        return msg
    return messages.fill_food_geometry(msg, world.food, world.T_fork_food, msg.header.stamp,
                                       mass=world.params.food_density * float(world.food.volume))


class Outbox:
    """Publishes (publisher, message) pairs posted from any thread on one thread of its own, in
    order; ``close()`` sends what is queued and stops."""

    def __init__(self, name: str = "fake_hardware_outbox"):
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def post(self, publisher, msg) -> None:
        self._queue.put((publisher, msg))

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            publisher, msg = item
            try:
                publisher.publish(msg)
            except Exception:  # noqa: BLE001 (a publisher destroyed at shutdown)
                pass

    def close(self, timeout: float = 1.0) -> None:
        self._queue.put(None)
        self._thread.join(timeout)


class FakeHardwarePublishers:
    """Every publisher of the fake hardware; implements the loop's ``Sink``."""

    def __init__(self, node, config):
        self.node = node
        self.config = config
        ft_period = 1.0 / config.rates.ft
        self.ft_pub = node.create_publisher(WrenchStamped, "/ft_sensor/raw", best_effort(10, 5 * ft_period))
        self.joint_pub = node.create_publisher(JointState, "/joint_states", best_effort(5))
        self.pose_pub = node.create_publisher(PoseStamped, "/ee_pose", best_effort(5))
        mouth_period = 1.0 / config.rates.mouth if config.rates.mouth > 0 else 1.0
        self.mouth_pub = node.create_publisher(MouthState, "/sim/mouth_state", best_effort(2, 5 * mouth_period))
        self.food_pub = node.create_publisher(FoodGeometry, "/sim/food_geometry", LATCHED)
        self.bite_pub = node.create_publisher(BiteEvent, "/sim/bite", EVENTS)
        self.clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(depth=10)) \
            if config.rates.use_sim_time else None
        self.diag_pub = node.create_publisher(DiagnosticArray, "/diagnostics", QoSProfile(depth=10))
        self.stop_pub = node.create_publisher(Header, "/sim/arm_stopped", EVENTS)
        self.fault_pub = node.create_publisher(Header, "/sim/faults_set", EVENTS)
        self.camera_process = None  # a ros.camera_publisher.CameraProcess when the camera is on
        self.initial_volume = 0.0
        self.outbox = Outbox()  # the reliable streams, off the physics thread

    # --- Sink ---------------------------------------------------------------------------
    def ft(self, stamp: float, force, torque) -> None:
        sec, nsec = split_seconds(stamp)  # the WrenchStamped's bytes (core ros/cdr.py: 500 Hz)
        self.ft_pub.publish(encode_stamped6(sec, nsec, FT_FRAME, (*map(float, force), *map(float, torque))))

    def state(self, stamp: float, world) -> None:
        st = stamp_msg(stamp)
        js = JointState()
        js.header.stamp = st
        js.name = list(ARM_JOINT_NAMES)
        js.position = world.arm.q.tolist()
        js.velocity = world.arm.qd.tolist()
        self.joint_pub.publish(js)
        pose = PoseStamped()
        pose.header.stamp = st
        pose.header.frame_id = BASE_FRAME
        pose.pose = messages.pose_msg(world.T_base_fork)
        self.pose_pub.publish(pose)

    def mouth(self, stamp: float, world, detected: bool = True) -> None:
        msg = messages.fill_mouth_state(MouthState(), world.person.mouth, world.T_base_mouth, stamp_msg(stamp))
        if not detected:
            msg.detected, msg.confidence = False, 0.0
        self.mouth_pub.publish(msg)

    def food(self, stamp: float, world) -> None:
        self.outbox.post(self.food_pub, food_msg(world, stamp))

    def bite(self, stamp: float, event, world) -> None:
        msg = BiteEvent()
        msg.header.stamp = stamp_msg(stamp)
        msg.header.frame_id = BASE_FRAME
        msg.index = int(event.index)
        msg.food_type = world.food_type
        msg.volume_taken = float(event.volume_taken)
        msg.volume_left = float(event.volume_left)
        msg.volume_initial = float(world.initial_volume)
        self.outbox.post(self.bite_pub, msg)

    def clock(self, stamp: float) -> None:
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=stamp_msg(stamp)))

    def camera(self, stamp: float, snapshot) -> None:
        if self.camera_process is not None:
            self.camera_process.offer(stamp, snapshot)

    def stopped(self, stamp: float, reason: str) -> None:
        """/sim/arm_stopped: when the arm was told to stop (std_msgs/Header: the time the first zero
        twist after a motion arrived, or the command timeout ran out; frame_id the reason)."""
        self.outbox.post(self.stop_pub, Header(stamp=stamp_msg(stamp), frame_id=reason))

    def faults_set(self, stamp: float, names: list[str]) -> None:
        """/sim/faults_set: when fault parameters took effect (std_msgs/Header: the wall time the
        loop got them, frame_id the parameters' names, comma-separated)."""
        self.outbox.post(self.fault_pub, Header(stamp=stamp_msg(stamp), frame_id=",".join(names)))

    def diagnostics(self, stamp: float, counters: dict) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = stamp_msg(stamp)
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name="fake_hardware", hardware_id="pybullet",
                                  message="simulating")
        extra = self.camera_process.stats() if self.camera_process is not None else {}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in {**counters, **extra}.items()]
        msg.status = [status]
        self.outbox.post(self.diag_pub, msg)
