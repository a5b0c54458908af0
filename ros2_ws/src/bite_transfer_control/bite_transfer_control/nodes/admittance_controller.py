"""admittance_controller: the force-reactive controller (paper Appendix C, Eqs. 19-20; issue 11
item 2), a thin shell over bite_transfer_control/admittance.py's AdmittanceFilter.

    bite-transfer run bite_transfer_control admittance_controller \
        [--ros-args --params-file config/admittance_controller.yaml]
    python -m bite_transfer_control.nodes.admittance_controller --print-config   # the default parameters

In: /ft_sensor/compensated (WrenchStamped in base: the external force at the fork tips; best
effort, a 50 ms deadline requested, the compensator offers 10 ms), /cmd_twist_nominal
(TwistStamped in base, the follower's fork_tip twist; best effort), /watchdog/status
(DiagnosticArray, the status named "watchdog"; best effort); the last two are taken from the
reader's history at each tick (core ros/polling.py), not one executor callback per message.
Out: /cmd_twist (TwistStamped in base, best effort, stamped with the F/T sample it answers, or the
node's clock for a stop).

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

The compensator dead (no compensated sample for ``force_timeout`` while nominals come): a
supervision tick (100 Hz, when the force stream is silent) answers with zero twists, so that the
arm never moves on stale forces.  The nominal's and the watchdog's freshness is the age of their
stamps on the node's clock (all nodes on one time base: the same ``use_sim_time``); the force's is
its arrival time on a monotonic clock.  Parameters:
admittance_params.SCHEMA; a change restarts the filter with the new gains.
"""

from __future__ import annotations

import time

import numpy as np
from bite_transfer_core.frames import BASE_FRAME
from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.cdr import decode_stamped6, encode_stamped6
from bite_transfer_core.ros.main import events_executor, run_node
from bite_transfer_core.ros.messages import diagnostics_msg
from bite_transfer_core.ros.polling import PolledSubscription
from bite_transfer_core.ros.qos import best_effort, command
from bite_transfer_core.ros.time import to_seconds
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile

from bite_transfer_control import admittance_params as ap
from bite_transfer_control.admittance import FORCE, AdmittanceFilter
from bite_transfer_control.rates import RateMeter

