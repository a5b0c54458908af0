"""``bite-transfer bag record | play | info``: rosbag2 (MCAP) bags without rosbag2.

    bite-transfer bag record -o DIR [TOPIC ...] [--all] [--duration S] [--max-rate TOPIC=HZ ...]
                             [--compress zstd] [--wait S]
    bite-transfer bag play DIR [--rate R] [--topics T ...] [--loop] [--start-offset S] [--delay S] [--clock HZ]
    bite-transfer bag info DIR

Progress goes to stderr once a second; SIGINT/SIGTERM (or ``--duration``) end a recording
cleanly (bag closed, metadata written) and stop a playback.  Exit codes: 0 done, 2 bad input
("bite-transfer bag: ..." on stderr: a missing or invalid bag, an unknown topic, a bad rate, a
topic to record that never appeared).
"""

from __future__ import annotations

import argparse
import datetime
import signal
import sys
import threading
import time

from bite_transfer_core.ros.main import try_shutdown

from bite_transfer_bringup.bag.bagfile import (
    COMPRESSIONS,
    BagError,
    BagInfo,
    check_rate,
    check_seconds,
    open_bag,
    parse_max_rates,
    topic_name,
)

EXIT_OK, EXIT_BAD_INPUT = 0, 2
PROGRESS_PERIOD = 1.0  # [s]


def format_size(n: int) -> str:
    """``n`` bytes in B, KiB, MiB or GiB."""
    for unit in ("B", "KiB", "MiB"):
        if n < 1024:
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n:.1f} GiB"


def format_info(info: BagInfo) -> str:
    """``info`` as ``ros2 bag info`` prints it."""
    def stamp(ns: int) -> str:
        dt = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.UTC)
        return f"{dt:%b %d %Y %H:%M:%S}.{ns % 1_000_000_000:09d} ({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})"

    width = max((len(t.name) for t in info.topics), default=0)
    tw = max((len(t.msgtype) for t in info.topics), default=0)
    lines = [f"Files:             {', '.join(info.files)}",
             f"Bag size:          {format_size(info.size_bytes)}",
             f"Storage id:        {info.storage}" + (f" ({info.compression}-compressed chunks)"
                                                     if info.compression else ""),
             f"ROS Distro:        {info.ros_distro}",
             f"Duration:          {info.duration_s:.9f}s",
             f"Start:             {stamp(info.start_ns)}",
             f"End:               {stamp(info.end_ns)}",
             f"Messages:          {info.message_count}"]
    for i, t in enumerate(info.topics):
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{head}Topic: {t.name:<{width}} | Type: {t.msgtype:<{tw}} | Count: {t.count} | "
                     f"Serialization Format: {t.serialization_format}")
    if not info.topics:
        lines.append("Topic information: ")
    return "\n".join(lines)


def _err(msg: str) -> None:
    print(f"bite-transfer bag: {msg}", file=sys.stderr, flush=True)


def _counts_line(counts: dict[str, int]) -> str:
    return ", ".join(f"{t} {n}" for t, n in sorted(counts.items())) or "no topics yet"


class _Signals:
    """SIGINT/SIGTERM call ``on_signal`` (instead of raising KeyboardInterrupt); restored on exit."""

    def __init__(self, on_signal):
        self.on_signal = on_signal
        self.received: int | None = None
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, _frame):
        self.received = signum
        self.on_signal()

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False


def _init_rclpy():
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # our handlers close the bag first
    return rclpy


def record(args: argparse.Namespace) -> int:
    topics = [topic_name(t) for t in args.topics]
    if args.all and topics:
        raise BagError("give topics or --all, not both")
    if not args.all and not topics:
        raise BagError("no topics to record: name them or give --all")
    max_rates = parse_max_rates(args.max_rate)
    duration = check_seconds(args.duration, "--duration")
    wait_s = check_seconds(args.wait, "--wait")
    rclpy = _init_rclpy()
    from rclpy.executors import SingleThreadedExecutor

    from bite_transfer_bringup.bag.recorder import Recorder

    stop = threading.Event()
    node = rclpy.create_node("bite_transfer_bag_recorder")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    recorder = None
    try:
        recorder = Recorder(node, args.output, None if args.all else topics, max_rates=max_rates,
                            compress=args.compress, wait_s=wait_s)
        with _Signals(stop.set):
            recorder.start()
            print(f"bite-transfer bag: recording {'all topics' if args.all else ', '.join(topics)} into "
                  f"{args.output}" + (f" for {duration:g} s" if duration else "") + " (Ctrl-C stops)",
                  file=sys.stderr, flush=True)
            t0 = time.monotonic()
            next_report = t0 + PROGRESS_PERIOD
            while not stop.is_set():
                now = time.monotonic()
                if duration is not None and now - t0 >= duration:
                    break
                executor.spin_once(timeout_sec=0.05)
                if now >= next_report:
                    print(f"[{now - t0:6.1f} s] {_counts_line(recorder.counts())}", file=sys.stderr, flush=True)
                    next_report += PROGRESS_PERIOD
            counts = recorder.stop()
    finally:
        if recorder is not None:
            recorder.stop()
        executor.shutdown()
        node.destroy_node()
        try_shutdown()
    total = sum(counts.values())
    print(f"bite-transfer bag: wrote {total} messages to {args.output}: {_counts_line(counts)}",
          file=sys.stderr, flush=True)
    return EXIT_OK


