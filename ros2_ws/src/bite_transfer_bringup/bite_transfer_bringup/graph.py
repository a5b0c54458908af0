"""The node graph file of ``bite-transfer bringup`` (config/feeding_graph.yaml): load, check, argv.

rclpy-free.  A graph file is YAML (the format is documented in the default file's header):

    ready_timeout: 90.0            # [s] every node up within this (optional, default 60)
    stop_timeout: 8.0              # [s] after SIGINT, SIGKILL for what still runs (optional, default 8)
    nodes:
      - name: fake_hardware        # the ROS node name (-r __node:=name); unique
        package: bite_transfer_control
        executable: fake_hardware  # as `ros2 run <package> <executable>` takes them
        parameter_files: ["$(find-pkg-share bite_transfer_control)/config/fake_hardware.yaml"]
        parameters: {camera_rate: 5.0, head_motion_amplitude: [0.0, 0.01, 0.005]}
        remappings: {/mouth_state: /sim/mouth_state}
        realtime: 45               # SCHED_FIFO priority 1-99 (optional)
        nice: 10                   # or a niceness under the normal policy, -20..19 (optional; not with realtime)
        env: {RCUTILS_LOGGING_BUFFERED_STREAM: "1"}   # (optional) added to the node's environment
        enabled: true              # (optional) false: left out, as if not in the file

:func:`parse_graph` checks the structure (no look-ups: every field's type, unknown keys, duplicate
names, priorities); :func:`resolve_graph` selects nodes (``only``/``exclude``), applies overrides,
finds each executable through the ament index as ``ros2 run`` does (api/nodes.py), resolves
``$(find-pkg-share <pkg>)`` and relative paths and checks the parameter files exist;
:func:`load_graph` does both.  Every problem is a ``ValueError`` that names the file and the field
(``feeding_graph.yaml: nodes[2] (watchdog).realtime: ...``).  :meth:`NodeSpec.argv` is the command
line of one node: ``<executable path> --ros-args --params-file F ... -p k:=v ... -r a:=b ...
-r __node:=name``, with every value written so that rcl reads it with its type (floats always with
a decimal point or exponent, strings quoted, a list of ints and floats as floats).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

from bite_transfer_bringup.api import nodes as node_index

DEFAULT_READY_TIMEOUT = 60.0  # [s]
DEFAULT_STOP_TIMEOUT = 8.0  # [s]
TOP_KEYS = ("ready_timeout", "stop_timeout", "nodes")
NODE_KEYS = ("name", "package", "executable", "parameter_files", "parameters", "remappings", "realtime",
             "nice", "env", "enabled")
NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
FIND_PKG_SHARE = re.compile(r"\$\(find-pkg-share\s+([^)\s]+)\s*\)")
SET_RE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\.([^:=\s]+):=(.*)\Z", re.S)

Scalar = bool | int | float | str


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph.  ``parameter_files`` as written in the file; ``path`` (the executable)
    and ``parameter_paths`` (the files, absolute) are filled by :func:`resolve_graph`."""

    name: str
    package: str
    executable: str
    parameter_files: tuple[str, ...] = ()
    parameters: dict[str, Any] = field(default_factory=dict)
    remappings: tuple[tuple[str, str], ...] = ()
    realtime: int | None = None  # SCHED_FIFO priority [1, 99]; None: the normal policy
    nice: int = 0  # niceness under the normal policy [-20, 19] (background work: planning, fitting)
    env: dict[str, str] = field(default_factory=dict)
    enabled: bool = True
    path: str = ""
    parameter_paths: tuple[str, ...] = ()

    @property
    def namespace(self) -> str:
        """The node's namespace: a ``__ns`` remapping's, else ``/``."""
        ns = dict(self.remappings).get("__ns", "/")
        return ns if ns.startswith("/") else "/" + ns

    def ros_args(self) -> list[str]:
        """``--ros-args --params-file F ... -p k:=v ... -r a:=b ... -r __node:=name``."""
        out = ["--ros-args"]
        for f in self.parameter_paths or self.parameter_files:
            out += ["--params-file", f]
        for k, v in self.parameters.items():
            out += ["-p", f"{k}:={render_value(v)}"]
        for a, b in self.remappings:
            out += ["-r", f"{a}:={b}"]
        return out + ["-r", f"__node:={self.name}"]

    def argv(self) -> list[str]:
        """The node's command line (after :func:`resolve_graph`)."""
        if not self.path:
            raise ValueError(f"node '{self.name}' is not resolved (resolve_graph finds its executable)")
        return [self.path, *self.ros_args()]


