"""watchdog: the safety watchdog (issue 11 item 4; ARCHITECTURE.md "Node graph"), a thin shell over
bite_transfer_control/watchdog.py.

    bite-transfer run bite_transfer_control watchdog [--ros-args --params-file config/watchdog.yaml]
    python -m bite_transfer_control.nodes.watchdog --print-config   # the default parameters

In: /ft_sensor/raw and /ft_sensor/compensated (WrenchStamped, best effort, a 50 ms deadline
requested: the publishers offer 10 ms), /mouth_state (MouthState, best effort depth 1, no
deadline requested, so that the fake hardware's /sim/mouth_state, which offers none, can be
remapped onto it), /cmd_twist (TwistStamped, best effort), /transfer_active (Bool, reliable +
transient local depth 1: the mouth is required while true).  Out: /watchdog/status
(DiagnosticArray, reliable depth 10, offered deadline 2 / rate) at ``rate`` and at once after an
e-stop or reset: one DiagnosticStatus "watchdog", level OK / WARN / ERROR (= FAULT), message one
line per cause, values "faults" (comma-separated codes) then the figures (force [N], torque
[N m], ages [s]).  Services: /watchdog/estop and /watchdog/reset (std_srvs/Trigger; a reset
answers success false with the causes while one remains).

Staleness is judged on arrival times on a monotonic clock (a stream's own stamps cannot show
that it stopped); the checks run on a steady-clock timer, so they go on under use_sim_time
whatever /clock does.  rclpy runs a ready timer before ready subscriptions, so after a stall of
this process (a tick more than 2.5 periods after the previous one) the check waits one tick for
the readings queued meanwhile (once in a row: a starved watchdog still checks every other tick).
Parameters: watchdog_params.SCHEMA; a change of a limit applies at the next check.
"""

from __future__ import annotations

import time

from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.cdr import decode_stamped6
from bite_transfer_core.ros.main import events_executor, run_node
from bite_transfer_core.ros.polling import PolledSubscription
from bite_transfer_core.ros.qos import LATCHED, best_effort
from bite_transfer_msgs.msg import MouthState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from bite_transfer_control import watchdog_params as wp
from bite_transfer_control.watchdog import FAULT, OK, WARN, Watchdog, WatchdogStatus

MOUTH_DEADLINE = 0.5  # [s] requested of /mouth_state (>= what its publishers offer)
FT_DEADLINE = 0.05  # [s] requested of the F/T streams (>= the 10 ms their publishers offer)
STALL_PERIODS = 2.5  # a tick later than this many periods after the previous one: this process stalled
LEVELS = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, FAULT: DiagnosticStatus.ERROR}
POLL_DEPTH = 50  # messages kept between two ticks (500 Hz x 5 ms = 2.5; room for a stall of 100 ms)


