"""Subscriptions that a node drains from its own timer instead of one executor callback per message.

rclpy costs about 0.1 ms of Python per message callback (the wait set, a task, a coroutine), which
for a node watching three 500 Hz streams is a fifth of a core; on two shared cores that is what
made the watchdog's heartbeat late.  A :class:`PolledSubscription` lives on a private node that no
executor spins: DDS keeps the messages in the reader's history (KEEP_LAST ``depth``), and
``take_all()`` takes what is there (a few microseconds each), e.g. at every tick of a 200 Hz timer;
``take_timed()`` also gives each message's arrival (DDS's reception time), so a node that drains
late still judges a stream's freshness by when its messages came.
It uses rclpy's subscription handle (``take_message``, the call the executor itself makes;
rclpy 7.1.6, Jazzy).
"""

from __future__ import annotations

import time

from rclpy.qos import QoSProfile


class PolledSubscription:
    """``topic`` of ``msg_type`` on a private node of ``context``'s, taken with ``take_all()``."""

    def __init__(self, node, msg_type, topic: str, qos: QoSProfile, event_callbacks=None, raw: bool = False):
        """``raw``: take the serialized bytes (see ros/cdr.py) instead of message objects."""
        import rclpy

        self._node = rclpy.create_node(f"{node.get_name()}_poll_{topic.strip('/').replace('/', '_')}",
                                       namespace=node.get_namespace(), context=node.context,
                                       start_parameter_services=False, enable_rosout=False)
        kwargs = {"event_callbacks": event_callbacks} if event_callbacks is not None else {}
        self._sub = self._node.create_subscription(msg_type, topic, lambda _m: None, qos, raw=raw, **kwargs)
        self.msg_type = msg_type

    def take_all(self, limit: int = 1000) -> list:
        """Every message waiting now (oldest first), at most ``limit``."""
        out = []
        sub = self._sub
        with sub.handle:
            for _ in range(limit):
                info = sub.handle.take_message(sub.msg_type, sub.raw)
                if info is None:
                    break
                out.append(info[0])
        return out

    def take_timed(self, limit: int = 1000) -> list[tuple[object, float]]:
        """Every message waiting now (oldest first) with its arrival [s, time.monotonic()]."""
        out = []
        sub = self._sub
        offset = time.monotonic() - time.time()
        with sub.handle:
            for _ in range(limit):
                info = sub.handle.take_message(sub.msg_type, sub.raw)
                if info is None:
                    break
                received = info[1].get("received_timestamp") or time.time_ns()
                out.append((info[0], received * 1e-9 + offset))
        return out

    def destroy(self) -> None:
        self._node.destroy_node()
