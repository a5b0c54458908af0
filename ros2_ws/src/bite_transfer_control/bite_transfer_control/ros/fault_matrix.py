"""The fault matrix: every fault injected during an ExecuteBite, and how fast the arm stops.

    python -m bite_transfer_control.ros.fault_matrix [--reps 5] [--out docs/results] [--rows ft_stop,estop]

Starts the control graph (ros/control_graph.py: fake_hardware without camera, ft_compensator,
admittance_controller, watchdog, trajectory_follower), calibrates the F/T sensor, then per row
and repetition: resets the simulation and the watchdog, sends a bite (a straight 6 cm path
toward the mouth at 0.05 m/s), injects the fault when the goal's feedback reports 30 % progress
(about 0.4 s in), and measures the time from the
injection to the moment the fake hardware was told to stop (its /sim/arm_stopped event, on its
own clock: the first zero twist it received after the motion, or its command timeout running
out; for the killed follower the admittance's one explicit zero 50 ms after the last nominal or
the timeout, whichever comes first), the goal's final status, and that every node is alive
afterwards (a killed node is restarted).  Prints a table (median and max latency per row) and
writes ``fault_matrix.md`` and ``fault_matrix.json`` to ``--out``.  Exit status 0 when every
row stopped within its bound, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field

from bite_transfer_core.ros.main import try_shutdown
from std_srvs.srv import Trigger

from bite_transfer_control import admittance_params, watchdog_params

BOUND = 0.100            # [s] every row must stop the arm within this
HARDWARE_BOUND = 0.150   # [s] ... except the killed follower: the fake hardware's command timeout
PATH_LENGTH = 0.10       # [m] of the bite: 2 s at 0.05 m/s
EARLY = "the bite ended before the fault"
INJECT_AT = 0.3          # progress of the bite (its feedback) at which the fault comes
# the nodes' defaults (their parameter schemas) of the stream timeouts a row's stop can wait out
DEFAULT_TIMEOUTS = {**{f"{admittance_params.NODE_NAME}.{p.name}": p.default
                       for p in admittance_params.SCHEMA if p.name == "watchdog_timeout"},
                    **{f"{watchdog_params.NODE_NAME}.{p.name}": p.default
                       for p in watchdog_params.SCHEMA if p.name == "ft_timeout"}}  # (also its freeze window)


@dataclass
class Row:
    name: str
    what: str
    expected: tuple[str, ...]  # acceptable final statuses ("" when the goal cannot end: its server died)
    bound: float = BOUND
    # "node.parameter" of a stream timeout the stop waits out (its default is in ``bound``): a graph
    # that sets it longer moves the bound with it (see ``bound_of``)
    timeout: str = ""


def bound_of(row: Row, timeouts: dict[str, float] | None = None) -> float:
    """The row's bound on a graph whose stream timeouts ``timeouts`` ("node.parameter": [s]) differ
    from the nodes' defaults (DEFAULT_TIMEOUTS): a stop that waits out a timeout longer by d may
    take d longer; every other row keeps its bound."""
    if not row.timeout or not timeouts or row.timeout not in timeouts:
        return row.bound
    return row.bound + max(0.0, timeouts[row.timeout] - DEFAULT_TIMEOUTS[row.timeout])


ROWS = (
    Row("ft_stop", "F/T stream stopped (fault_ft_stop)", ("ABORTED_WATCHDOG", "ABORTED_FORCE")),
    Row("ft_freeze", "F/T values frozen (fault_ft_freeze)", ("ABORTED_WATCHDOG",), timeout="watchdog.ft_timeout"),
    Row("ft_spike", "20 N force spike, over the 3 N hard limit (fault_ft_spike)",
        ("ABORTED_WATCHDOG", "ABORTED_FORCE")),
    Row("ft_nan", "NaN wrench (fault_ft_nan)", ("ABORTED_WATCHDOG", "ABORTED_FORCE")),
    Row("estop", "e-stop called (/watchdog/estop)", ("ABORTED_WATCHDOG",)),
    Row("watchdog_killed", "watchdog process killed (SIGKILL)", ("ABORTED_WATCHDOG",),
        timeout="admittance_controller.watchdog_timeout"),
    Row("follower_killed", "follower process killed (SIGKILL): the hardware's command timeout", ("",),
        HARDWARE_BOUND),
    Row("mouth_lost", "mouth lost mid-transfer (fault_mouth_hidden)", ("MOUTH_LOST", "ABORTED_WATCHDOG")),
    Row("cancel", "goal cancelled", ("CANCELED",)),
    Row("head_jerk", "head jerked by 5 cm toward the robot (fault_head_jerk)",
        ("MOUTH_LOST", "ABORTED_WATCHDOG", "ABORTED_FORCE")),
)

CLEAR = {"ft_stop": {"fault_ft_stop": False}, "ft_freeze": {"fault_ft_freeze": False},
         "ft_spike": {"fault_ft_spike": 0.0}, "ft_nan": {"fault_ft_nan": False},
         "mouth_lost": {"fault_mouth_hidden": False}, "head_jerk": {"fault_head_jerk": [0.0, 0.0, 0.0]}}


@dataclass
class Trial:
    row: str
    latency: float | None   # [s]
    status: str
    alive: bool
    message: str = ""
    reruns: int = 0  # the bite ended before the fault came (a late harness), so it ran again


@dataclass
class RowResult:
    row: str
    what: str
    bound: float
    trials: list = field(default_factory=list)

    @property
    def latencies(self) -> list[float]:
        return [t.latency for t in self.trials if t.latency is not None]

    @property
    def ok(self) -> bool:
        row = next(r for r in ROWS if r.name == self.row)
        return bool(self.trials) and all(
            t.latency is not None and t.latency <= self.bound and t.status in row.expected and t.alive
            for t in self.trials)


def status_name(code: int) -> str:
    from bite_transfer_msgs.action import ExecuteBite

    names = {getattr(ExecuteBite.Result, n): n for n in ("SUCCEEDED", "ABORTED_FORCE", "ABORTED_WATCHDOG",
                                                         "MOUTH_LOST", "CANCELED", "INVALID")}
    return names.get(code, str(code))


def inject(row: str, graph, client, handle) -> float:
    """Inject the row's fault; the monotonic time it took effect."""
    if row in ("ft_stop", "ft_freeze", "ft_nan", "mouth_lost"):
        key = {"mouth_lost": "fault_mouth_hidden"}.get(row, f"fault_{row}")
        return client.set_hw(**{key: True})
    if row == "ft_spike":
        return client.set_hw(fault_ft_spike=20.0)
    if row == "head_jerk":
        return client.set_hw(fault_head_jerk=[-0.05, 0.0, 0.0])
    if row == "estop":
        t = time.monotonic()
        client.estop_client.call_async(Trigger.Request())
        return t
    if row in ("watchdog_killed", "follower_killed"):
        return graph.kill(row.split("_")[0] if row == "watchdog_killed" else "trajectory_follower")
    if row == "cancel":
        t = time.monotonic()
        client.executor.create_task(handle.cancel_goal_async)
        client.executor.wake()
        return t
    raise ValueError(f"unknown row {row}")


