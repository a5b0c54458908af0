"""``bite-transfer bag record | play | info`` against real publishers in other processes.

The fake_hardware node (its own process) publishes; two ``bag record`` commands (plain and
``--compress zstd``, the second ended by SIGINT) and the in-process ``Recorder`` API (with a
``--max-rate``) record at the same time.  The bags are checked with rosbags' reader and with a
second, independent reader (the ``mcap`` package): metadata, schemas, counts, decoded values,
compression.  Then the fake hardware stops and ``bag play`` (the command, and the ``Player``
API at rate 2) republishes to a subscriber in this process: bytes identical, timing kept, the
recorded deadline re-offered (the subscriber requests one).  Bad input exits with status 2.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from bite_transfer_bringup.bag import bagfile
from bite_transfer_bringup.bag.player import Player
from bite_transfer_bringup.bag.recorder import Recorder
from bite_transfer_msgs.msg import FoodGeometry, MouthState
from mcap.reader import make_reader
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosproc import ROOT, process
from sensor_msgs.msg import Image

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

DOMAIN = 47  # this module's own ROS_DOMAIN_ID (no other test module uses it; the fixture checks it is quiet)
ENV = {"ROS_DOMAIN_ID": str(DOMAIN), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
CLI = os.path.join(ROOT, ".venv", "bin", "bite-transfer")
TOPICS = ["/sim/food_geometry", "/sim/mouth_state", "/camera/color/image_raw", "/ft_sensor/raw"]
RECORD_S = 4.0       # [s]
THROTTLE_HZ = 50.0   # [Hz] --max-rate of /ft_sensor/raw in the API recording
FAKE_HARDWARE = [sys.executable, "-m", "bite_transfer_control.nodes.fake_hardware", "--ros-args",
                 "-p", "camera_rate:=2.0", "-p", "camera_width:=320", "-p", "camera_height:=240"]


class Output:
    """The merged output of a :func:`rosproc.process`, read line by line in a thread."""

    def __init__(self, proc: subprocess.Popen):
        self.lines: list[str] = []
        self.thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self.thread.start()

    def _read(self, proc):
        try:
            for line in proc.stdout:
                self.lines.append(line)
        except (ValueError, OSError):  # closed by rosproc.stop
            pass

    def wait_for(self, text: str, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(text in line for line in list(self.lines)):
                return True
            time.sleep(0.05)
        return False

    def text(self) -> str:
        return "".join(self.lines)


def cli(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, **ENV)
    return subprocess.run([CLI, *args], capture_output=True, text=True, env=env, timeout=timeout)


class Graph:
    """rclpy in its own context (domain :data:`DOMAIN`), one node spun in a thread."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = rclpy.create_node("bag_test", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def collect(self, msg_type, topic: str, qos: QoSProfile) -> tuple[list, object]:
        """([(arrival [s since the epoch, the middleware's reception stamp], raw bytes)], the subscription)."""
        got: list = []

        def on_message(data: bytes, info: dict) -> None:
            got.append((info["received_timestamp"] / 1e9, data))
        sub = self.node.create_subscription(msg_type, topic, on_message, qos, raw=True)
        return got, sub

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def graph():
    g = Graph()
    yield g
    g.close()


@pytest.fixture(scope="module")
def bags(graph, tmp_path_factory):
    """{"plain", "zstd", "api": bag directory} recorded at the same time from fake_hardware,
    and the API recorder's counts; the fake hardware is stopped before the tests use them."""
    out = tmp_path_factory.mktemp("bags")
    paths = {k: out / k for k in ("plain", "zstd", "api")}
    time.sleep(1.0)  # discovery: anything already publishing in this domain shows up
    busy = [t for t in TOPICS if graph.node.count_publishers(t)]
    assert not busy, f"ROS_DOMAIN_ID {DOMAIN} is in use by another process (publishers on {busy})"
    with fake_hardware(graph):
        with process([CLI, "bag", "record", "-o", str(paths["plain"]), *TOPICS, "--duration", str(RECORD_S)],
                     env=ENV) as plain, \
             process([CLI, "bag", "record", "-o", str(paths["zstd"]), *TOPICS, "--compress", "zstd"],
                     env=ENV) as zstd:
            outputs = Output(plain), Output(zstd)
            recorder = Recorder(graph.node, paths["api"], ["/ft_sensor/raw", "/sim/mouth_state"],
                                max_rates={"/ft_sensor/raw": THROTTLE_HZ})
            recorder.start()
            for out in outputs:  # the commands start slower than this process (seconds on a loaded machine)
                assert out.wait_for("bite-transfer bag: recording", 60), out.text()
            time.sleep(RECORD_S + 0.5)
            api_counts = recorder.stop()
            api_received = dict(recorder.received)
            os.killpg(zstd.pid, signal.SIGINT)  # ends that recording: the bag must still be closed cleanly
            assert zstd.wait(timeout=20) == 0, outputs[1].text()
            assert plain.wait(timeout=20) == 0, outputs[0].text()
            for out in outputs:
                out.thread.join(timeout=5)
                assert "bite-transfer bag: wrote" in out.text(), out.text()
                assert re.search(r"^\[ *\d+\.\d s\] .*/ft_sensor/raw \d+", out.text(), re.M), out.text()  # progress
    return paths, (api_counts, api_received)


