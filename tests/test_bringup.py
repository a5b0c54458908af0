"""`bite-transfer bringup`: small graphs in real processes through the real command: every node up
and its state printed, Ctrl-C stops all (exit 0), a node killed or refusing to start is named and
the rest stopped (exit 1), a bad graph file exits 2 before anything starts, the ready timeout
names the node that is not up.  No process is left behind (psutil)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time

import psutil
import pytest
import yaml
from rosproc import ROOT, _normal_policy

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

CLI = os.path.join(ROOT, ".venv", "bin", "bite-transfer")
# This module's own DDS domain (the others run in conftest's): a node of the same name left by another
# module would otherwise count as up.  OTHER_DOMAIN: a node there never shows in this one's graph.
DOMAIN = 1 + (int(os.environ["ROS_DOMAIN_ID"]) + 50) % 101
OTHER_DOMAIN = 1 + (int(os.environ["ROS_DOMAIN_ID"]) + 25) % 101
ROW = re.compile(r"^(\w+)\s+(\d+)\s+(SCHED_FIFO:\d+|SCHED_OTHER|-)\s+(up|starting|exited\(-?\d+\))$", re.M)
MOUTH_FILE = "$(find-pkg-share bite_transfer_perception)/config/static_mouth.yaml"


def mouth(name: str, **more) -> dict:
    return {"name": name, "package": "bite_transfer_perception", "executable": "static_mouth", **more}


def fifo_permitted() -> bool:
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except OSError:
        return False
    os.sched_setscheduler(0, policy, param)
    return True


class Bringup:
    """``bite-transfer bringup <graph>`` in its own session; its output collected by a thread."""

    def __init__(self, tmp_path, nodes: list[dict], *args: str, ready_timeout: float = 40.0):
        self.graph = tmp_path / "graph.yaml"
        self.graph.write_text(yaml.safe_dump({"ready_timeout": ready_timeout, "nodes": nodes}, sort_keys=False))
        self.log_dir = tmp_path / "logs"
        argv = [CLI, "bringup", str(self.graph), "--log-dir", str(self.log_dir), *args]
        self.proc = subprocess.Popen(_normal_policy(argv), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True,
                                     env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN), "PYTHONUNBUFFERED": "1"})
        self.lines: list[str] = []
        self.children: list[psutil.Process] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def out(self) -> str:
        return "".join(self.lines)

    def wait_for(self, pattern: str, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = re.search(pattern, self.out, re.M)
            if m:
                return m
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.05)
        raise AssertionError(f"no {pattern!r} within {timeout} s; the output:\n{self.out}")

    def up(self, timeout: float = 40.0) -> dict[str, tuple[int, str]]:
        """Wait for "all N nodes up"; {node: (pid, policy)} from the table; the children noted."""
        self.wait_for(r"^bringup: all \d+ nodes? up", timeout)
        self.children = psutil.Process(self.proc.pid).children(recursive=True)
        rows = ROW.findall(self.out)
        assert rows and all(state == "up" for *_, state in rows), self.out
        return {name: (int(pid), policy) for name, pid, policy, _ in rows}

    def finish(self, timeout: float = 30.0) -> tuple[int, str]:
        """The exit code and the whole output."""
        rc = self.proc.wait(timeout)
        self._reader.join(5.0)
        return rc, self.out

    def ctrl_c(self) -> None:
        os.killpg(self.proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the foreground group

    def close(self) -> None:
        """However the test ended: nothing left running."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(15.0)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5.0)
        for p in self.children:
            try:
                p.kill()
            except psutil.Error:
                pass


@pytest.fixture
def bringup(tmp_path):
    made = []

    def start(nodes, *args, **kwargs) -> Bringup:
        made.append(Bringup(tmp_path, nodes, *args, **kwargs))
        return made[-1]
    yield start
    for b in made:
        b.close()


def gone(procs: list[psutil.Process]) -> list[int]:
    """The pids of ``procs`` that still run (a zombie counts as gone)."""
    left = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                left.append(p.pid)
        except psutil.NoSuchProcess:
            pass
    return left


def final_states(out: str) -> dict[str, str]:
    """{node: state} of the last table printed."""
    return {name: state for name, _, _, state in ROW.findall(out.rsplit("NODE", 1)[-1])}


