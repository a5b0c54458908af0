"""admittance_controller: the force-reactive controller (paper Appendix C, Eqs. 19-20; issue 11
item 2), a thin shell over bite_transfer_control/admittance.py's AdmittanceFilter.

    bite-transfer run bite_transfer_control admittance_controller \
        [--ros-args --params-file config/admittance_controller.yaml]
    python -m bite_transfer_control.nodes.admittance_controller --print-config   # the default parameters

In: /ft_sensor/compensated (WrenchStamped in base: the external force at the fork tips; best
effort, a 50 ms deadline requested, the compensator offers 10 ms), /cmd_twist_nominal
(TwistStamped in base, the follower's fork_tip twist; best effort), /watchdog/status
(DiagnosticArray, the status named "watchdog"; best effort).  Out: /cmd_twist (TwistStamped in
base, reliable depth 10 like the fake hardware's subscription, stamped with the F/T sample it
answers, or the node's clock for a stop).

One /cmd_twist per compensated sample, so the loop runs at the F/T rate (500 Hz), and only while
the latest nominal is fresh (younger than ``nominal_timeout``); with no fresh nominal nothing is
published (the calibration action drives /cmd_twist itself then).  With a fresh nominal:

* the watchdog's latest status is ERROR (or STALE), or older than ``watchdog_timeout``, or there
  is none: a zero twist (the filter restarts);
* the force, the nominal or the frame is invalid (NaN, inf, not ``base``): a zero twist (no
  motion command from a force the node cannot trust);
* otherwise ``AdmittanceFilter.step(force, nominal, dt)``: the nominal inside the dead band, the
  force command outside it.  dt is the difference of the samples' stamps (the sensor's clock);
  a gap longer than ``max_dt`` or a stamp going back restarts the filter with a 2 ms step.

The compensator dead (no compensated sample for ``force_timeout`` while nominals come): each
nominal is answered with a zero twist, so that the arm never moves on stale forces.
Freshness is judged on arrival times on a monotonic clock.  Parameters:
admittance_params.SCHEMA; a change restarts the filter with the new gains.
"""

from __future__ import annotations

import time

import numpy as np
from bite_transfer_core.frames import BASE_FRAME
from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.main import run_node
from bite_transfer_core.ros.time import to_seconds
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from bite_transfer_control import admittance_params as ap
from bite_transfer_control.admittance import FORCE, AdmittanceFilter

FT_DEADLINE = 0.05  # [s] requested of /ft_sensor/compensated (>= the 10 ms its publisher offers)
DEFAULT_DT = 0.002  # [s] the F/T period: the step after a restart
WARN_PERIOD = 2.0  # [s] the same warning at most this often
WATCHDOG_NAME = "watchdog"
ZERO = np.zeros(6)
STOPPED = "STOPPED"  # the nominal stream ended and one zero twist went out


def best_effort(depth: int, deadline: float | None = None) -> QoSProfile:
    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
    if deadline is not None:
        qos.deadline = Duration(seconds=deadline)
    return qos


def _level(status: DiagnosticStatus) -> int:
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


FAULT_LEVEL = _level(DiagnosticStatus(level=DiagnosticStatus.ERROR))