@contextmanager
def fake_hardware(graph: Graph, attempts: int = 2):
    """The fake_hardware node in its own process, once it publishes images.  Started again if it
    dies on the way (its camera child died at start-up now and then on this loaded machine)."""
    failures = []
    for _ in range(attempts):
        with process(FAKE_HARDWARE, env=ENV) as hw:
            images, sub = graph.collect(Image, "/camera/color/image_raw", QoSProfile(depth=2))
            deadline = time.monotonic() + 60.0
            while not images and time.monotonic() < deadline and hw.poll() is None:
                time.sleep(0.1)
            graph.node.destroy_subscription(sub)
            if images:
                yield hw
                return
            failures.append(hw.stdout.read()[-2000:] if hw.poll() is not None else "(no image within 60 s)")
    raise AssertionError("fake_hardware did not publish images:\n" + "\n---\n".join(failures))


def metadata(path: Path) -> dict:
    return yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def raw_messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """{topic: [(timestamp [ns], raw bytes)]} read with rosbags."""
    out: dict[str, list] = {}
    with Reader(path) as reader:
        for conn, t, data in reader.messages():
            out.setdefault(conn.topic, []).append((t, bytes(data)))
    return out


def mcap_messages(path: Path) -> tuple[object, dict[str, list[bytes]]]:
    """(the summary, {topic: [raw bytes]}) read with the mcap package, independently of rosbags."""
    (mcap_file,) = path.glob("*.mcap")
    with mcap_file.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        out: dict[str, list] = {}
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append(message.data)
    return summary, out


# --- record -----------------------------------------------------------------------------------
def test_record_writes_standard_rosbag2_metadata(bags):
    paths, _ = bags
    for kind in ("plain", "zstd"):
        meta = metadata(paths[kind])
        assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
        assert meta["relative_file_paths"] == [f"{kind}.mcap"]
        assert meta["compression_format"] == "" and meta["compression_mode"] == ""  # MCAP chunk compression
        topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
        assert set(topics) == set(TOPICS)
        assert topics["/sim/food_geometry"]["topic_metadata"]["type"] == "bite_transfer_msgs/msg/FoodGeometry"
        assert topics["/camera/color/image_raw"]["topic_metadata"]["type"] == "sensor_msgs/msg/Image"
        counts = {name: t["message_count"] for name, t in topics.items()}
        assert meta["message_count"] == sum(counts.values())
        read = raw_messages(paths[kind])
        assert {t: len(m) for t, m in read.items()} == counts
        assert counts["/sim/food_geometry"] == 1                      # latched, once
        assert counts["/camera/color/image_raw"] >= 3                 # 2 Hz for >= 4 s
        assert counts["/ft_sensor/raw"] >= 100 * RECORD_S             # 500 Hz, best effort, a loaded machine
        qos = {q["reliability"] for q in topics["/ft_sensor/raw"]["topic_metadata"]["offered_qos_profiles"]}
        assert qos == {"best_effort"}
        (mouth_qos,) = topics["/sim/mouth_state"]["topic_metadata"]["offered_qos_profiles"]
        assert mouth_qos["deadline"] == {"sec": 0, "nsec": 100_000_000}  # 5 periods of 50 Hz
        (food_qos,) = topics["/sim/food_geometry"]["topic_metadata"]["offered_qos_profiles"]
        assert food_qos["durability"] == "transient_local" and food_qos["reliability"] == "reliable"
        stamps = [t for m in read.values() for t, _ in m]
        assert meta["duration"]["nanoseconds"] == max(stamps) - min(stamps)
        assert RECORD_S - 1.0 < (max(stamps) - min(stamps)) / 1e9 < RECORD_S + 4.0


