"""rosbag2 MCAP bags with the ``rosbags`` library: no rclpy here (usable from scripts and notebooks).

* the typestore: ``Stores.ROS2_JAZZY`` (never LATEST: that is Kilted) plus the workspace's
  messages (``bite_transfer_msgs``, and any other installed package's ``msg/*.msg`` on demand),
  so that bags carry the standard type names, full ``ros2msg`` definitions and RIHS01 hashes;
* :class:`BagWriter`: a rosbag2 version 9 MCAP bag being written (optionally with
  zstd-compressed chunks), :func:`open_bag` (validated metadata, :class:`BagInfo`),
  :func:`read_messages` (raw CDR and decoded messages);
* the QoS choices: :func:`subscription_qos` (what the recorder requests from the live
  publishers) and :func:`playback_qos` (what the player offers from the recorded offers);
* :class:`Throttle` (``--max-rate``) and the input checks, which raise :class:`BagError`.

Times are integer nanoseconds (``*_ns``, since the epoch for stamps) or float seconds (``*_s``).
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePath

import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosReliability, QosTime
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

ROSBAG2_VERSION = 9
MSG_PACKAGES = ("bite_transfer_msgs",)   # registered up front; others are loaded when a bag needs them
COMPRESSIONS = ("zstd",)
MAX_PLAY_RATE = 100.0                    # [1] the largest --rate accepted
MAX_THROTTLE_HZ = 100_000.0              # [Hz] the largest --max-rate accepted
RECORD_DEPTH = 100                       # keep-last depth of the recorder's subscriptions
PLAY_DEPTH = 10                          # offered depth where the recording does not know it (DDS does not tell)
INFINITE_NS = 2**63 - 1                  # rmw's infinite duration [ns]
MCAP_MAGIC = b"\x89MCAP0\r\n"


class BagError(ValueError):
    """A bad bag or a bad request (a missing directory, a truncated file, an unknown topic,
    an invalid rate): the message names the problem; the command exits with status 2."""


class TopicNotFound(BagError):
    """A topic to record did not appear in the graph within the wait."""


# --- the typestore ----------------------------------------------------------------------------
_TYPESTORE: Typestore | None = None
_TYPESTORE_LOCK = threading.Lock()


def _share_dirs(package: str) -> list[Path]:
    """The installed ``share/<package>`` folder (ament index), or none."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        return [Path(get_package_share_directory(package))]
    except PackageNotFoundError:
        return []


def _referenced(fielddesc) -> Iterator[str]:
    """Message type names a rosbags field description refers to (nested sequences and arrays)."""
    if isinstance(fielddesc, str):
        if "/" in fielddesc:
            yield fielddesc
    elif isinstance(fielddesc, tuple):
        for item in fielddesc:
            yield from _referenced(item)


def _register_from_share(store: Typestore, msgtype: str) -> None:
    """Register ``pkg/msg/Type`` and its missing dependencies from the installed .msg files."""
    pending, found = [msgtype], {}
    while pending:
        name = pending.pop()
        if name in store.fielddefs or name in found:
            continue
        pkg, kind, typ = (name.split("/") + ["", ""])[:3]
        path = next((d / kind / f"{typ}.msg" for d in _share_dirs(pkg) if (d / kind / f"{typ}.msg").is_file()), None)
        if kind != "msg" or path is None:
            raise BagError(f"unknown message type '{name}': no {pkg}/{kind}/{typ}.msg is installed")
        types = get_types_from_msg(path.read_text(), name)
        found.update(types)
        for _consts, fields in types.values():
            pending.extend(_referenced(tuple(desc for _n, desc in fields)))
    store.register(found)


def typestore() -> Typestore:
    """The shared typestore: ``Stores.ROS2_JAZZY`` with the messages of :data:`MSG_PACKAGES`."""
    global _TYPESTORE
    with _TYPESTORE_LOCK:
        if _TYPESTORE is None:
            store = get_typestore(Stores.ROS2_JAZZY)
            types = {}
            for pkg in MSG_PACKAGES:
                for share in _share_dirs(pkg):
                    for f in sorted((share / "msg").glob("*.msg")):
                        types.update(get_types_from_msg(f.read_text(), f"{pkg}/msg/{f.stem}"))
            store.register(types)
            _TYPESTORE = store
        return _TYPESTORE


def ensure_type(msgtype: str) -> Typestore:
    """The typestore, with ``msgtype`` (``pkg/msg/Type``) registered; BagError if it is unknown."""
    store = typestore()
    if msgtype not in store.fielddefs:
        with _TYPESTORE_LOCK:
            _register_from_share(store, msgtype)
    return store