@dataclass(frozen=True)
class GraphSpec:
    """A graph file: its path, timeouts [s] and the enabled nodes in file order."""

    source: str
    ready_timeout: float = DEFAULT_READY_TIMEOUT
    stop_timeout: float = DEFAULT_STOP_TIMEOUT
    nodes: tuple[NodeSpec, ...] = ()

    @property
    def names(self) -> list[str]:
        return [n.name for n in self.nodes]

    def node(self, name: str) -> NodeSpec:
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(name)


# --- values -----------------------------------------------------------------------------------

def _quote(s: str) -> str:
    return "'" + s.replace("'", "''") + "'"


def _scalar(v: Scalar, as_float: bool = False) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int) and not as_float:
        return str(v)
    if isinstance(v, (int, float)):
        f = float(v)
        if math.isnan(f):
            return ".nan"
        if math.isinf(f):
            return ".inf" if f > 0 else "-.inf"
        return repr(f)  # '5.0', '0.01', '1e-05': rcl reads a double
    return _quote(v)


def render_value(v: Any) -> str:
    """A parameter value as ``-p name:=<this>`` takes it: rcl parses it as YAML and types it
    from its text, so floats keep their point, strings are quoted, and a list mixing ints and
    floats is written as floats (a ROS array has one type)."""
    if isinstance(v, (list, tuple)):
        as_float = any(isinstance(x, float) for x in v)
        return "[" + ", ".join(_scalar(x, as_float) for x in v) + "]"
    return _scalar(v)


def check_value(v: Any, where: str) -> Any:
    """``v`` if it is a ROS parameter value (bool, int, float, str, or a non-empty list of one
    kind: numbers, bools or strings); else ValueError naming ``where``."""
    if isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, (list, tuple)):
        if not v:
            raise ValueError(f"{where}: an empty list has no ROS parameter type")
        kinds = {"bool" if isinstance(x, bool) else "number" if isinstance(x, (int, float))
                 else "str" if isinstance(x, str) else type(x).__name__ for x in v}
        if len(kinds) != 1 or not kinds <= {"bool", "number", "str"}:
            raise ValueError(f"{where}: a list must hold numbers, bools or strings, one kind (got {sorted(kinds)})")
        return list(v)
    raise ValueError(f"{where}: {type(v).__name__} {v!r} is not a ROS parameter value")