def test_recorded_values_decode(bags):
    paths, _ = bags
    msgs = {}
    for m in bagfile.read_messages(paths["plain"]):
        msgs.setdefault(m.topic, []).append(m.msg)
    (food,) = msgs["/sim/food_geometry"]
    assert food.food_type == "carrot" and 1e-6 < food.volume < 1e-4 and len(food.mesh.vertices) > 10
    image = msgs["/camera/color/image_raw"][-1]
    assert (image.width, image.height, image.encoding) == (320, 240, "rgb8")
    assert len(image.data) == 320 * 240 * 3 and np.ptp(image.data) > 0
    wrench = msgs["/ft_sensor/raw"][-1]
    assert wrench.header.frame_id == "ft_sensor" and abs(wrench.wrench.force.z) > 0.1
    mouth = msgs["/sim/mouth_state"][-1]
    assert abs(mouth.width - 0.055) < 1e-9 and abs(mouth.height - 0.045) < 1e-9


def test_an_independent_mcap_reader_reads_the_bags(bags):
    paths, _ = bags
    for kind in ("plain", "zstd"):
        summary, by_mcap = mcap_messages(paths[kind])
        by_rosbags = raw_messages(paths[kind])
        assert {t: len(m) for t, m in by_mcap.items()} == {t: len(m) for t, m in by_rosbags.items()}
        assert by_mcap == {t: [d for _, d in m] for t, m in by_rosbags.items()}  # the same bytes
        schemas = {s.name: s for s in summary.schemas.values()}
        assert {"bite_transfer_msgs/msg/FoodGeometry", "bite_transfer_msgs/msg/MouthState",
                "sensor_msgs/msg/Image", "geometry_msgs/msg/WrenchStamped"} <= set(schemas)
        assert {s.encoding for s in schemas.values()} == {"ros2msg"}
        food_def = schemas["bite_transfer_msgs/msg/FoodGeometry"].data.decode()
        assert food_def.startswith("std_msgs/Header header\n")
        assert "\nMSG: shape_msgs/MeshTriangle\n" in food_def and "\nMSG: builtin_interfaces/Time\n" in food_def
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            offers = yaml.safe_load(channel.metadata["offered_qos_profiles"])  # what ros2 bag play re-offers
            assert offers and {"reliability", "durability", "deadline"} <= set(offers[0])
        assert summary.statistics.message_count == metadata(paths[kind])["message_count"]


def test_zstd_bag_has_compressed_chunks_and_is_smaller(bags):
    paths, _ = bags
    sizes, payload = {}, {}
    for kind in ("plain", "zstd"):
        summary, by_mcap = mcap_messages(paths[kind])
        assert {c.compression for c in summary.chunk_indexes} == ({"zstd"} if kind == "zstd" else {""})
        (f,) = paths[kind].glob("*.mcap")
        sizes[kind] = f.stat().st_size
        payload[kind] = sum(len(d) for m in by_mcap.values() for d in m)
    assert sizes["plain"] > payload["plain"]
    assert sizes["zstd"] < 0.6 * payload["zstd"]           # the rendered images compress well
    assert sizes["zstd"] < 0.6 * sizes["plain"]
    info = bagfile.open_bag(paths["zstd"])
    assert info.compression == "zstd" and info.message_count == metadata(paths["zstd"])["message_count"]
    images = [m.msg for m in bagfile.read_messages(paths["zstd"], ["/camera/color/image_raw"])]
    assert images and all(i.width == 320 for i in images)


def test_max_rate_keeps_at_most_hz_messages_a_second(bags):
    paths, (counts, received) = bags
    read = raw_messages(paths["api"])
    assert {t: len(m) for t, m in read.items()} == counts
    ft = np.array([t for t, _ in read["/ft_sensor/raw"]])
    gaps = np.diff(ft) / 1e9
    assert gaps.min() >= 1.0 / THROTTLE_HZ                   # never two within 1/HZ
    span = (ft[-1] - ft[0]) / 1e9
    assert len(ft) <= THROTTLE_HZ * span + 1
    input_hz = received["/ft_sensor/raw"] / span             # 500 Hz, less on a loaded machine
    assert input_hz > 2 * THROTTLE_HZ
    assert len(ft) >= 0.25 * THROTTLE_HZ * span              # not starved (bursty input on a loaded machine)
    assert counts["/sim/mouth_state"] == received["/sim/mouth_state"] > 0  # not throttled