class AdmittanceController(Node):
    def __init__(self, **kwargs):
        super().__init__(ap.NODE_NAME, **kwargs)
        values = ros_params.declare(self, ap.SCHEMA)  # ValueError: the reason
        self.config = ap.build(values)
        self.filter = AdmittanceFilter(self.config.filter)
        self.add_on_set_parameters_callback(ros_params.on_set_callback(self, ap.SCHEMA, ap.build))
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._nominal: tuple[np.ndarray, float] | None = None  # (twist (6,), arrival [s, monotonic])
        self._watchdog: tuple[bool, float] | None = None  # (fault, arrival)
        self._force_arrival: float | None = None
        self._last_stamp: float | None = None  # [s] stamp of the last compensated sample
        self._mode = None
        self._warned: dict[str, float] = {}
        self._pub = self.create_publisher(TwistStamped, "/cmd_twist", QoSProfile(depth=10))
        # rclpy takes ready subscriptions in the order they were created: after a stall of this
        # process the watchdog's status and the nominal are current before a force sample is used
        self.create_subscription(DiagnosticArray, "/watchdog/status", self._on_watchdog, best_effort(5))
        self.create_subscription(TwistStamped, "/cmd_twist_nominal", self._on_nominal, best_effort(5))
        self.create_subscription(WrenchStamped, "/ft_sensor/compensated", self._on_force, best_effort(10, FT_DEADLINE))
        p = self.config.filter
        self.get_logger().info(f"admittance: F_th {p.force_threshold:g} N, kp {p.kp:g}, ki {p.ki:g}, kd {p.kd:g}, "
                               f"max speed {p.max_speed:g} m/s")

    # --- in -----------------------------------------------------------------------------
    def _on_force(self, msg: WrenchStamped) -> None:
        now = time.monotonic()
        self._force_arrival = now
        stamp = to_seconds(msg.header.stamp)
        dt = None if self._last_stamp is None else stamp - self._last_stamp
        self._last_stamp = stamp
        c = self.config
        if self._nominal is None or now - self._nominal[1] > c.nominal_timeout:
            if self._nominal is not None and self._mode != STOPPED:
                self._stop()  # the nominal stream just ended (the follower died?): one explicit zero
                self._mode = STOPPED
            self.filter.reset()  # then no command: publish nothing (/cmd_twist is free, e.g. for calibration)
            return
        if not self._watchdog_ok(now):
            self._stop()
            return
        if msg.header.frame_id != BASE_FRAME:
            self._warn("frame", f"/ft_sensor/compensated in frame '{msg.header.frame_id}', not '{BASE_FRAME}': "
                       "zero twist")
            self._stop()
            return
        if dt is None or not 0.0 < dt <= c.max_dt:
            self.filter.reset()
            dt = DEFAULT_DT
        f = msg.wrench.force
        try:
            twist, mode = self.filter.step([f.x, f.y, f.z], self._nominal[0], dt)
        except ValueError as exc:  # NaN/inf force or nominal
            self._warn("invalid", f"{exc}: zero twist")
            self._stop()
            return
        if mode != self._mode:
            self._mode = mode
            self.get_logger().info("force beyond the band: the force command" if mode == FORCE else
                                   "force inside the band: the nominal twist")
        self._publish(twist, msg.header.stamp)

    def _on_nominal(self, msg: TwistStamped) -> None:
        now = time.monotonic()
        if self._mode == STOPPED:
            self._mode = None
        v, w = msg.twist.linear, msg.twist.angular
        twist = np.array([v.x, v.y, v.z, w.x, w.y, w.z])
        if msg.header.frame_id != BASE_FRAME:
            self._warn("nominal frame", f"/cmd_twist_nominal in frame '{msg.header.frame_id}', not "
                       f"'{BASE_FRAME}': zero twist")
            twist = np.full(6, np.nan)  # the filter refuses it: zero twists while it is the latest
        self._nominal = (twist, now)
        if self._force_arrival is None or now - self._force_arrival > self.config.force_timeout:
            self._warn("no force", f"no /ft_sensor/compensated for {self.config.force_timeout * 1e3:g} ms while "
                       "/cmd_twist_nominal comes: zero twist")
            self._stop()

    def _on_watchdog(self, msg: DiagnosticArray) -> None:
        status = next((s for s in msg.status if s.name == WATCHDOG_NAME), None)
        if status is None:
            return
        fault = _level(status) >= FAULT_LEVEL
        if fault and (self._watchdog is None or not self._watchdog[0]):
            self.get_logger().warning(f"watchdog FAULT: {status.message.replace(chr(10), '; ')}: zero twists")
        self._watchdog = (fault, time.monotonic())

    def _watchdog_ok(self, now: float) -> bool:
        if self._watchdog is None or now - self._watchdog[1] > self.config.watchdog_timeout:
            self._warn("watchdog", "no /watchdog/status younger than "
                       f"{self.config.watchdog_timeout * 1e3:g} ms: zero twist")
            return False
        return not self._watchdog[0]

    def _apply_parameters(self, _params) -> None:
        self.config = ap.build(ros_params.current_values(self, ap.SCHEMA))
        self.filter.params = self.config.filter
        self.filter.reset()

    # --- out ----------------------------------------------------------------------------
    def _stop(self) -> None:
        self.filter.reset()
        self._mode = None
        self._publish(ZERO)

    def _publish(self, twist: np.ndarray, stamp=None) -> None:
        """``stamp``: that of the F/T sample the twist answers (the latency from the sensor to the
        command is then readable downstream); the node's clock when None."""
        msg = TwistStamped()
        msg.header.stamp = stamp if stamp is not None else self.get_clock().now().to_msg()
        msg.header.frame_id = BASE_FRAME
        t = msg.twist
        t.linear.x, t.linear.y, t.linear.z = float(twist[0]), float(twist[1]), float(twist[2])
        t.angular.x, t.angular.y, t.angular.z = float(twist[3]), float(twist[4]), float(twist[5])
        try:
            self._pub.publish(msg)
        except Exception:  # rclpy's RCLError once Ctrl-C has shut the context down under this callback
            if self.context.ok():
                raise

    def _warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -1e9) > WARN_PERIOD:
            self._warned[key] = now
            self.get_logger().warning(text)


def main(args=None) -> None:
    run_node(AdmittanceController, ap.NODE_NAME, ap.config_yaml, args)


if __name__ == "__main__":
    main()
