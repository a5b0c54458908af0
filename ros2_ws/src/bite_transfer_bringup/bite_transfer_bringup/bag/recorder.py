"""Record live topics into a rosbag2 MCAP bag (``bite-transfer bag record``), in-process usable.

Each topic is subscribed with ``raw=True``: the serialized CDR bytes are written as they arrive
(no deserialize/serialize round trip), stamped with the middleware's reception time [ns since
the epoch].  Its type comes from the live graph, its QoS from the publishers' offers
(:func:`~.bagfile.subscription_qos`: best effort if any publisher is, transient local if all
are, never a deadline), and those offers are recorded in the bag (``offered_qos_profiles``) so
that play can re-offer them.  ``max_rates`` throttles topics like topic_tools throttle (a
deviation from ros2 bag, which has no such option).

    recorder = Recorder(node, "out_bag", ["/ee_pose", "/sim/food_geometry"], max_rates={"/ee_pose": 10.0})
    recorder.start()          # waits (bounded) for the topics; the caller's executor spins ``node``
    ...
    counts = recorder.stop()  # {topic: messages written}; the bag is closed
"""

from __future__ import annotations

import importlib
import os
import threading
import time
from collections.abc import Sequence

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability

from bite_transfer_bringup.bag.bagfile import (
    BagError,
    BagWriter,
    QosChoice,
    Throttle,
    TopicNotFound,
    ns_to_time,
    subscription_qos,
    topic_name,
)

DISCOVERY_PERIOD = 1.0  # [s] how often ``all_topics`` looks for new topics


def message_class(msgtype: str):
    """The Python class of ``pkg/msg/Type`` (importlib; BagError if the package is not installed)."""
    pkg, kind, typ = (msgtype.split("/") + ["", ""])[:3]
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), typ)
    except (ImportError, AttributeError, ValueError):
        raise BagError(f"message type '{msgtype}' has no Python class here (is {pkg} installed?)") from None


def _duration_ns(d: Duration) -> int:
    return int(d.nanoseconds)


def offered_qos(node: Node, topic: str) -> list[Qos]:
    """The QoS profiles the publishers of ``topic`` offer (rosbags Qos), as discovery reports
    them (DDS does not carry history and depth: they read UNKNOWN / 0, as in ros2 bag's bags)."""
    out = []
    for info in node.get_publishers_info_by_topic(topic):
        q = info.qos_profile
        out.append(Qos(
            QosHistory.__members__.get(q.history.name, QosHistory.UNKNOWN), int(q.depth),
            QosReliability.__members__.get(q.reliability.name, QosReliability.UNKNOWN),
            QosDurability.__members__.get(q.durability.name, QosDurability.UNKNOWN),
            ns_to_time(_duration_ns(q.deadline)), ns_to_time(_duration_ns(q.lifespan)),
            QosLiveliness.__members__.get(q.liveliness.name, QosLiveliness.UNKNOWN),
            ns_to_time(_duration_ns(q.liveliness_lease_duration)),
            bool(q.avoid_ros_namespace_conventions)))
    return out


def rclpy_qos(choice: QosChoice) -> QoSProfile:
    """The rclpy profile of a :class:`~.bagfile.QosChoice` (a deadline only when it has one)."""
    kwargs = {}
    if choice.deadline_ns > 0:
        kwargs["deadline"] = Duration(nanoseconds=choice.deadline_ns)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if choice.keep_all else HistoryPolicy.KEEP_LAST, depth=max(1, choice.depth),
        reliability=ReliabilityPolicy.RELIABLE if choice.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if choice.transient_local else DurabilityPolicy.VOLATILE,
        **kwargs)