def test_throttle_passes_one_message_per_period():
    period_ns = int(1e9 / THROTTLE_HZ)
    steady = [i * 2_000_000 for i in range(5000)]            # 500 Hz for 10 s
    throttle = bagfile.Throttle(THROTTLE_HZ)
    kept = [t for t in steady if throttle.accept(t)]
    assert len(kept) == 500 and set(np.diff(kept)) == {period_ns}
    throttle = bagfile.Throttle(THROTTLE_HZ)
    bursts = [b * 100_000_000 + i * 100_000 for b in range(10) for i in range(50)]  # 50 in 5 ms every 100 ms
    kept = [t for t in bursts if throttle.accept(t)]
    assert kept == [b * 100_000_000 for b in range(10)]      # one a burst: the source's rate, never more


def test_info_prints_topics_types_counts_duration(bags):
    paths, _ = bags
    res = cli("bag", "info", str(paths["plain"]))
    assert res.returncode == 0, res.stderr
    meta = metadata(paths["plain"])
    assert "Storage id:        mcap" in res.stdout
    assert f"Messages:          {meta['message_count']}" in res.stdout
    assert f"Duration:          {meta['duration']['nanoseconds'] / 1e9:.9f}s" in res.stdout
    for t in meta["topics_with_message_count"]:
        md = t["topic_metadata"]
        line = next(x for x in res.stdout.splitlines() if f"Topic: {md['name']} " in x)
        assert f"Type: {md['type']} " in line and f"Count: {t['message_count']} " in line


def timeline(arrival: list[float], stamp: list[float]) -> tuple[float, float]:
    """(slope, jitter) of the arrivals [s] against the bag stamps [s]: the slope between the
    medians of the first and the last quarter [s/s] (1/rate when the timing is kept; robust to
    one stall of a loaded machine) and the median absolute deviation from that line [s]."""
    a, s = np.asarray(arrival), np.asarray(stamp) - stamp[0]
    q = max(1, len(a) // 4)
    slope = (np.median(a[-q:]) - np.median(a[:q])) / (np.median(s[-q:]) - np.median(s[:q]))
    intercept = np.median(a - slope * s)
    return float(slope), float(np.median(np.abs(a - (intercept + slope * s))))


# --- play -------------------------------------------------------------------------------------
def test_play_republishes_bytes_with_timing_and_deadline(bags, graph):
    paths, _ = bags
    recorded = raw_messages(paths["plain"])
    mouth_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                           deadline=Duration(seconds=0.5))    # matches only a publisher offering <= 0.5 s
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    mouth, s1 = graph.collect(MouthState, "/sim/mouth_state", mouth_qos)
    food, s2 = graph.collect(FoodGeometry, "/sim/food_geometry", latched)
    try:
        t0 = time.monotonic()
        with process([CLI, "bag", "play", str(paths["plain"]), "--topics", "/sim/mouth_state", "/sim/food_geometry",
                      "--delay", "0.5"], env=ENV) as player:
            offered = []
            while not offered and player.poll() is None and time.monotonic() - t0 < 20:
                offered = [i.qos_profile for i in graph.node.get_publishers_info_by_topic("/sim/mouth_state")]
                time.sleep(0.05)
            assert player.wait(timeout=40) == 0, player.stdout.read()
            out = player.stdout.read()
        time.sleep(0.3)
    finally:
        graph.node.destroy_subscription(s1)
        graph.node.destroy_subscription(s2)
    assert offered and offered[0].deadline.nanoseconds == 100_000_000, offered
    assert offered[0].reliability == ReliabilityPolicy.BEST_EFFORT
    assert "published" in out
    assert [d for _, d in food] == [d for _, d in recorded["/sim/food_geometry"]]
    bag = recorded["/sim/mouth_state"]
    index = {d: i for i, (_, d) in enumerate(bag)}
    got = [(t, index[d]) for t, d in mouth]                  # KeyError: a message that is not in the bag
    assert len(got) >= 0.95 * len(bag)
    assert [i for _, i in got] == sorted({i for _, i in got})  # in order, no duplicates
    slope, jitter = timeline([t for t, _ in got], [bag[i][0] / 1e9 for _, i in got])
    assert abs(slope - 1.0) < 0.03 and jitter < 0.01, (slope, jitter)