def test_comes_up_prints_every_state_and_ctrl_c_stops_all(bringup, tmp_path):
    import rclpy
    from bite_transfer_msgs.msg import MouthState
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    nodes = [mouth("static_mouth", parameter_files=[MOUTH_FILE], parameters={"rate": 20.0},
                   remappings={"/mouth_state": "/bringup_test/mouth"}),
             {"name": "watchdog", "package": "bite_transfer_control", "executable": "watchdog",
              "parameter_files": ["$(find-pkg-share bite_transfer_control)/config/watchdog.yaml"], "realtime": 40}]
    b = bringup(nodes, "--set", "static_mouth.width:=0.05")
    table = b.up()
    assert list(table) == ["static_mouth", "watchdog"]
    assert table["static_mouth"][1] == "SCHED_OTHER"
    assert table["watchdog"][1] == ("SCHED_FIFO:40" if fifo_permitted() else "SCHED_OTHER")
    pids = {name: pid for name, (pid, _) in table.items()}
    assert os.sched_getscheduler(pids["watchdog"]) == (os.SCHED_FIFO if fifo_permitted() else os.SCHED_OTHER)
    assert {c.pid for c in b.children} >= set(pids.values())
    # the remapping, the file's frame and the --set width reach the node
    context = Context()
    rclpy.init(args=[], context=context, domain_id=DOMAIN)
    try:
        node = rclpy.create_node("bringup_test_client", context=context)
        got = []
        node.create_subscription(MouthState, "/bringup_test/mouth", got.append, 1)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 15.0
        while not got and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert got, "nothing on /bringup_test/mouth"
        assert got[0].width == 0.05 and got[0].height == 0.045 and got[0].header.frame_id == "base"
        executor.shutdown()
        node.destroy_node()
    finally:
        context.try_shutdown()
    t0 = time.monotonic()
    b.ctrl_c()
    rc, out = b.finish()
    assert rc == 0, out
    assert time.monotonic() - t0 < 8.0
    assert "bringup: every node stopped cleanly" in out
    assert final_states(out) == {"static_mouth": "exited(0)", "watchdog": "exited(0)"}
    assert gone(b.children) == []
    for name in pids:
        log = (b.log_dir / f"{name}.log").read_text()
        assert log.startswith("# bite-transfer bringup: ") and f"-r __node:={name}" in log.splitlines()[0]
    assert "-p width:=0.05" in (b.log_dir / "static_mouth.log").read_text().splitlines()[0]


def test_a_node_killed_is_named_and_the_rest_stopped(bringup):
    b = bringup([mouth("mouth_a"), mouth("mouth_b"), mouth("mouth_c")])
    pids = {name: pid for name, (pid, _) in b.up().items()}
    os.kill(pids["mouth_b"], signal.SIGKILL)
    rc, out = b.finish()
    assert rc == 1, out
    assert f"bringup: node 'mouth_b' (pid {pids['mouth_b']}) died: exit code -9 (SIGKILL)" in out
    assert "bringup: stopping 2 nodes" in out
    assert final_states(out) == {"mouth_a": "exited(0)", "mouth_b": "exited(-9)", "mouth_c": "exited(0)"}
    assert gone(b.children) == []


def test_a_node_that_refuses_to_start_is_named_with_its_log(bringup):
    b = bringup([mouth("mouth_a"), mouth("mouth_bad", parameters={"orientation": [0.0, 0.0, 0.0, 2.0]})])
    rc, out = b.finish()
    assert rc == 1, out
    # (the node is in the ROS graph for a moment before it exits: bringup waits a second after all are seen)
    m = re.search(r"^bringup: node 'mouth_bad' \(pid (\d+)\) died before every node was up: exit code 2; "
                  r"the last lines of its log (\S+):$", out, re.M)
    assert m, out
    assert m.group(2).endswith("logs/mouth_bad.log")
    tail = out[m.end():].split("\nbringup: stopping")[0]
    assert "  | static_mouth: invalid parameter: orientation" in tail and "unit quaternion" in tail
    assert final_states(out)["mouth_bad"] == "exited(2)"
    assert not psutil.pid_exists(int(m.group(1))) or psutil.Process(int(m.group(1))).status() == psutil.STATUS_ZOMBIE
    assert "mouth_a" in final_states(out) and final_states(out)["mouth_a"].startswith("exited(")
    assert "all 2 nodes up" not in out