def status_msg(status: WatchdogStatus, stamp, extra: dict) -> DiagnosticArray:
    """The /watchdog/status message of ``status`` (extra: more figures, e.g. missed deadlines)."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    s = DiagnosticStatus(level=LEVELS[status.level], name=wp.NODE_NAME, hardware_id="bite_transfer",
                         message=status.message)
    values = [KeyValue(key="faults", value=",".join(status.faults))]
    for key, v in {**status.values, **extra}.items():
        values.append(KeyValue(key=key, value=f"{v:.4f}" if isinstance(v, float) else str(v)))
    s.values = values
    msg.status = [s]
    return msg


class WatchdogNode(Node):
    def __init__(self, **kwargs):
        super().__init__(wp.NODE_NAME, **kwargs)
        values = ros_params.declare(self, wp.SCHEMA)  # ValueError: the reason
        self.watchdog = Watchdog(wp.build(values))
        self.add_on_set_parameters_callback(ros_params.on_set_callback(self, wp.SCHEMA, wp.build))
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._missed: dict = {}  # (deadline events need an executor; the polled streams have none)
        self._last_level = None
        self._period = 1.0 / values["rate"]
        self._last_tick, self._deferred = time.monotonic(), False
        self._pub = self.create_publisher(DiagnosticArray, "/watchdog/status",
                                          best_effort(10, 2.0 / values["rate"]))
        # the three 500 Hz streams are drained at every tick (core ros/polling.py) rather than one
        # executor callback per message: a fifth of a core less, and a punctual heartbeat
        # (their bytes: core ros/cdr.py)
        self._raw = PolledSubscription(self, WrenchStamped, "/ft_sensor/raw", best_effort(POLL_DEPTH, FT_DEADLINE),
                                       raw=True)
        self._compensated = PolledSubscription(self, WrenchStamped, "/ft_sensor/compensated",
                                               best_effort(POLL_DEPTH, FT_DEADLINE), raw=True)
        self._cmds = PolledSubscription(self, TwistStamped, "/cmd_twist", best_effort(POLL_DEPTH), raw=True)
        # a deadline requested of the mouth (the trackers offer theirs: static_mouth 2 periods,
        # the fake hardware 5); each miss is counted in the status ("mouth deadline missed")
        self.create_subscription(MouthState, "/mouth_state", self._on_mouth, best_effort(1, MOUTH_DEADLINE),
                                 event_callbacks=SubscriptionEventCallbacks(deadline=self._on_mouth_deadline))
        self.create_subscription(Bool, "/transfer_active", self._on_transfer, LATCHED)
        self.create_service(Trigger, "/watchdog/estop", self._on_estop)
        self.create_service(Trigger, "/watchdog/reset", self._on_reset)
        self._timer = self.create_timer(1.0 / values["rate"], self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        p = self.watchdog.params
        self.get_logger().info(f"watching at {values['rate']:g} Hz: force {p.max_force:g} N, torque "
                               f"{p.max_torque:g} N m, F/T timeout {p.ft_timeout * 1e3:g} ms")

    # --- in -----------------------------------------------------------------------------
    def _drain(self, now: float) -> None:
        """Feed the watchdog every F/T sample and command that came since the last tick."""
        for stream, feed in ((self._raw, self.watchdog.on_ft), (self._compensated, self.watchdog.on_ft_compensated),
                             (self._cmds, self.watchdog.on_cmd)):
            for data, arrival in stream.take_timed():
                try:
                    values = decode_stamped6(data)[3]
                except ValueError:
                    values = (float("nan"),) * 6  # bytes it cannot read: an invalid reading
                feed(values, min(arrival, now))

    def _on_mouth_deadline(self, event) -> None:
        self._missed["mouth deadline missed"] = event.total_count

    def _on_mouth(self, msg: MouthState) -> None:
        self.watchdog.on_mouth(msg.detected, time.monotonic())

    def _on_transfer(self, msg: Bool) -> None:
        self.watchdog.on_transfer(msg.data)
        self.get_logger().info(f"transfer {'active: the mouth is required' if msg.data else 'ended'}")

    def _apply_parameters(self, _params) -> None:
        self.watchdog.params = wp.build(ros_params.current_values(self, wp.SCHEMA))

    # --- out ----------------------------------------------------------------------------
    def _tick(self) -> None:
        now = time.monotonic()
        self._drain(now)
        stalled = now - self._last_tick > STALL_PERIODS * self._period
        self._last_tick = now
        if stalled and not self._deferred:
            # This process was not scheduled for a while: rclpy runs ready timers before ready
            # subscriptions, so the readings queued meanwhile are still untaken and the check would
            # call a live stream stale.  Let them in first: check at the next tick (once in a row).
            self._deferred = True
            return
        self._deferred = False
        status = self.watchdog.check(now)
        try:
            self._pub.publish(status_msg(status, self.get_clock().now().to_msg(), self._missed))
        except Exception:  # rclpy's RCLError once Ctrl-C has shut the context down under this tick
            if self.context.ok():
                raise
            return
        if status.level != self._last_level:  # rclpy: one severity per call site
            self._last_level = status.level
            text = f"{status.level}: {status.message.replace(chr(10), '; ')}"
            if status.level == FAULT:
                self.get_logger().error(text)
            elif status.level == WARN:
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)

    def _publish_now(self) -> None:
        self._last_tick = time.monotonic()  # a service runs after the subscriptions: the streams are current
        self._tick()

    def _on_estop(self, _request, response: Trigger.Response) -> Trigger.Response:
        self.watchdog.estop("e-stop called on /watchdog/estop")
        self._publish_now()
        response.success, response.message = True, "e-stop latched: the arm stops; /watchdog/reset releases it"
        return response

    def _on_reset(self, _request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self.watchdog.reset(time.monotonic())
        self._publish_now()
        if response.success:
            self.get_logger().info(response.message)
        else:
            self.get_logger().warning(response.message)
        return response


def main(args=None) -> None:
    run_node(WatchdogNode, wp.NODE_NAME, wp.config_yaml, args, make_executor=events_executor)


if __name__ == "__main__":
    main()