def _flatten(params: Mapping, where: str, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in params.items():
        if not isinstance(k, str) or not k:
            raise ValueError(f"{where}: parameter name {k!r} is not a string")
        name = prefix + k
        if isinstance(v, Mapping):
            out.update(_flatten(v, where, name + "."))
        else:
            out[name] = check_value(v, f"{where}.{name}")
    return out


def parse_set(text: str) -> tuple[str, str, Any]:
    """``node.param:=value`` (the ``--set`` option) -> (node, param, value); the value is read as
    YAML (``5.0`` a float, ``[0.0, 1.0]`` a list, ``'5'`` a string)."""
    m = SET_RE.match(text)
    if not m:
        raise ValueError(f"--set {text!r}: expected node.param:=value")
    try:
        value = yaml.safe_load(m.group(3)) if m.group(3).strip() else ""
    except yaml.YAMLError as exc:
        raise ValueError(f"--set {text!r}: the value is not YAML: {exc}") from None
    return m.group(1), m.group(2), check_value(value, f"--set {m.group(1)}.{m.group(2)}")


def parse_sets(items: Iterable[str]) -> dict[str, dict[str, Any]]:
    """Several ``--set`` strings as ``{node: {param: value}}`` (the later wins)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        node, param, value = parse_set(item)
        out.setdefault(node, {})[param] = value
    return out


# --- the file ---------------------------------------------------------------------------------

def _number(v: Any, where: str, lo: float = 0.0) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= lo:
        raise ValueError(f"{where}: expected a number > {lo:g}, got {v!r}")
    return float(v)


def _strings(v: Any, where: str) -> tuple[str, ...]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not all(isinstance(x, str) and x for x in v):
        raise ValueError(f"{where}: expected a list of paths, got {v!r}")
    return tuple(v)


def _node(raw: Any, i: int, src: str) -> NodeSpec:
    where = f"{src}: nodes[{i}]"
    if not isinstance(raw, Mapping):
        raise ValueError(f"{where}: expected a mapping with name, package, executable, got {raw!r}")
    name = raw.get("name")
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise ValueError(f"{where}.name: expected a ROS node name (letters, digits, _), got {name!r}")
    where = f"{where} ({name})"
    unknown = sorted(str(k) for k in raw if k not in NODE_KEYS)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; known: {list(NODE_KEYS)}")
    for key in ("package", "executable"):
        if not isinstance(raw.get(key), str) or not raw[key]:
            raise ValueError(f"{where}.{key}: missing (expected a name as `ros2 run` takes it)")
    params = raw.get("parameters") or {}
    if not isinstance(params, Mapping):
        raise ValueError(f"{where}.parameters: expected a mapping name: value, got {params!r}")
    remaps = raw.get("remappings") or {}
    if not isinstance(remaps, Mapping) or not all(isinstance(a, str) and isinstance(b, str) and a and b
                                                  for a, b in remaps.items()):
        raise ValueError(f"{where}.remappings: expected a mapping from: to (names), got {remaps!r}")
    if "__node" in remaps:
        raise ValueError(f"{where}.remappings: __node is the node's name: set `name` instead")
    prio = raw.get("realtime")
    if prio is not None and (isinstance(prio, bool) or not isinstance(prio, int) or not 1 <= prio <= 99):
        raise ValueError(f"{where}.realtime: expected a SCHED_FIFO priority, an integer in [1, 99], got {prio!r}")
    nice = raw.get("nice", 0)
    if isinstance(nice, bool) or not isinstance(nice, int) or not -20 <= nice <= 19:
        raise ValueError(f"{where}.nice: expected a niceness, an integer in [-20, 19], got {nice!r}")
    if nice and prio is not None:
        raise ValueError(f"{where}.nice: a node with a realtime priority runs under SCHED_FIFO, where nice has no "
                         "effect: give one of the two")
    env = raw.get("env") or {}
    if not isinstance(env, Mapping) or not all(isinstance(k, str) and k and isinstance(v, (str, int, float))
                                               and not isinstance(v, bool) for k, v in env.items()):
        raise ValueError(f"{where}.env: expected a mapping NAME: value (strings), got {env!r}")
    enabled = raw.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ValueError(f"{where}.enabled: expected true or false, got {enabled!r}")
    return NodeSpec(name=name, package=raw["package"], executable=raw["executable"],
                    parameter_files=_strings(raw.get("parameter_files") or [], f"{where}.parameter_files"),
                    parameters=_flatten(params, f"{where}.parameters"),
                    remappings=tuple(remaps.items()), realtime=prio, nice=nice,
                    env={k: str(v) for k, v in env.items()}, enabled=enabled)


def parse_graph(path: str | os.PathLike) -> GraphSpec:
    """The graph file's structure, checked (no look-ups); only enabled nodes.  ValueError names
    the file and the field."""
    src = os.path.abspath(os.fspath(path))
    try:
        with open(src, encoding="utf-8") as f:
            raw = yaml.safe_load(f)
    except OSError as exc:
        raise ValueError(f"{src}: cannot read the graph file: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{src}: not YAML: {exc}") from None
    if not isinstance(raw, Mapping):
        raise ValueError(f"{src}: expected a mapping with `nodes:`, got {type(raw).__name__}")
    unknown = sorted(str(k) for k in raw if k not in TOP_KEYS)
    if unknown:
        raise ValueError(f"{src}: unknown key(s) {unknown}; known: {list(TOP_KEYS)}")
    ready = _number(raw.get("ready_timeout", DEFAULT_READY_TIMEOUT), f"{src}: ready_timeout")
    stop = _number(raw.get("stop_timeout", DEFAULT_STOP_TIMEOUT), f"{src}: stop_timeout")
    items = raw.get("nodes")
    if not isinstance(items, list) or not items:
        raise ValueError(f"{src}: nodes: expected a non-empty list of nodes")
    specs = [_node(item, i, src) for i, item in enumerate(items)]
    seen: dict[str, int] = {}
    for i, s in enumerate(specs):
        if s.name in seen:
            raise ValueError(f"{src}: nodes[{i}].name: duplicate node name '{s.name}' (also nodes[{seen[s.name]}])")
        seen[s.name] = i
    return GraphSpec(source=src, ready_timeout=ready, stop_timeout=stop,
                     nodes=tuple(s for s in specs if s.enabled))


def resolve_path(text: str, base_dir: str) -> str:
    """``$(find-pkg-share pkg)`` replaced by the package's share folder, ``~`` expanded, a relative
    path taken relative to ``base_dir``.  ValueError for an unknown package or substitution."""
    def share(m: re.Match) -> str:
        try:
            return get_package_share_directory(m.group(1))
        except PackageNotFoundError:
            raise ValueError(f"$(find-pkg-share {m.group(1)}): unknown package") from None
    out = FIND_PKG_SHARE.sub(share, text)
    if "$(" in out:
        raise ValueError(f"{text!r}: unsupported substitution (only $(find-pkg-share <package>))")
    out = os.path.expanduser(out)
    return os.path.normpath(out if os.path.isabs(out) else os.path.join(base_dir, out))


def _key_matches(key: str, fqn: str) -> bool:
    """A parameter file's top-level key (``name``, ``/ns/name``, ``/**``, ``*``: rcl's wildcards)
    against the node's fully qualified name."""
    key = key if key.startswith("/") else "/" + key
    pattern = "".join(".*" if part == "**" else "[^/]*" if part == "*" else re.escape(part)
                      for part in re.split(r"(\*\*|\*)", key))
    return re.fullmatch(pattern, fqn) is not None or (key.startswith("/**/") and re.fullmatch(
        pattern.replace("/.*/", "/(.*/)?", 1), fqn) is not None)


