"""``bite-transfer bringup [graph.yaml]``: start a node graph, wait until it is up, supervise it.

    bite-transfer bringup                                  # the installed config/feeding_graph.yaml
    bite-transfer bringup my_graph.yaml --log-dir logs --only fake_hardware watchdog \\
        --set fake_hardware.camera_rate:=0.0 --timeout 30

Every node starts as its own process (supervisor.py), its output in ``<log-dir>/<node>.log``;
when every node is in the ROS graph the command prints a table (node, pid, policy, state) and
waits.  Ctrl-C (or SIGTERM) stops every node (SIGINT, SIGKILL after the graph's stop_timeout; a
second Ctrl-C kills at once).  A node that exits stops the rest, after its name, exit code and
the last lines of its log.  Exit codes: 0 after Ctrl-C with every node stopped cleanly; 1 a node
exited, was not up within the timeout, or did not stop cleanly; 2 a bad graph file or option
(an unknown executable, a missing parameter file: before anything starts).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from bite_transfer_bringup.graph import default_graph_path, parse_sets
from bite_transfer_bringup.supervisor import (
    CLEAN_CODES,
    Graph,
    Interrupted,
    NodeExited,
    ReadyTimeout,
    describe_code,
    format_states,
)

EXIT_OK, EXIT_FAILED = 0, 1


def say(msg: str = "") -> None:
    print(msg, flush=True)


def _indented(text: str) -> str:
    return "\n".join(f"  | {line}" for line in text.splitlines()) or "  | (empty)"


class BringupVerb:
    """The ``bringup`` verb."""

    description = "start a node graph (default: the feeding graph), wait until it is up, supervise it"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.epilog = ("Exit codes: 0 stopped by Ctrl-C, every node cleanly; 1 a node exited, was not up in time "
                         "or did not stop cleanly; 2 a bad graph file or option (nothing started).")
        parser.add_argument("graph", nargs="?", default=None,
                            help="the graph YAML (default: the installed bite_transfer_bringup/config/"
                                 "feeding_graph.yaml)")
        parser.add_argument("--log-dir", default=None,
                            help="the nodes' log folder (default ~/.ros/log/bite_transfer/<time>-<pid>/)")
        parser.add_argument("--only", nargs="+", action="extend", default=[], metavar="NODE",
                            help="start only these nodes")
        parser.add_argument("--exclude", nargs="+", action="extend", default=[], metavar="NODE",
                            help="leave these nodes out")
        parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM:=VALUE",
                            help="set a parameter (after the file's; the value is YAML: 5.0, [0.0, 1.0], 'text')")
        parser.add_argument("--timeout", type=float, default=None, metavar="S",
                            help="every node up within S seconds (default: the file's ready_timeout)")
        parser.add_argument("--stop-timeout", type=float, default=None, metavar="S",
                            help="SIGKILL what still runs S seconds after SIGINT (default: the file's stop_timeout)")
        parser.add_argument("--no-realtime", action="store_true", help="every node under the normal policy")

    def main(self, args: argparse.Namespace) -> int:
        for opt in ("timeout", "stop_timeout"):
            value = getattr(args, opt)
            if value is not None and not value > 0:
                raise ValueError(f"--{opt.replace('_', '-')}: expected a positive number of seconds, got {value}")
        graph = Graph(args.graph or default_graph_path(), only=args.only, exclude=args.exclude,
                      overrides=parse_sets(args.set), log_dir=args.log_dir, ready_timeout=args.timeout,
                      stop_timeout=args.stop_timeout, realtime=not args.no_realtime)
        stop = threading.Event()

        def on_signal(signum, frame) -> None:
            if stop.is_set():
                graph.hurry()
            stop.set()

        previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            return self._run(graph, stop)
        finally:
            graph.stop()
            for s, handler in previous.items():
                signal.signal(s, handler)

    def _run(self, graph: Graph, stop: threading.Event) -> int:
        n = len(graph.spec.nodes)
        say(f"bringup: starting {n} node{'s' * (n != 1)} of {graph.spec.source}")
        say(f"bringup: logs in {graph.log_dir}")
        graph.start()
        say(f"bringup: waiting up to {graph.ready_timeout:g} s for every node to be in the ROS graph")
        failed = False
        try:
            states = graph.wait_ready(cancel=stop)
        except NodeExited as exc:
            self._report_exit(graph, exc.name, exc.returncode, "before every node was up")
            failed = True
        except ReadyTimeout as exc:
            say(f"bringup: not up within {exc.timeout:g} s (running, not in the ROS graph): {', '.join(exc.names)}")
            say(format_states(graph.states()))
            for name in exc.names:
                say(f"bringup: the last lines of {graph.log_path(name)}:")
                say(_indented(graph.log_tail(name, 10)))
            failed = True
        except Interrupted:
            say("bringup: interrupted before every node was up")
        else:
            say(format_states(states))
            say(f"bringup: all {n} node{'s' * (n != 1)} up; Ctrl-C stops them")
            dead = graph.supervise(stop)
            if dead is not None:
                self._report_exit(graph, dead, graph.procs[dead].returncode, "")
                failed = True
        running = sum(graph.alive().values())
        say(f"bringup: stopping {running} node{'s' * (running != 1)} "
            f"(SIGINT; SIGKILL after {graph.stop_timeout:g} s)")
        codes = graph.stop()
        say(format_states(graph.states()))
        if failed:
            return EXIT_FAILED
        if graph.stopped_cleanly():
            say("bringup: every node stopped cleanly")
            return EXIT_OK
        bad = [f"{name} ({'killed after the stop timeout' if name in graph.killed else describe_code(code)})"
               for name, code in codes.items() if name in graph.killed or code not in CLEAN_CODES]
        print(f"bringup: not stopped cleanly: {', '.join(bad)}", file=sys.stderr, flush=True)
        return EXIT_FAILED

    @staticmethod
    def _report_exit(graph: Graph, name: str, code: int | None, when: str) -> None:
        pid = graph.pid(name)
        say(f"bringup: node '{name}' (pid {pid}) died{' ' + when if when else ''}: exit code "
            f"{describe_code(code)}; the last lines of its log {graph.log_path(name)}:")
        say(_indented(graph.log_tail(name)))
