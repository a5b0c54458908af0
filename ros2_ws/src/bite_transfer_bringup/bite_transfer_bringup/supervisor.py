"""Start a node graph (graph.py) as separate processes, wait until it is up, supervise it, stop it.

    with Graph("feeding_graph.yaml", exclude=["planner"], overrides={"fake_hardware": {"camera_rate": 0.0}},
               log_dir="out/logs") as g:      # start(); stop() on leaving
        g.wait_ready()                        # {name: NodeState}; NodeExited / ReadyTimeout
        ...                                   # g.alive(), g.first_dead(), g.supervise(event)

Each node runs in its own session (so a Ctrl-C in the terminal reaches the supervisor only, which
stops the nodes in order), stdout and stderr in ``<log_dir>/<name>.log`` (its rcl log files go
there too: ROS_LOG_DIR).  A node with a ``realtime`` priority runs under SCHED_FIFO (``chrt -f P``)
where this process may set it (root or CAP_SYS_NICE; else the normal policy, said once); every
other node under the normal policy even when this process runs real-time (``chrt --other 0``, as
tests/rosproc.py does: through ``chrt`` rather than a preexec_fn, so subprocess need not fork a
threaded process).  ``setpriv --pdeathsig TERM`` makes a node stop when the thread that started
it ends (the supervisor killed): no orphans.  A node is up when its process runs and its name is
in the ROS graph (a hidden rclpy node polls ``get_node_names_and_namespaces()`` while waiting).
Stopping: SIGINT to every process group, SIGKILL after ``stop_timeout`` for what still runs.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import psutil
from bite_transfer_core.ros.main import try_shutdown

from bite_transfer_bringup.graph import GraphSpec, NodeSpec, default_graph_path, load_graph, resolve_graph

POLL = 0.1  # [s] the state is polled this often
# [s] every node seen, the processes must still run this long: a node that refuses a parameter is in
# the graph for a moment (created, then it validates and exits with code 2)
SETTLE = 1.0
TAIL_LINES = 20
CLEAN_CODES = (0, -signal.SIGINT)  # a node stopped by SIGINT: exited by itself, or by the signal's default


class GraphError(RuntimeError):
    """The graph did not come up (or was interrupted): the base of the errors below."""


class NodeExited(GraphError):
    """A node's process exited while the graph was coming up."""

    def __init__(self, name: str, returncode: int, log: str, tail: str):
        self.name, self.returncode, self.log, self.tail = name, returncode, log, tail
        super().__init__(f"node '{name}' exited with code {describe_code(returncode)} before every node was up")


class ReadyTimeout(GraphError):
    """Some nodes were not in the ROS graph within the timeout (their processes run)."""

    def __init__(self, names: list[str], timeout: float):
        self.names, self.timeout = names, timeout
        super().__init__(f"not up within {timeout:g} s (running, not in the ROS graph): {', '.join(names)}")


class Interrupted(GraphError):
    """``wait_ready`` was cancelled (Ctrl-C)."""


@dataclass(frozen=True)
class NodeState:
    """One node now: its pid, scheduling policy (``SCHED_FIFO:45``, ``SCHED_OTHER``; ``-`` once it
    exited), state (``starting``, ``up``, ``exited``), exit code and log file."""

    name: str
    pid: int | None
    policy: str
    state: str
    returncode: int | None
    log: str

    @property
    def label(self) -> str:
        return f"exited({self.returncode})" if self.state == "exited" else self.state


def describe_code(code: int | None) -> str:
    """An exit code in words: ``2``, ``-9 (SIGKILL)``."""
    if code is None:
        return "none (running)"
    if code < 0:
        try:
            return f"{code} ({signal.Signals(-code).name})"
        except ValueError:
            return str(code)
    return str(code)


def format_states(states: Mapping[str, NodeState]) -> str:
    """The states as a table: NODE, PID, POLICY, STATE."""
    rows = [("NODE", "PID", "POLICY", "STATE")] + [
        (s.name, str(s.pid or "-"), s.policy, s.label) for s in states.values()]
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    return "\n".join(f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:<{widths[2]}}  {r[3]}" for r in rows)