# (a fresh clone here had 50-58 ms gaps of the 500 Hz streams end a bite before its fault in 3 of 11 rows, twice)
MAX_RERUNS = 2


def trial(row: Row, graph, client) -> Trial:
    """``run_trial``, up to MAX_RERUNS more times when the bite ended before the fault: the harness runs below the
    real-time graph and now and then hears of the goal late (its acceptance came 1.4 s after
    sending once), which says nothing of the stop; the reruns are counted and reported."""
    out = run_trial(row, graph, client)
    for n in range(1, MAX_RERUNS + 1):
        if not out.message.startswith(EARLY):
            break
        out = run_trial(row, graph, client)
        out.reruns = n
    return out


def run_trial(row: Row, graph, client) -> Trial:
    client.trigger(client.sim_reset)
    time.sleep(0.3)
    client.reset_watchdog()
    plan, mouth = client.straight_plan(length=PATH_LENGTH)
    t_send = time.monotonic()
    handle = client.send_bite(plan, mouth)
    t_accepted = time.monotonic()
    result_future = client.result_future(handle)
    deadline = time.monotonic() + 5.0  # the fault when the follower says the bite is under way
    while client.progress < INJECT_AT and not result_future.done() and time.monotonic() < deadline:
        time.sleep(0.005)
    if result_future.done():
        return Trial(row.name, None, status_name(result_future.result().result.status), all(graph.alive().values()),
                     f"{EARLY}: {result_future.result().result.message} (accepted "
                     f"{t_accepted - t_send:.2f} s after sending, ended {time.monotonic() - t_accepted:.2f} s "
                     f"later; last feedback progress {client.progress:.2f})")
    t_inject = inject(row.name, graph, client, handle)
    time.sleep(0.5)
    stop = client.first_stop(t_inject)
    t_stop = None if stop is None else stop[0]
    status, message = "", ""
    if row.name != "follower_killed":
        try:
            res = client.wait(result_future, 3.0).result
            status, message = status_name(res.status), res.message
        except TimeoutError:
            status, message = "NO_RESULT", "the goal did not end"
    alive = graph.alive()
    killed = {"watchdog_killed": "watchdog", "follower_killed": "trajectory_follower"}.get(row.name)
    others_alive = all(v for n, v in alive.items() if n != killed)
    if row.name in CLEAR:
        client.set_hw(**CLEAR[row.name])
    if killed:  # the whole graph afresh (ControlGraph.restart: a node restarted in place may hear nothing)
        graph.restart_all()
        client.wait_ready(60.0)
    return Trial(row.name, None if t_stop is None else t_stop - t_inject, status, others_alive, message)


