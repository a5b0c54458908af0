"""Play a rosbag2 bag back (``bite-transfer bag play``), in-process usable.

The serialized messages are published as they are (``publisher.publish(bytes)``) on the bag's
timeline, which starts at the bag's start (plus ``start_offset`` [s]) and runs ``rate`` times as
fast as recorded.  Each topic is offered the QoS its recorded publishers offered
(:func:`~.bagfile.playback_qos`: reliability, durability, depth, and the deadline when one was
offered, so that a subscriber requesting a deadline still matches).  Before the first message
:meth:`Player.play` waits until every publisher has a subscriber, at most
``discovery_timeout`` [s], so that discovery completes, then ``delay`` [s] more
(``ros2 bag play --delay``): a publisher sees its subscriber before that subscriber has matched
the publisher, and a best-effort subscriber drops what arrives in between.

    player = Player(node, "bag_dir", rate=2.0, topics=["/sim/mouth_state"])
    counts = player.play()    # blocks; player.stop() from another thread (or a signal) ends it
    player.close()            # destroys its publishers: not while an executor spins ``node``

The player needs no executor; give it a node that no executor spins in another thread, since a
publisher destroyed under a spinning executor races its wait set (rclpy's InvalidHandle ends the
executor's thread).

With ``clock`` [Hz] (``ros2 bag play --clock``) it also publishes /clock (rosgraph_msgs/Clock) on
the bag's timeline, from before the first message on: nodes run with ``use_sim_time`` then see the
recording's time, so that stamps in the bag are as fresh to them as they were when recorded.
"""

from __future__ import annotations

import itertools
import os
import threading
import time
from collections.abc import Sequence

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from bite_transfer_bringup.bag.bagfile import (
    BagError,
    check_rate,
    check_seconds,
    open_bag,
    playback_qos,
    read_messages,
    topic_name,
)
from bite_transfer_bringup.bag.recorder import message_class, rclpy_qos

ACK_TIMEOUT = 1.0  # [s] how long :meth:`Player.close` waits for reliable subscribers to acknowledge
MAX_DELAY = 60.0   # [s] the longest pause before playing