# --- QoS --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class QosChoice:
    """A QoS profile independent of rclpy (the recorder and player build theirs from it).

    ``depth``: keep-last depth (ignored when ``keep_all``); ``deadline_ns``: 0 for none."""

    reliable: bool = True
    transient_local: bool = False
    depth: int = PLAY_DEPTH
    keep_all: bool = False
    deadline_ns: int = 0


def time_to_ns(t: QosTime) -> int:
    """A rosbags QosTime in ns; 0 (unset) and every spelling of infinity give 0 ("none")."""
    if t.sec >= 2**31 - 1 or t.sec * 1_000_000_000 + t.nsec >= INFINITE_NS:
        return 0
    return int(t.sec) * 1_000_000_000 + int(t.nsec)


def ns_to_time(ns: int) -> QosTime:
    """ns -> QosTime; rmw's infinity is written as rosbag2 writes it (sec 9223372036, nsec 854775807)."""
    ns = min(int(ns), INFINITE_NS)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def subscription_qos(offers: Sequence[Qos], depth: int = RECORD_DEPTH) -> QosChoice:
    """What the recorder requests from publishers offering ``offers``: best effort if any of them
    is best effort, transient local only if all are, and never a deadline (a subscription that
    requests one does not match a publisher that offers none)."""
    best_effort = any(q.reliability == QosReliability.BEST_EFFORT for q in offers)
    latched = bool(offers) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offers)
    return QosChoice(reliable=not best_effort, transient_local=latched, depth=depth)


def playback_qos(offers: Sequence[Qos]) -> QosChoice:
    """What the player offers for a topic whose publishers offered ``offers`` when it was recorded.

    Reliable only if every recorded publisher was (as rosbag2 adapts them), transient local only
    if every one was, the smallest deadline any of them offered (a subscriber that matched one of
    them matches it), keep-all only if every one was, and the largest known depth (DDS discovery
    does not carry history and depth: unknown gives 1 for a latched topic, :data:`PLAY_DEPTH`
    otherwise).  No offers (a bag from elsewhere): reliable, volatile, depth :data:`PLAY_DEPTH`."""
    if not offers:
        return QosChoice()
    reliable = all(q.reliability != QosReliability.BEST_EFFORT for q in offers)
    latched = all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offers)
    deadlines = [d for d in (time_to_ns(q.deadline) for q in offers) if d > 0]
    known = [q.depth for q in offers if q.depth > 0 and q.history == QosHistory.KEEP_LAST]
    keep_all = all(q.history == QosHistory.KEEP_ALL for q in offers)
    depth = max(known) if known else (1 if latched else PLAY_DEPTH)
    return QosChoice(reliable=reliable, transient_local=latched, depth=depth, keep_all=keep_all,
                     deadline_ns=min(deadlines) if deadlines else 0)


# --- input checks and throttling --------------------------------------------------------------
def topic_name(name: str) -> str:
    """``name`` as an absolute topic name (``chatter`` -> ``/chatter``)."""
    name = name.strip()
    if not name or any(c.isspace() for c in name):
        raise BagError(f"invalid topic name {name!r}")
    return name if name.startswith("/") else "/" + name


def check_rate(rate: float) -> float:
    """The playback rate factor, finite in (0, :data:`MAX_PLAY_RATE`]."""
    if not isinstance(rate, int | float) or not math.isfinite(rate) or not 0.0 < rate <= MAX_PLAY_RATE:
        raise BagError(f"--rate must be a finite number in (0, {MAX_PLAY_RATE:g}], got {rate}")
    return float(rate)


def check_seconds(value: float | None, name: str) -> float | None:
    """A duration or offset [s]: None, or finite and >= 0."""
    if value is not None and (not math.isfinite(value) or value < 0.0):
        raise BagError(f"{name} must be a finite number of seconds >= 0, got {value}")
    return value


def parse_max_rates(items: Sequence[str] | None) -> dict[str, float]:
    """``["/topic=HZ", ...]`` -> {topic: Hz}; each HZ finite in (0, :data:`MAX_THROTTLE_HZ`]."""
    out: dict[str, float] = {}
    for item in items or ():
        topic, sep, hz_text = item.rpartition("=")
        if not sep or not topic:
            raise BagError(f"--max-rate expects TOPIC=HZ, got {item!r}")
        try:
            hz = float(hz_text)
        except ValueError:
            raise BagError(f"--max-rate {item!r}: {hz_text!r} is not a number") from None
        if not math.isfinite(hz) or not 0.0 < hz <= MAX_THROTTLE_HZ:
            raise BagError(f"--max-rate {item!r}: HZ must be a finite number in (0, {MAX_THROTTLE_HZ:g}]")
        out[topic_name(topic)] = hz
    return out