def _check_sections(path: str, spec: NodeSpec, where: str) -> None:
    """The file is a ROS parameter file with a section for this node (else rcl would apply nothing
    of it: a node renamed in the graph, a file of another node)."""
    try:
        with open(path, encoding="utf-8") as f:
            raw = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{where}: {path} is not a readable YAML file: {exc}") from None
    if not isinstance(raw, Mapping):
        raise ValueError(f"{where}: {path} is not a ROS parameter file (node: {{ros__parameters: ...}})")
    ns = spec.namespace.rstrip("/")
    if not any(isinstance(k, str) and _key_matches(k, f"{ns}/{spec.name}") for k in raw):
        raise ValueError(f"{where}: {path} has no section for node '{spec.name}' (its sections: "
                         f"{', '.join(map(str, raw))}): name the node as in the file, or add a section")


def _resolve_node(spec: NodeSpec, where: str, base_dir: str) -> NodeSpec:
    try:
        path = node_index.executable_path(spec.package, spec.executable)
    except node_index.UnknownPackage:
        raise ValueError(f"{where}.package: unknown package '{spec.package}' (not in the ament index: "
                         f"is the workspace built and sourced?)") from None
    except node_index.UnknownExecutable:
        known = node_index.executables(spec.package)
        raise ValueError(f"{where}.executable: package '{spec.package}' has no executable "
                         f"'{spec.executable}' (it has: {', '.join(known) or 'none'}; "
                         f"leave the node out with --exclude {spec.name})") from None
    files = []
    for j, text in enumerate(spec.parameter_files):
        try:
            f = resolve_path(text, base_dir)
        except ValueError as exc:
            raise ValueError(f"{where}.parameter_files[{j}]: {exc}") from None
        if not os.path.isfile(f):
            raise ValueError(f"{where}.parameter_files[{j}]: no such file {f} (from {text!r})")
        _check_sections(f, spec, f"{where}.parameter_files[{j}]")
        files.append(f)
    return replace(spec, path=path, parameter_paths=tuple(files))