def default_log_dir() -> str:
    """``$ROS_LOG_DIR`` (else ``$ROS_HOME/log``, else ``~/.ros/log``) ``/bite_transfer/<time>-<pid>``."""
    base = os.environ.get("ROS_LOG_DIR") or os.path.join(os.environ.get("ROS_HOME") or "~/.ros", "log")
    stamp = time.strftime("%Y-%m-%d-%H-%M-%S") + f"-{os.getpid()}"
    return os.path.join(os.path.expanduser(base), "bite_transfer", stamp)


def fifo_permitted(priority: int = 1) -> bool:
    """Whether this process may set SCHED_FIFO (a probe on the calling thread, then back)."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError):
        return False
    os.sched_setscheduler(0, policy, param)
    return True


def policy_of(pid: int) -> str:
    try:
        if os.sched_getscheduler(pid) == os.SCHED_FIFO:
            return f"SCHED_FIFO:{os.sched_getparam(pid).sched_priority}"
        return "SCHED_OTHER"
    except OSError:
        return "-"


def _stderr(msg: str) -> None:
    print(f"bringup: {msg}", file=sys.stderr, flush=True)


class Graph:
    """The processes of one graph; see the module docstring.

    ``graph``: a GraphSpec (resolved or not), a graph file, or None for the installed default;
    ``only``/``exclude``/``overrides`` ({node: {param: value}}) as graph.resolve_graph takes them;
    ``log_dir`` (default :func:`default_log_dir`); ``ready_timeout``/``stop_timeout`` [s] override
    the file's; ``realtime=False`` runs every node under the normal policy; ``kill_with_parent``:
    the nodes get SIGTERM when the thread that called start() ends; ``warn`` prints the notes
    (default: stderr)."""

    def __init__(self, graph: GraphSpec | str | os.PathLike | None = None, *, only: Iterable[str] = (),
                 exclude: Iterable[str] = (), overrides: Mapping[str, Mapping[str, Any]] | None = None,
                 log_dir: str | os.PathLike | None = None, ready_timeout: float | None = None,
                 stop_timeout: float | None = None, realtime: bool = True, kill_with_parent: bool = True,
                 warn: Callable[[str], None] = _stderr):
        if isinstance(graph, GraphSpec):
            self.spec = resolve_graph(graph, only, exclude, overrides)
        else:
            self.spec = load_graph(default_graph_path() if graph is None else graph, only, exclude, overrides)
        self.ready_timeout = float(ready_timeout if ready_timeout is not None else self.spec.ready_timeout)
        self.stop_timeout = float(stop_timeout if stop_timeout is not None else self.spec.stop_timeout)
        self.log_dir = os.path.abspath(os.fspath(log_dir)) if log_dir else default_log_dir()
        self.realtime = realtime
        self.kill_with_parent = kill_with_parent
        self.warn = warn
        self.procs: dict[str, subprocess.Popen] = {}
        self.up: set[str] = set()
        self.killed: set[str] = set()  # SIGKILLed by stop()
        self.exit_order: list[str] = []  # the nodes in the order their exits were seen
        self._hurry = threading.Event()
        self._stopped = False

    # --- starting -------------------------------------------------------------------------------
    def log_path(self, name: str) -> str:
        return os.path.join(self.log_dir, f"{name}.log")

    def _prefix(self, spec: NodeSpec, fifo: bool) -> list[str]:
        out = []
        if self.kill_with_parent and shutil.which("setpriv"):
            out += ["setpriv", "--pdeathsig", "TERM", "--"]
        if spec.realtime and fifo:
            return out + ["chrt", "-f", str(spec.realtime)]
        if os.sched_getscheduler(0) != os.SCHED_OTHER:  # this process real-time: the node must not inherit it
            out += ["chrt", "--other", "0"]
        if spec.nice:
            out += ["nice", "-n", str(spec.nice)]
        return out

    def start(self) -> None:
        """Start every node (each in its own session, its output in its log file)."""
        if self.procs:
            raise RuntimeError("the graph was started already")
        self._stopped = False
        os.makedirs(self.log_dir, exist_ok=True)
        wants_fifo = self.realtime and any(n.realtime for n in self.spec.nodes)
        fifo = wants_fifo and bool(shutil.which("chrt")) and fifo_permitted()
        if wants_fifo and not fifo:
            self.warn("no permission for SCHED_FIFO (root or CAP_SYS_NICE; or no chrt): the nodes with a "
                      "realtime priority run under the normal policy")
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "ROS_LOG_DIR": self.log_dir}
        try:
            for spec in self.spec.nodes:
                argv = self._prefix(spec, fifo) + spec.argv()
                with open(self.log_path(spec.name), "w", encoding="utf-8") as log:
                    log.write(f"# bite-transfer bringup: {' '.join(argv)}\n")
                    log.flush()
                    self.procs[spec.name] = subprocess.Popen(
                        argv, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                        env={**env, **spec.env}, start_new_session=True)
        except BaseException:
            self.stop()
            raise

    def __enter__(self) -> Graph:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- state ----------------------------------------------------------------------------------
    def _poll(self) -> None:
        for name, p in self.procs.items():
            if p.poll() is not None and name not in self.exit_order:
                self.exit_order.append(name)

    def alive(self) -> dict[str, bool]:
        """{node: its process runs}."""
        self._poll()
        return {n: p.returncode is None for n, p in self.procs.items()}

    def first_dead(self) -> str | None:
        """The node whose exit was seen first (None: all run)."""
        self._poll()
        return self.exit_order[0] if self.exit_order else None

    def pid(self, name: str) -> int:
        return self.procs[name].pid

    def states(self) -> dict[str, NodeState]:
        """{node: NodeState} in the file's order."""
        self._poll()
        out = {}
        for spec in self.spec.nodes:
            p = self.procs.get(spec.name)
            if p is None:
                out[spec.name] = NodeState(spec.name, None, "-", "not started", None, self.log_path(spec.name))
                continue
            code = p.returncode
            state = "exited" if code is not None else "up" if spec.name in self.up else "starting"
            out[spec.name] = NodeState(spec.name, p.pid, policy_of(p.pid) if code is None else "-", state, code,
                                       self.log_path(spec.name))
        return out

    def log_tail(self, name: str, lines: int = TAIL_LINES) -> str:
        """The last ``lines`` lines of the node's log."""
        try:
            with open(self.log_path(name), encoding="utf-8", errors="replace") as f:
                return "".join(deque(f, maxlen=lines)).rstrip("\n")
        except OSError:
            return ""

    # --- waiting --------------------------------------------------------------------------------
    def wait_ready(self, timeout: float | None = None, cancel: threading.Event | None = None,
                   settle: float = SETTLE) -> dict[str, NodeState]:
        """Wait until every node's name is in the ROS graph (at most ``timeout`` s, default the
        graph's ready_timeout) and every process still runs ``settle`` s later; the states.  Raises
        NodeExited (a process exited meanwhile: the first seen), ReadyTimeout (naming those not
        up) or Interrupted (``cancel`` was set)."""
        import rclpy
        from rclpy.context import Context

        timeout = self.ready_timeout if timeout is None else float(timeout)
        deadline = time.monotonic() + timeout
        all_seen = None  # when every node was first seen
        context = Context()
        rclpy.init(args=[], context=context)
        try:
            node = rclpy.create_node(f"_bite_transfer_bringup_{os.getpid()}", context=context,
                                     start_parameter_services=False, enable_rosout=False)
            try:
                while True:
                    dead = self.first_dead()
                    if dead is not None:
                        code = self.procs[dead].returncode
                        raise NodeExited(dead, code, self.log_path(dead), self.log_tail(dead))
                    seen = set(node.get_node_names_and_namespaces())
                    self.up |= {n.name for n in self.spec.nodes if (n.name, n.namespace) in seen}
                    if all(n in self.up for n in self.procs):
                        all_seen = time.monotonic() if all_seen is None else all_seen
                        if time.monotonic() - all_seen >= settle:
                            return self.states()
                    elif time.monotonic() > deadline:
                        raise ReadyTimeout([n for n in self.procs if n not in self.up], timeout)
                    if cancel is not None and cancel.is_set():
                        raise Interrupted("interrupted before every node was up")
                    time.sleep(POLL)
            finally:
                node.destroy_node()
        finally:
            try_shutdown(context)

    def supervise(self, stop: threading.Event) -> str | None:
        """Block until ``stop`` is set (None) or a node exits (its name)."""
        while not stop.wait(POLL):
            dead = self.first_dead()
            if dead is not None:
                return dead
        return None

    # --- stopping -------------------------------------------------------------------------------
    def hurry(self) -> None:
        """A running (or the next) stop() sends SIGKILL now instead of waiting (a second Ctrl-C)."""
        self._hurry.set()

    def stop(self, timeout: float | None = None) -> dict[str, int | None]:
        """SIGINT to every node's process group, SIGKILL to those still running after ``timeout`` s
        (default the graph's stop_timeout) and to anything left in the groups; {node: exit code}
        (negative: the signal that ended it).  Idempotent."""
        if self._stopped:
            return {n: p.returncode for n, p in self.procs.items()}
        timeout = self.stop_timeout if timeout is None else float(timeout)
        running = [n for n, p in self.procs.items() if p.poll() is None]
        for name in running:
            _killpg(self.procs[name].pid, signal.SIGINT)
        deadline = time.monotonic() + timeout
        for name in running:
            p = self.procs[name]
            while p.poll() is None and time.monotonic() < deadline and not self._hurry.is_set():
                time.sleep(0.02)
            if p.poll() is None:
                _killpg(p.pid, signal.SIGKILL)
                self.killed.add(name)
                p.wait()
        self._sweep()
        self._poll()
        self._stopped = True
        return {n: p.returncode for n, p in self.procs.items()}

    def _sweep(self, grace: float = 1.0) -> None:
        """What a node started and left in its process group (a multiprocessing helper): given
        ``grace`` s to end by itself, then SIGKILL."""
        groups = {p.pid: name for name, p in self.procs.items()}
        deadline = time.monotonic() + grace
        left = _group_members(groups)
        while left and time.monotonic() < deadline and not self._hurry.is_set():
            time.sleep(0.05)
            left = _group_members(groups)
        for pgid, procs in left.items():
            _killpg(pgid, signal.SIGKILL)
            self.warn(f"node '{groups[pgid]}' left {len(procs)} process(es) in its group "
                      f"({', '.join(str(p.pid) for p in procs)}): killed")

    def stopped_cleanly(self) -> bool:
        """After stop(): every node ended by the SIGINT (exit 0 or the signal), none killed."""
        return self._stopped and not self.killed and all(p.returncode in CLEAN_CODES for p in self.procs.values())


def _group_members(pgids: Iterable[int]) -> dict[int, list[psutil.Process]]:
    """{process group: its living (not zombie) members} for those of ``pgids`` that have some."""
    wanted, out = set(pgids), {}
    for proc in psutil.process_iter():
        try:
            pgid = os.getpgid(proc.pid)
            if pgid in wanted and proc.status() != psutil.STATUS_ZOMBIE:
                out.setdefault(pgid, []).append(proc)
        except (OSError, psutil.Error):
            pass
    return out


def _killpg(pgid: int, sig: int) -> bool:
    """Send ``sig`` to a process group; whether it still had a member."""
    try:
        os.killpg(pgid, sig)
        return True
    except (ProcessLookupError, PermissionError):
        return False