@dataclass
class Throttle:
    """At most ``hz`` messages a second, like topic_tools throttle: a message passes when at least
    1/hz [s] has gone by since the last one that passed.  ``hz`` [Hz]; times [ns]."""

    hz: float
    last_ns: int | None = None

    def accept(self, t_ns: int) -> bool:
        if self.last_ns is not None and (t_ns - self.last_ns) * self.hz < 1e9:
            return False
        self.last_ns = t_ns
        return True


# --- writing ----------------------------------------------------------------------------------
class BagWriter:
    """A rosbag2 version 9 MCAP bag being written at ``path`` (a directory that must not exist).

    ``compress="zstd"``: zstd-compressed MCAP chunks (rosbags' storage compression: the
    metadata's ``compression_format``/``compression_mode`` stay empty, as ros2 bag leaves them
    for MCAP chunk compression).  Thread-safe: topics are added and messages written from any
    thread; :meth:`close` writes the summary and ``metadata.yaml``."""

    def __init__(self, path: str | os.PathLike, compress: str | None = None):
        if compress is not None and compress not in COMPRESSIONS:
            raise BagError(f"--compress must be one of {', '.join(COMPRESSIONS)}, got {compress!r}")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"output '{self.path}' exists already; choose a new directory")
        if not self.path.parent.is_dir():
            raise BagError(f"the parent directory of '{self.path}' does not exist")
        self._lock = threading.Lock()
        self._writer = Writer(self.path, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compress == "zstd":
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._writer.open()
        except WriterError as exc:
            raise BagError(f"cannot write '{self.path}': {exc}") from None
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.closed = False

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        """Add ``topic`` of ``msgtype`` (``pkg/msg/Type``) with the publishers' offered QoS."""
        store = ensure_type(msgtype)
        with self._lock:
            if topic in self._connections or self.closed:
                return
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=store, serialization_format="cdr", offered_qos_profiles=list(offered_qos))
            self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write one serialized (CDR) message received at ``timestamp_ns`` [ns since the epoch]."""
        with self._lock:
            if self.closed:
                return
            self._writer.write(self._connections[topic], int(timestamp_ns), data)
            self.counts[topic] += 1

    def close(self) -> dict[str, int]:
        """Close the bag (summary, metadata.yaml); {topic: messages written}.  Idempotent."""
        with self._lock:
            if not self.closed:
                self.closed = True
                self._writer.close()
            return dict(self.counts)


# --- reading ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: name, type (``pkg/msg/Type``), message count, serialization format
    and the offered QoS profiles of the publishers it was recorded from."""

    name: str
    msgtype: str
    count: int
    serialization_format: str = "cdr"
    offered_qos: tuple[Qos, ...] = ()


@dataclass(frozen=True)
class BagInfo:
    """What ``bag info`` shows.  ``start_ns``/``end_ns`` [ns since the epoch], ``duration_s`` [s],
    ``size_bytes`` the storage files' total; ``compression``: the chunks' compression (MCAP)."""

    path: Path
    version: int
    storage: str
    files: tuple[str, ...]
    size_bytes: int
    start_ns: int
    end_ns: int
    message_count: int
    ros_distro: str
    compression: str
    topics: tuple[BagTopic, ...] = field(default=())

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    def topic(self, name: str) -> BagTopic:
        for t in self.topics:
            if t.name == name:
                return t
        raise BagError(f"the bag has no topic '{name}' (it has {', '.join(t.name for t in self.topics) or 'none'})")


@dataclass(frozen=True)
class BagMessage:
    """One message of a bag: ``timestamp_ns`` [ns since the epoch, when it was received],
    ``data`` the serialized CDR bytes, ``msg`` the rosbags-decoded message (None unless asked)."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes
    msg: object | None = None


def _check_mcap(path: Path) -> None:
    """BagError unless ``path`` starts and ends with the MCAP magic (a truncated file has no footer)."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(len(MCAP_MAGIC))
        f.seek(max(0, size - len(MCAP_MAGIC)))
        tail = f.read()
    if head != MCAP_MAGIC:
        raise BagError(f"'{path}' is not an MCAP file")
    if size < 2 * len(MCAP_MAGIC) or tail != MCAP_MAGIC:
        raise BagError(f"'{path}' is truncated or incomplete (no MCAP footer: was the recording killed "
                       f"or the file cut?)")


