"""The QoS profiles of the project's streams (house style 3), defined once.

* sensor streams and high-rate commands: best effort, KEEP_LAST (a newer sample supersedes a
  lost one; a reliable 500 Hz writer costs its process about 60 us more per message here, in
  Fast DDS's acknowledgement traffic, and a late resend is worse than none for a command);
* latched state: reliable, transient local, depth 1;
* a deadline on the streams whose staleness matters (F/T, mouth), offered by the publisher too
  (a subscription that requests a deadline gets nothing from a publisher that offers none).
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

# Camera images: reliable, depth 2, as the RealSense driver's default.  A 640x480 frame (0.9-1.2 MB)
# exceeds Fast DDS's shared-memory segment and goes over UDP in fragments; best effort then lost 6-14
# of 30 frames here.
IMAGES = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)


def best_effort(depth: int, deadline: float | None = None) -> QoSProfile:
    """Best effort, KEEP_LAST ``depth``, with a ``deadline`` [s] if given."""
    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
    if deadline is not None:
        qos.deadline = Duration(seconds=deadline)
    return qos


def command(depth: int = 5) -> QoSProfile:
    """/cmd_twist and /cmd_twist_nominal (500 Hz, each message supersedes the last): best effort;
    the fake hardware's command timeout stops the arm when the stream dies."""
    return best_effort(depth)