class Recorder:
    """Records ``topics`` (None or empty: every visible topic, new ones included) of the graph
    ``node`` sees into a new bag directory ``out_dir``.

    ``max_rates``: {topic: Hz} kept at most (topic_tools throttle); ``compress``: None or "zstd"
    (compressed MCAP chunks); ``wait_s`` [s]: how long :meth:`start` waits for a named topic to
    appear.  The caller spins ``node`` (any executor; callbacks may run in several threads)."""

    def __init__(self, node: Node, out_dir: str | os.PathLike, topics: Sequence[str] | None,
                 max_rates: dict[str, float] | None = None, compress: str | None = None, wait_s: float = 5.0):
        self.node = node
        self.out_dir = out_dir
        self.topics = [topic_name(t) for t in topics or ()]
        self.all_topics = not self.topics
        self.max_rates = {topic_name(t): float(hz) for t, hz in (max_rates or {}).items()}
        if not self.all_topics and (extra := sorted(set(self.max_rates) - set(self.topics))):
            raise BagError(f"--max-rate names {', '.join(extra)}, which is not recorded")
        if os.path.exists(out_dir):
            raise BagError(f"output '{out_dir}' exists already; choose a new directory")
        self.compress = compress
        self.wait_s = float(wait_s)
        self._writer: BagWriter | None = None
        self._subs: dict[str, object] = {}
        self._throttles = {t: Throttle(hz) for t, hz in self.max_rates.items()}
        self._lock = threading.Lock()
        self._timer = None
        self.received: dict[str, int] = {}   # messages received per topic (before throttling)
        self._final: dict[str, int] = {}

    # --- graph --------------------------------------------------------------------------------
    def _graph_types(self) -> dict[str, list[str]]:
        return dict(self.node.get_topic_names_and_types())

    def _wait_for_topics(self) -> dict[str, str]:
        """{topic: type} of the named topics, once every one has a publisher; TopicNotFound after ``wait_s``."""
        deadline = time.monotonic() + self.wait_s
        while True:
            graph = self._graph_types()
            ready = {t: graph[t] for t in self.topics if graph.get(t) and self.node.count_publishers(t) > 0}
            if len(ready) == len(self.topics):
                break
            if time.monotonic() >= deadline:
                missing = [t for t in self.topics if t not in ready]
                raise TopicNotFound(f"topic{'s' if len(missing) > 1 else ''} {', '.join(missing)} did not appear "
                                    f"within {self.wait_s:g} s (no publisher in ROS_DOMAIN_ID "
                                    f"{os.environ.get('ROS_DOMAIN_ID', '0')})")
            time.sleep(0.05)
        out = {}
        for t, types in ready.items():
            if len(types) > 1:
                raise BagError(f"topic {t} has several types ({', '.join(types)}); record it alone when it has one")
            out[t] = types[0]
        return out

    def _discover(self) -> None:
        """``all_topics``: subscribe the visible topics that have publishers and no subscription yet."""
        for t, types in self._graph_types().items():
            if t in self._subs or topic_or_service_is_hidden(t) or len(types) != 1:
                continue
            if self.node.count_publishers(t) == 0:
                continue
            try:
                self._subscribe(t, types[0])
            except BagError as exc:
                self.node.get_logger().warning(f"not recording {t}: {exc}")
                self._subs[t] = None

    # --- recording ----------------------------------------------------------------------------
    def _subscribe(self, topic: str, msgtype: str) -> None:
        cls = message_class(msgtype)
        offers = offered_qos(self.node, topic)
        with self._lock:
            if self._writer is None or topic in self._subs:
                return
            self._writer.add_topic(topic, msgtype, offers)
            self.received[topic] = 0
            self._subs[topic] = self.node.create_subscription(
                cls, topic, self._callback(topic), rclpy_qos(subscription_qos(offers)), raw=True)

    def _callback(self, topic: str):
        throttle = self._throttles.get(topic)

        def on_message(data: bytes, info) -> None:
            t_ns = int(info.get("received_timestamp", 0)) if isinstance(info, dict) else 0
            if t_ns <= 0:
                t_ns = time.time_ns()
            with self._lock:
                writer = self._writer
                if writer is None:
                    return
                self.received[topic] = self.received.get(topic, 0) + 1
                if throttle is not None and not throttle.accept(t_ns):
                    return
            writer.write(topic, t_ns, data)
        return on_message

    def start(self) -> None:
        """Wait (at most ``wait_s``) for the named topics, create the bag and subscribe.

        Raises TopicNotFound (a named topic never appeared), BagError (output exists, bad type)."""
        found = {} if self.all_topics else self._wait_for_topics()
        self._writer = BagWriter(self.out_dir, compress=self.compress)
        try:
            for t, typ in found.items():
                self._subscribe(t, typ)
            if self.all_topics:
                self._discover()
                self._timer = self.node.create_timer(DISCOVERY_PERIOD, self._discover)
        except BaseException:
            self.stop()
            raise

    def counts(self) -> dict[str, int]:
        """{topic: messages written so far}."""
        with self._lock:
            return dict(self._writer.counts) if self._writer is not None else {}

    def stop(self) -> dict[str, int]:
        """Unsubscribe, close the bag (summary and metadata.yaml); {topic: messages written}.  Idempotent."""
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._timer = None
        with self._lock:
            writer, self._writer = self._writer, None
            subs, self._subs = self._subs, {}
        for sub in subs.values():
            if sub is not None:
                self.node.destroy_subscription(sub)
        if writer is None:
            return dict(self._final)
        self._final = writer.close()
        return dict(self._final)