def _mcap_compression(path: Path) -> str:
    """The chunk compression of a whole MCAP file ('' for none), from its summary."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except (McapError, ValueError, OSError) as exc:
        raise BagError(f"'{path}' is not a valid MCAP file: {exc}") from None
    names = {c.compression for c in summary.chunk_indexes} if summary else set()
    return ",".join(sorted(n for n in names if n))


def _opened(path: str | os.PathLike) -> tuple[Reader, dict]:
    """(an open rosbags Reader, the metadata.yaml dict) of a validated bag directory; the caller
    closes the reader.  BagError names what is wrong."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"no bag at '{p}': the directory does not exist")
    if not p.is_dir():
        raise BagError(f"'{p}' is not a bag directory (a rosbag2 bag is a directory with metadata.yaml)")
    if not (p / "metadata.yaml").is_file():
        raise BagError(f"'{p}' has no metadata.yaml: not a rosbag2 bag")
    try:
        meta = yaml.safe_load((p / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        files = [PurePath(f).name for f in meta["relative_file_paths"]]
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(f"'{p / 'metadata.yaml'}' is not rosbag2 metadata: {exc!r}") from None
    for f in files:
        if not (p / f).is_file():
            raise BagError(f"the bag '{p}' lacks its storage file '{f}' (named in metadata.yaml)")
        if f.endswith(".mcap"):
            _check_mcap(p / f)
    reader = Reader(p)
    try:
        reader.open()
    except (ReaderError, KeyError, TypeError, ValueError, OSError) as exc:
        raise BagError(f"cannot read the bag '{p}': {exc}") from None
    return reader, meta


def open_bag(path: str | os.PathLike) -> BagInfo:
    """The validated :class:`BagInfo` of the bag directory ``path``; BagError names what is wrong
    (a missing directory or metadata.yaml, a missing, truncated or corrupt storage file)."""
    p = Path(path)
    reader, meta = _opened(p)
    try:
        files = tuple(PurePath(f).name for f in meta["relative_file_paths"])
        compression = ",".join(sorted({_mcap_compression(p / f) for f in files if f.endswith(".mcap")} - {""}))
        topics = tuple(BagTopic(c.topic, c.msgtype, c.msgcount, c.ext.serialization_format,
                                tuple(c.ext.offered_qos_profiles)) for c in reader.connections)
        count = reader.message_count
        return BagInfo(path=p, version=int(meta.get("version", 0)), storage=str(meta.get("storage_identifier", "")),
                       files=files, size_bytes=sum((p / f).stat().st_size for f in files),
                       start_ns=reader.start_time if count else 0, end_ns=reader.end_time - 1 if count else 0,
                       message_count=count, ros_distro=reader.ros_distro or "", compression=compression,
                       topics=topics)
    finally:
        reader.close()


def read_messages(path: str | os.PathLike, topics: Sequence[str] | None = None, start_offset_s: float = 0.0,
                  decode: bool = True) -> Iterator[BagMessage]:
    """The messages of the bag at ``path`` in time order: only ``topics`` (all if None), from
    ``start_offset_s`` [s] after the bag's start, decoded with the typestore when ``decode``.
    BagError at once for a bad bag or a topic it lacks; a storage file that turns out corrupt
    while iterating raises BagError too."""
    info = open_bag(path)
    wanted = None if topics is None else {info.topic(topic_name(t)).name for t in topics}
    offset_s = check_seconds(start_offset_s, "--start-offset") or 0.0
    start = info.start_ns + int(offset_s * 1e9) if offset_s else None
    reader, _meta = _opened(path)
    try:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        store = typestore() if decode else None
        for c in conns if store is not None else ():
            if c.msgtype not in store.fielddefs:
                types = _types_from_schema(c.msgdef.data, c.msgtype) if c.msgdef.data else {}
                if c.msgtype not in types:
                    ensure_type(c.msgtype)
                    continue
                with _TYPESTORE_LOCK:  # the bag's own definitions (of types installed nowhere here)
                    store.register({k: v for k, v in types.items() if k not in store.fielddefs})
    except BaseException:
        reader.close()
        raise
    return _iterate(reader, conns, start, store, path)


def _iterate(reader: Reader, conns: list, start: int | None, store: Typestore | None,
             path: str | os.PathLike) -> Iterator[BagMessage]:
    try:
        for conn, t_ns, raw in reader.messages(connections=conns, start=start):
            data = bytes(raw)
            msg = store.deserialize_cdr(data, conn.msgtype) if store is not None else None
            yield BagMessage(conn.topic, conn.msgtype, t_ns, data, msg)
    except (ReaderError, ValueError, OSError) as exc:
        raise BagError(f"cannot read the bag '{path}': {exc}") from None
    finally:
        reader.close()


def _types_from_schema(msgdef: str, msgtype: str) -> dict:
    """rosbags types from a bag's ros2msg schema (the type, then each dependency after a line of
    ``=`` and a ``MSG: pkg/Type`` header)."""
    types: dict = {}
    name, lines = msgtype, []
    for line in msgdef.splitlines() + ["=" * 80]:
        if line.startswith("=" * 10):
            if name and lines:
                types.update(get_types_from_msg("\n".join(lines), name))
            name, lines = None, []
        elif name is None and line.startswith("MSG: "):
            dep = line[5:].strip()
            name = dep if dep.count("/") == 2 else dep.replace("/", "/msg/", 1)
        else:
            lines.append(line)
    return types