def run(reps: int, rows=ROWS, log_dir: str | None = None, progress=print) -> list[RowResult]:
    import rclpy

    from bite_transfer_control.ros.control_graph import ControlGraph, GraphClient, realtime_client

    log_dir = log_dir or tempfile.mkdtemp(prefix="fault_matrix_")
    graph = ControlGraph(os.path.join(log_dir, "ft_calibration.json"), log_dir)
    own = not rclpy.ok()
    if own:
        progress(f"fault_matrix: this harness under {realtime_client()}")
        rclpy.init()
    client = GraphClient(rclpy, "fault_matrix")
    results = [RowResult(r.name, r.what, r.bound) for r in rows]
    try:
        graph.start()
        client.wait_ready(60.0)
        progress("fault_matrix: calibrating the F/T sensor ...")
        cal = client.run_calibration()
        progress(f"fault_matrix: calibrated: mass {cal.mass * 1e3:.1f} g (status {cal.status}: {cal.message})")
        if cal.status != 0:
            raise RuntimeError(f"the F/T calibration failed: {cal.message}")
        for rep in range(reps):
            for row, res in zip(rows, results):
                t = trial(row, graph, client)
                res.trials.append(t)
                lat = "none" if t.latency is None else f"{t.latency * 1e3:.0f} ms"
                progress(f"fault_matrix: rep {rep + 1}/{reps} {row.name}: stop after {lat}, {t.status or '-'}, "
                         f"nodes alive {t.alive} {t.message}{' (rerun)' if t.reruns else ''}")
    finally:
        client.close()
        graph.stop()
        if own:
            try_shutdown()
    return results


def table(results: list[RowResult]) -> str:
    lines = ["| fault | stop latency median [ms] | max [ms] | bound [ms] | final status | nodes alive | n | reruns "
             "| ok |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        lat = r.latencies
        med = f"{statistics.median(lat) * 1e3:.0f}" if lat else "-"
        mx = f"{max(lat) * 1e3:.0f}" if lat else "-"
        statuses = ", ".join(sorted({t.status or "(no result: server killed)" for t in r.trials}))
        alive = all(t.alive for t in r.trials)
        lines.append(f"| {r.what} | {med} | {mx} | {r.bound * 1e3:.0f} | {statuses} | {alive} | {len(r.trials)} | "
                     f"{sum(t.reruns for t in r.trials)} | "
                     f"{'yes' if r.ok else 'NO'} |")
    return "\n".join(lines)


def plot(results: list[RowResult], path: str, title: str) -> None:
    """A PNG: per row, every trial's stop latency (dots), the median (bar) and the bound (line)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 0.45 * len(results) + 1.4))
    for i, r in enumerate(results):
        lat = [x * 1e3 for x in r.latencies]
        if lat:
            ax.barh(i, statistics.median(lat), color="tab:green" if r.ok else "tab:red", alpha=0.5, height=0.6)
            ax.plot(lat, [i] * len(lat), "k.", ms=5)
        ax.plot([r.bound * 1e3] * 2, [i - 0.35, i + 0.35], color="tab:red", lw=2)
    ax.set_yticks(range(len(results)), [r.what for r in results], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("fault to the stop the fake hardware got [ms]; red: the bound")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--out", help="write fault_matrix.md and fault_matrix.json here")
    ap.add_argument("--rows", help="comma-separated row names (default: all)")
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rows = ROWS if not args.rows else tuple(r for r in ROWS if r.name in args.rows.split(","))
    results = run(args.reps, rows)
    text = table(results)
    print(f"\nfault matrix, {args.reps} repetitions, {os.cpu_count()} cores:\n{text}")
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "fault_matrix.md"), "w") as f:
            f.write(f"# Fault matrix ({args.reps} repetitions per row; "
                    f"`python -m bite_transfer_control.ros.fault_matrix --reps {args.reps} --out DIR`)\n\n"
                    "Latency: from the injected fault to the first zero twist the fake hardware received on "
                    "/cmd_twist after the motion, or its command timeout (/sim/arm_stopped, on the hardware's "
                    "clock).\n\n" + text + "\n")
        plot(results, os.path.join(args.out, "fault_matrix.png"),
             f"fault matrix, {args.reps} repetitions per row, {os.cpu_count()} cores (bars: median; dots: trials)")
        with open(os.path.join(args.out, "fault_matrix.json"), "w") as f:
            json.dump([{**asdict(r), "ok": r.ok} for r in results], f, indent=2)
    return 0 if all(r.ok for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