class Player:
    """Publishes the messages of the bag ``bag_dir`` (only ``topics`` if given) through ``node``.

    ``rate``: the speed factor, in (0, 100]; ``loop``: start over at the end until stopped;
    ``start_offset`` [s]: skip the bag's first seconds; ``discovery_timeout`` [s]: the longest
    wait for subscribers before the first message; ``delay`` [s]: a pause after that wait, in
    [0, MAX_DELAY] (each loop, as ``ros2 bag play --delay``).  BagError for a bad bag, an
    unknown topic, a bad rate, offset or delay.  The publishers are created here (discovery
    starts at once); ``node`` needs no spinning to publish."""

    def __init__(self, node: Node, bag_dir: str | os.PathLike, rate: float = 1.0, topics: Sequence[str] | None = None,
                 loop: bool = False, start_offset: float = 0.0, discovery_timeout: float = 2.0, clock: float = 0.0,
                 delay: float = 0.0):
        self.node = node
        self.bag_dir = bag_dir
        self.info = open_bag(bag_dir)
        self.rate = check_rate(rate)
        self.loop = bool(loop)
        self.start_offset = check_seconds(start_offset, "--start-offset") or 0.0
        if self.info.message_count and self.start_offset > self.info.duration_s:
            raise BagError(f"--start-offset {self.start_offset:g} s is past the bag's end "
                           f"({self.info.duration_s:.3f} s)")
        self.discovery_timeout = float(discovery_timeout)
        self.delay = check_seconds(delay, "--delay") or 0.0
        if self.delay > MAX_DELAY:
            raise BagError(f"--delay: at most {MAX_DELAY:g} s, got {self.delay:g}")
        chosen = self.info.topics if topics is None else [self.info.topic(topic_name(t)) for t in topics]
        self.topics = [t.name for t in chosen]
        self.qos = {t.name: playback_qos(t.offered_qos) for t in chosen}
        self.publishers = {t.name: node.create_publisher(message_class(t.msgtype), t.name, rclpy_qos(self.qos[t.name]))
                           for t in chosen}
        self.published = dict.fromkeys(self.topics, 0)  # messages published per topic
        self.position_s = 0.0                           # [s] bag time played, from the bag's start
        self.waiting = False                            # waiting for subscribers (before the first message)
        self._stop = threading.Event()
        if not (clock == 0.0 or 1.0 <= clock <= 1000.0):
            raise BagError(f"--clock: a rate in [1, 1000] Hz (0: no /clock), got {clock!r}")
        self.clock_rate = float(clock)
        self._clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(depth=10)) if clock else None
        self._timeline: tuple[float, int] | None = None  # (monotonic origin, bag ns at it) while playing

    def bag_time_ns(self) -> int:
        """The bag time [ns] the playback is at now (the start while waiting for subscribers)."""
        if self._timeline is None:
            return self.info.start_ns + int(self.start_offset * 1e9)
        t0, origin_ns = self._timeline
        return origin_ns + int((time.monotonic() - t0) * self.rate * 1e9)

    def _publish_clock(self) -> None:
        period = 1.0 / self.clock_rate
        while not self._stop.wait(period):
            ns = self.bag_time_ns()
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
            self._clock_pub.publish(msg)

    def wait_for_subscribers(self, timeout: float | None = None) -> bool:
        """Wait until every publisher has a subscriber (True), at most ``timeout`` [s] (False)."""
        deadline = time.monotonic() + (self.discovery_timeout if timeout is None else timeout)
        while not self._stop.is_set():
            if all(p.get_subscription_count() > 0 for p in self.publishers.values()):
                return True
            if time.monotonic() >= deadline:
                return False
            self._stop.wait(0.02)
        return False

    def play(self) -> dict[str, int]:
        """Publish on the bag's timeline (scaled by 1/rate) until the end (or forever with
        ``loop``) or :meth:`stop`; {topic: messages published}."""
        if not self.publishers:
            return {}
        ticker = None
        if self._clock_pub is not None:
            ticker = threading.Thread(target=self._publish_clock, daemon=True)
            ticker.start()
        try:
            return self._play()
        finally:
            if ticker is not None:
                self._stop.set()
                ticker.join(1.0)

    def _play(self) -> dict[str, int]:
        self.waiting = True
        self.wait_for_subscribers()
        self.waiting = False
        origin_ns = self.info.start_ns + int(self.start_offset * 1e9)
        while not self._stop.is_set():
            if self.delay and self._stop.wait(self.delay):
                break
            messages = read_messages(self.bag_dir, self.topics, self.start_offset, decode=False)
            first = next(messages, None)  # the bag is opened before the clock starts
            t0 = time.monotonic()
            self._timeline = (t0, origin_ns)
            for m in itertools.chain([first] if first is not None else [], messages):
                delay = t0 + (m.timestamp_ns - origin_ns) / 1e9 / self.rate - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    break
                if self._stop.is_set():
                    break
                self.publishers[m.topic].publish(m.data)
                self.published[m.topic] += 1
                self.position_s = (m.timestamp_ns - self.info.start_ns) / 1e9
            messages.close()
            if not self.loop:
                break
        return dict(self.published)

    def stop(self) -> None:
        """End :meth:`play` (from another thread or a signal handler)."""
        self._stop.set()

    def close(self, ack_timeout: float = ACK_TIMEOUT) -> None:
        """Wait (at most ``ack_timeout`` [s]) for reliable subscribers to acknowledge what was
        published, then destroy the publishers."""
        for name, pub in self.publishers.items():
            if self.qos[name].reliable and pub.get_subscription_count() > 0:
                pub.wait_for_all_acked(Duration(nanoseconds=int(ack_timeout * 1e9)))
            self.node.destroy_publisher(pub)
        self.publishers = {}
        if self._clock_pub is not None:
            self.node.destroy_publisher(self._clock_pub)
            self._clock_pub = None