FT_DEADLINE = 0.05  # [s] requested of /ft_sensor/compensated (>= the 10 ms its publisher offers)
DEFAULT_DT = 0.002  # [s] the F/T period: the step after a restart
WARN_PERIOD = 2.0  # [s] the same warning at most this often
WATCHDOG_NAME = "watchdog"
ZERO = np.zeros(6)
STOPPED = "STOPPED"  # the nominal stream ended and one zero twist went out
SUPERVISION_PERIOD = 0.01  # [s] the tick when no compensated sample comes
POLL_DEPTH = 20  # nominals/statuses kept between two ticks (2 ms apart; room for a 40 ms stall)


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
        self._nominal: tuple[np.ndarray, float] | None = None  # (twist (6,), stamp [s, node clock])
        self._watchdog: tuple[bool, float] | None = None  # (fault, stamp [s, node clock])
        self._force_arrival: float | None = None
        self._last_stamp: float | None = None  # [s] stamp of the last compensated sample
        self._mode = None
        self._warned: dict[str, float] = {}
        self._pub = self.create_publisher(TwistStamped, "/cmd_twist", command())
        # the force sample clocks the loop; the status and the nominal are drained just before it is
        # used, so they are current even after a stall of this process
        self._statuses = PolledSubscription(self, DiagnosticArray, "/watchdog/status", best_effort(POLL_DEPTH))
        self._nominals = PolledSubscription(self, TwistStamped, "/cmd_twist_nominal", command(POLL_DEPTH), raw=True)
        self.create_subscription(WrenchStamped, "/ft_sensor/compensated", self._on_force, best_effort(10, FT_DEADLINE),
                                 raw=True)
        self.create_timer(SUPERVISION_PERIOD, self._supervise, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.loop_rate = RateMeter()  # a tick per /cmd_twist answering a force sample
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", QoSProfile(depth=10))
        self.create_timer(1.0, lambda: self._diag_pub.publish(diagnostics_msg(
            ap.NODE_NAME, self.get_clock().now().to_msg(), {"mode": self._mode, **self.loop_rate.report()})))
        p = self.config.filter
        self.get_logger().info(f"admittance: F_th {p.force_threshold:g} N, kp {p.kp:g}, ki {p.ki:g}, kd {p.kd:g}, "
                               f"max speed {p.max_speed:g} m/s")

    # --- in -----------------------------------------------------------------------------
    def _drain(self) -> float:
        """Take the statuses and nominals that came; the node clock's now [s]."""
        for msg in self._statuses.take_all():
            self._on_watchdog(msg)
        for msg in self._nominals.take_all():
            self._on_nominal(msg)
        return self.get_clock().now().nanoseconds * 1e-9

    def _nominal_fresh(self, clock_now: float) -> bool:
        """A fresh nominal; when the stream just ended (the follower died?), one explicit zero."""
        if self._nominal is not None and clock_now - self._nominal[1] <= self.config.nominal_timeout:
            return True
        if self._nominal is not None and self._mode != STOPPED:
            self._stop()
            self._mode = STOPPED
        self.filter.reset()  # then no command: publish nothing (/cmd_twist is free, e.g. for calibration)
        return False

    def _supervise(self) -> None:
        """The force stream silent for ``force_timeout`` while nominals come: zero twists."""
        now = time.monotonic()
        if self._force_arrival is not None and now - self._force_arrival <= self.config.force_timeout:
            return  # the force samples clock the loop
        if self._nominal_fresh(self._drain()):
            self._warn("no force", f"no /ft_sensor/compensated for {self.config.force_timeout * 1e3:g} ms while "
                       "/cmd_twist_nominal comes: zero twist")
            self._stop()

    def _on_force(self, data: bytes) -> None:
        """A compensated sample's bytes (core ros/cdr.py: no message objects at 500 Hz)."""
        now = time.monotonic()
        self._force_arrival = now
        decoded = self._decode(data, "/ft_sensor/compensated")
        if decoded is None:
            return
        sec, nsec, frame_id, wrench = decoded
        stamp = sec + nsec * 1e-9
        dt = None if self._last_stamp is None else stamp - self._last_stamp
        self._last_stamp = stamp
        c = self.config
        clock_now = self._drain()
        if not self._nominal_fresh(clock_now):
            return
        self.loop_rate.tick("control")  # a /cmd_twist follows (a command or a stop)
        if not self._watchdog_ok(clock_now):
            self._stop()
            return
        if frame_id != BASE_FRAME:
            self._warn("frame", f"/ft_sensor/compensated in frame '{frame_id}', not '{BASE_FRAME}': "
                       "zero twist")
            self._stop()
            return
        if dt is None or not 0.0 < dt <= c.max_dt:
            self.filter.reset()
            dt = DEFAULT_DT
        try:
            twist, mode = self.filter.step(wrench[:3], self._nominal[0], dt)
        except ValueError as exc:  # NaN/inf force or nominal
            self._warn("invalid", f"{exc}: zero twist")
            self._stop()
            return
        if mode != self._mode:
            self._mode = mode
            self.get_logger().info("force beyond the band: the force command" if mode == FORCE else
                                   "force inside the band: the nominal twist")
        self._publish(twist, (sec, nsec))

    def _on_nominal(self, data: bytes) -> None:
        if self._mode == STOPPED:
            self._mode = None
        decoded = self._decode(data, "/cmd_twist_nominal")
        if decoded is None:
            return
        sec, nsec, frame_id, values = decoded
        twist = np.array(values)
        if frame_id != BASE_FRAME:
            self._warn("nominal frame", f"/cmd_twist_nominal in frame '{frame_id}', not "
                       f"'{BASE_FRAME}': zero twist")
            twist = np.full(6, np.nan)  # the filter refuses it: zero twists while it is the latest
        self._nominal = (twist, sec + nsec * 1e-9)

    def _on_watchdog(self, msg: DiagnosticArray) -> None:
        status = next((s for s in msg.status if s.name == WATCHDOG_NAME), None)
        if status is None:
            return
        fault = _level(status) >= FAULT_LEVEL
        if fault and (self._watchdog is None or not self._watchdog[0]):
            self.get_logger().warning(f"watchdog FAULT: {status.message.replace(chr(10), '; ')}: zero twists")
        self._watchdog = (fault, to_seconds(msg.header.stamp))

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

    def _publish(self, twist: np.ndarray, stamp: tuple[int, int] | None = None) -> None:
        """``stamp``: (sec, nanosec) of the F/T sample the twist answers (the latency from the
        sensor to the command is then readable downstream); the node's clock when None."""
        sec, nsec = stamp if stamp is not None else self.get_clock().now().seconds_nanoseconds()
        try:
            self._pub.publish(encode_stamped6(sec, nsec, BASE_FRAME, [float(v) for v in twist]))
        except Exception:  # rclpy's RCLError once Ctrl-C has shut the context down under this callback
            if self.context.ok():
                raise

    def _decode(self, data: bytes, topic: str):
        """(sec, nanosec, frame_id, six values) of a message's bytes; None (warned) when unreadable."""
        try:
            return decode_stamped6(data)
        except ValueError as exc:
            self._warn(f"undecodable {topic}", f"{topic}: {exc}")
            return None

    def _warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -1e9) > WARN_PERIOD:
            self._warned[key] = now
            self.get_logger().warning(text)


def main(args=None) -> None:
    run_node(AdmittanceController, ap.NODE_NAME, ap.config_yaml, args, make_executor=events_executor)


if __name__ == "__main__":
    main()