def play(args: argparse.Namespace) -> int:
    rate = check_rate(args.rate)
    offset = check_seconds(args.start_offset, "--start-offset") or 0.0
    open_bag(args.bag)  # bad bags fail before rclpy starts
    rclpy = _init_rclpy()
    from bite_transfer_bringup.bag.player import Player

    node = rclpy.create_node("bite_transfer_bag_player")
    player = None
    done = threading.Event()
    try:
        player = Player(node, args.bag, rate=rate, topics=args.topics, loop=args.loop, start_offset=offset,
                        clock=args.clock, delay=args.delay)

        def report():
            t0 = time.monotonic()
            while not done.wait(PROGRESS_PERIOD):
                state = ("waiting for subscribers" if player.waiting else
                         f"bag time {player.position_s:.1f}/{player.info.duration_s:.1f} s")
                print(f"[{time.monotonic() - t0:6.1f} s] {state}: {_counts_line(player.published)}",
                      file=sys.stderr, flush=True)

        reporter = threading.Thread(target=report, daemon=True)
        print(f"bite-transfer bag: playing {args.bag} ({', '.join(player.topics)}) at rate {rate:g}"
              + (", looping" if args.loop else ""), file=sys.stderr, flush=True)
        with _Signals(player.stop):
            reporter.start()
            counts = player.play()
        done.set()
        player.close()
    finally:
        done.set()
        node.destroy_node()
        try_shutdown()
    print(f"bite-transfer bag: published {sum(counts.values())} messages: {_counts_line(counts)}",
          file=sys.stderr, flush=True)
    return EXIT_OK


def info(args: argparse.Namespace) -> int:
    print(format_info(open_bag(args.bag)))
    return EXIT_OK


class BagVerb:
    """The ``bag`` verb: ``record``, ``play`` and ``info`` sub-commands."""

    description = "record, play and inspect rosbag2 (MCAP) bags (like `ros2 bag`)"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.epilog = ("Exit codes: 0 done, 2 bad input (a missing or invalid bag, an unknown topic, a bad rate,\n"
                         "a topic to record that never appeared).")
        sub = parser.add_subparsers(dest="bag_command", required=True, metavar="<command>")
        rec = sub.add_parser("record", help="record topics into a new bag (MCAP, rosbag2 version 9)",
                             description="Record live topics into a new rosbag2 bag (MCAP storage). --max-rate "
                                         "is a deviation from ros2 bag (topic_tools throttle semantics).")
        rec.add_argument("-o", "--output", required=True, metavar="DIR", help="the bag directory (must not exist)")
        rec.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record")
        rec.add_argument("-a", "--all", action="store_true", help="record every visible topic, new ones too")
        rec.add_argument("-d", "--duration", type=float, metavar="S", help="stop after S seconds")
        rec.add_argument("--max-rate", action="extend", nargs="+", metavar="TOPIC=HZ",
                         help="keep at most HZ messages a second of TOPIC (give topics before this option)")
        rec.add_argument("--compress", choices=COMPRESSIONS, help="zstd-compressed MCAP chunks")
        rec.add_argument("--wait", type=float, default=5.0, metavar="S",
                         help="how long to wait for a named topic to appear [s] (default 5)")
        pl = sub.add_parser("play", help="publish a bag's messages with their original timing",
                            description="Republish a bag's serialized messages on its timeline, with the "
                                        "recorded publishers' QoS.")
        pl.add_argument("bag", metavar="DIR")
        pl.add_argument("-r", "--rate", type=float, default=1.0, metavar="R", help="speed factor in (0, 100]")
        pl.add_argument("--topics", nargs="+", metavar="T", help="play only these topics")
        pl.add_argument("-l", "--loop", action="store_true", help="start over at the end until interrupted")
        pl.add_argument("--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds")
        pl.add_argument("-d", "--delay", type=float, default=0.0, metavar="S",
                        help="wait S seconds after discovery before playing, each loop (default 0; at most 60)")
        pl.add_argument("--clock", type=float, default=0.0, metavar="HZ", help="also publish /clock on the bag's "
                        "timeline at HZ (for nodes with use_sim_time, as `ros2 bag play --clock`)")
        inf = sub.add_parser("info", help="topics, types, counts and duration of a bag")
        inf.add_argument("bag", metavar="DIR")

    def main(self, args: argparse.Namespace) -> int:
        try:
            return {"record": record, "play": play, "info": info}[args.bag_command](args)
        except BagError as exc:
            _err(str(exc))
            return EXIT_BAD_INPUT