def resolve_graph(graph: GraphSpec, only: Iterable[str] = (), exclude: Iterable[str] = (),
                  overrides: Mapping[str, Mapping[str, Any]] | None = None) -> GraphSpec:
    """The nodes of ``graph`` to start: those named in ``only`` (all if empty) but not in
    ``exclude``, with ``overrides`` ({node: {param: value}}) set after the file's parameters, each
    executable and parameter file found.  ValueError lists every problem, each naming its field."""
    only, exclude = list(only), list(exclude)
    names = graph.names
    for opt, given in (("--only", only), ("--exclude", exclude), ("--set", list(overrides or {}))):
        unknown = [n for n in given if n not in names]
        if unknown:
            raise ValueError(f"{opt}: no node {unknown} in {graph.source} (it has: {', '.join(names)})")
    chosen = [n for n in graph.nodes if (not only or n.name in only) and n.name not in exclude]
    if not chosen:
        raise ValueError(f"{graph.source}: --only/--exclude leave no node to start")
    base_dir = os.path.dirname(graph.source)
    out, problems = [], []
    for spec in chosen:
        i = names.index(spec.name)
        where = f"{graph.source}: nodes[{i}] ({spec.name})"
        more = (overrides or {}).get(spec.name) or {}
        try:
            params = {**spec.parameters, **_flatten(more, f"--set {spec.name}")}
            out.append(_resolve_node(replace(spec, parameters=params), where, base_dir))
        except ValueError as exc:
            problems.append(str(exc))
    if problems:
        raise ValueError("\n".join(problems))
    return replace(graph, nodes=tuple(out))


def load_graph(path: str | os.PathLike, only: Iterable[str] = (), exclude: Iterable[str] = (),
               overrides: Mapping[str, Mapping[str, Any]] | None = None) -> GraphSpec:
    """:func:`parse_graph` then :func:`resolve_graph`: the nodes ready to start."""
    return resolve_graph(parse_graph(path), only, exclude, overrides)


# The streams' timeouts of the control nodes that a graph file may set longer than the nodes' 50 ms
# defaults (feeding_graph.yaml does: the camera and the perception beside the 500 Hz loops on two cores)
STREAM_TIMEOUTS = {"watchdog": ("ft_timeout",), "admittance_controller": ("watchdog_timeout",),
                   "trajectory_follower": ("watchdog_timeout",)}


def stream_timeouts(graph: GraphSpec) -> dict[str, float]:
    """"node.parameter": [s] of the STREAM_TIMEOUTS the graph sets (ControlGraph's ``timeouts``)."""
    out = {}
    for name, keys in STREAM_TIMEOUTS.items():
        if name in graph.names:
            params = graph.node(name).parameters
            out.update({f"{name}.{k}": float(params[k]) for k in keys if k in params})
    return out


def default_graph_path() -> str:
    """The installed default graph: ``share/bite_transfer_bringup/config/feeding_graph.yaml``."""
    return os.path.join(get_package_share_directory("bite_transfer_bringup"), "config", "feeding_graph.yaml")