def test_a_bad_graph_file_exits_2_before_anything_starts(tmp_path):
    def run(nodes, *args):
        graph = tmp_path / "bad.yaml"
        graph.write_text(yaml.safe_dump({"nodes": nodes}))
        res = subprocess.run(_normal_policy([CLI, "bringup", str(graph), "--log-dir", str(tmp_path / "logs"),
                                             *args]), capture_output=True, text=True, timeout=60,
                             env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN)})
        assert res.returncode == 2, res.stdout + res.stderr
        assert not (tmp_path / "logs").exists() and "starting" not in res.stdout
        return res.stderr
    err = run([mouth("mouth_a"), mouth("mouth_b", parameter_files=["no_such.yaml"])])
    assert f"bite-transfer bringup: invalid input: {tmp_path}/bad.yaml: nodes[1] (mouth_b).parameter_files[0]: " \
           f"no such file {tmp_path}/no_such.yaml" in err
    err = run([mouth("mouth_a"), mouth("coordinator", package="bite_transfer_control", executable="feeder")])
    assert "nodes[1] (coordinator).executable: package 'bite_transfer_control' has no executable 'feeder'" in err
    assert "--exclude coordinator" in err
    err = run([mouth("mouth_a", realtime=120)])
    assert "nodes[0] (mouth_a).realtime: expected a SCHED_FIFO priority, an integer in [1, 99], got 120" in err
    err = run([mouth("mouth_a")], "--set", "mouth_z.width:=0.05")
    assert "--set: no node ['mouth_z']" in err


def test_the_ready_timeout_names_the_node_not_up(bringup):
    # mouth_far runs, in another DDS domain: never in this graph (10 s: mouth_a, up in 0.3 s on an idle
    # machine, took more than 4 s with the load at 8 on two cores)
    b = bringup([mouth("mouth_a"), mouth("mouth_far", env={"ROS_DOMAIN_ID": str(OTHER_DOMAIN)})], "--timeout", "10")
    b.wait_for(r"^bringup: waiting up to 10 s", 20.0)
    t0 = time.monotonic()
    rc, out = b.finish()
    assert rc == 1, out
    assert "bringup: not up within 10 s (running, not in the ROS graph): mouth_far\n" in out
    m = re.search(r"^mouth_a\s+\d+\s+SCHED_OTHER\s+up$", out, re.M) and \
        re.search(r"^mouth_far\s+(\d+)\s+SCHED_OTHER\s+starting$", out, re.M)
    assert m, out
    assert 9.0 < time.monotonic() - t0 < 25.0
    assert final_states(out) == {"mouth_a": "exited(0)", "mouth_far": "exited(0)"}
    assert not psutil.pid_exists(int(m.group(1))) or psutil.Process(int(m.group(1))).status() == psutil.STATUS_ZOMBIE


def test_the_python_api(tmp_path, monkeypatch):
    """What the demo uses: Graph as a context manager, overrides, wait_ready, first_dead, stop."""
    from bite_transfer_bringup.graph import load_graph
    from bite_transfer_bringup.supervisor import Graph, NodeExited

    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN))
    path = tmp_path / "graph.yaml"
    path.write_text(yaml.safe_dump({"nodes": [mouth("mouth_a"), mouth("mouth_b"), mouth("mouth_c")]}))
    notes = []
    with Graph(str(path), exclude=["mouth_c"], overrides={"mouth_a": {"width": 0.07}}, log_dir=tmp_path / "logs",
               warn=notes.append) as graph:
        assert graph.spec.names == ["mouth_a", "mouth_b"]
        assert "width:=0.07" in graph.spec.node("mouth_a").argv()
        states = graph.wait_ready(20.0)
        assert [(s.name, s.state, s.policy) for s in states.values()] == [
            ("mouth_a", "up", "SCHED_OTHER"), ("mouth_b", "up", "SCHED_OTHER")]
        assert graph.alive() == {"mouth_a": True, "mouth_b": True} and graph.first_dead() is None
        children = [psutil.Process(graph.pid(n)) for n in graph.spec.names]
        os.kill(graph.pid("mouth_b"), signal.SIGKILL)
        assert graph.supervise(threading.Event()) == "mouth_b"
        assert graph.alive() == {"mouth_a": True, "mouth_b": False}
        assert graph.states()["mouth_b"].label == "exited(-9)"
        codes = graph.stop()
    assert codes == {"mouth_a": 0, "mouth_b": -signal.SIGKILL} and graph.stop() == codes
    assert not graph.stopped_cleanly() and graph.killed == set() and notes == []
    assert gone(children) == []
    # a node that exits while the graph comes up: NodeExited, with its code and log
    spec = load_graph(str(path), only=["mouth_a"], overrides={"mouth_a": {"rate": 0.0}})  # out of [0.1, 1000]
    with Graph(spec, log_dir=tmp_path / "logs2") as graph, pytest.raises(NodeExited) as exc:
        graph.wait_ready(20.0)
    assert (exc.value.name, exc.value.returncode) == ("mouth_a", 2) and "rate out of range" in exc.value.tail