def test_player_api_rate_2_halves_the_duration(bags, graph):
    paths, _ = bags
    bag = raw_messages(paths["plain"])["/sim/mouth_state"]
    got, sub = graph.collect(MouthState, "/sim/mouth_state", QoSProfile(depth=100,
                                                                         reliability=ReliabilityPolicy.BEST_EFFORT))
    node = rclpy.create_node("bag_test_player", context=graph.context)
    try:
        player = Player(node, paths["plain"], rate=2.0, topics=["/sim/mouth_state"], delay=0.5)
        assert player.qos["/sim/mouth_state"].deadline_ns == 100_000_000
        counts = player.play()
        player.close()
        time.sleep(0.2)
    finally:
        node.destroy_node()
        graph.node.destroy_subscription(sub)
    assert counts == {"/sim/mouth_state": len(bag)}
    assert len(got) >= 0.95 * len(bag) and all(d in {b for _, b in bag} for _, d in got)
    index = {d: b for b, d in bag}
    slope, jitter = timeline([t for t, _ in got], [index[d] / 1e9 for _, d in got])
    assert abs(slope - 0.5) < 0.015 and jitter < 0.01, (slope, jitter)
    played, recorded = got[-1][0] - got[0][0], (bag[-1][0] - bag[0][0]) / 1e9
    assert abs(played / recorded - 0.5) < 0.05, (played, recorded)


def test_player_stop_ends_a_loop(bags, graph):
    paths, _ = bags
    n = len(raw_messages(paths["plain"])["/sim/mouth_state"])
    node = rclpy.create_node("bag_test_looper", context=graph.context)
    try:
        player = Player(node, paths["plain"], rate=100.0, topics=["/sim/mouth_state"], loop=True,
                        discovery_timeout=0.0)
        result = {}
        thread = threading.Thread(target=lambda: result.update(player.play()), daemon=True)
        thread.start()
        deadline = time.monotonic() + 30.0
        while player.published["/sim/mouth_state"] <= 2 * n and time.monotonic() < deadline:
            time.sleep(0.01)
        player.stop()
        t0 = time.monotonic()
        thread.join(timeout=5.0)
        stopped_after = time.monotonic() - t0
        player.close(ack_timeout=0.0)
    finally:
        node.destroy_node()
    assert not thread.is_alive() and stopped_after < 1.0
    assert result["/sim/mouth_state"] > 2 * n                # looped twice, then stopped


# --- bad input --------------------------------------------------------------------------------
def test_bad_input_exits_2_naming_the_problem(bags, tmp_path):
    paths, _ = bags
    truncated = tmp_path / "truncated"
    shutil.copytree(paths["plain"], truncated)
    (mcap_file,) = truncated.glob("*.mcap")
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[: len(data) // 2])
    (tmp_path / "empty").mkdir()
    bag = str(paths["plain"])
    cases = [
        (["info", str(tmp_path / "missing")], "does not exist"),
        (["info", str(tmp_path / "empty")], "no metadata.yaml"),
        (["info", str(truncated)], "truncated"),
        (["play", str(truncated)], "truncated"),
        (["play", bag, "--topics", "/nope"], "no topic '/nope'"),
        (["play", bag, "--rate", "0"], "--rate"),
        (["play", bag, "--rate", "nan"], "--rate"),
        (["play", bag, "--rate", "101"], "--rate"),
        (["play", bag, "--delay", "-1"], "--delay"),
        (["play", bag, "--delay", "61"], "--delay"),
        (["record", "-o", str(tmp_path / "r1"), "/a", "--max-rate", "/a=abc"], "--max-rate"),
        (["record", "-o", str(tmp_path / "r2"), "/a", "--max-rate", "/a=0"], "--max-rate"),
        (["record", "-o", str(tmp_path / "r3"), "/a", "--max-rate", "/b=5"], "/b"),
        (["record", "-o", str(tmp_path / "r4")], "no topics"),
        (["record", "-o", str(tmp_path / "r5"), "/never_published", "--wait", "1"], "/never_published did not appear"),
    ]
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(lambda c: cli("bag", *c[0]), cases))
    for (args, expected), res in zip(cases, results):
        assert res.returncode == 2, (args, res.returncode, res.stderr)
        assert "bite-transfer bag: " in res.stderr and expected in res.stderr, (args, res.stderr)
        assert "Traceback" not in res.stderr, (args, res.stderr)
    assert not (tmp_path / "r5").exists() and not (tmp_path / "r1").exists()
