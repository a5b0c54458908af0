"""The runaway watcher: a small process beside a real-time one (node-free, stdlib only).

    python -m bite_transfer_core.runaway_watcher PID SOFT PERIOD

Every PERIOD s it reads, for each thread of process PID under SCHED_FIFO or SCHED_RR, its CPU time
(/proc/PID/task/TID/schedstat) and its voluntary context switches (.../status).  When a thread has run
SOFT s of CPU since it last blocked (its voluntary switches did not change), as RLIMIT_RTTIME counts,
it puts every thread of PID under the normal policy, says so on stderr (the node's log) and ends.  It
also ends when PID is no longer its parent.  Why a process (realtime.guard_runaway): Python runs the
SIGXCPU handler on the main thread only, once that thread is back in Python, and a node's main thread
waits in rcl's wait set (C++) while the kernel hands the signal to the spinning thread; a watcher thread
inside the process would take the GIL to look, and a Python thread that gives the GIL up blocks, so it
would never see a spinning Python thread as one that does not block.  It runs under the normal policy:
the kernel's RT throttle leaves such processes 5 % of each CPU, enough for a look a period.
"""

from __future__ import annotations

import os
import signal
import sys
import time

_REALTIME = (os.SCHED_FIFO, os.SCHED_RR)


def counts(pid: int, tid: int) -> tuple[int, int] | None:
    """(CPU time [ns], voluntary context switches) of thread ``tid`` of ``pid``; None when it is gone or
    /proc does not say."""
    try:
        with open(f"/proc/{pid}/task/{tid}/schedstat") as f:
            run = int(f.read().split()[0])
        with open(f"/proc/{pid}/task/{tid}/status") as f:
            vol = next(int(line.split()[1]) for line in f if line.startswith("voluntary_ctxt_switches"))
    except (OSError, ValueError, IndexError, StopIteration):
        return None
    return run, vol


def threads(pid: int) -> list[int]:
    try:
        return [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    except OSError:
        return []


def demote(pid: int) -> int:
    """Every thread of ``pid`` under the normal policy; how many were real-time."""
    n = 0
    for tid in threads(pid):
        try:
            if os.sched_getscheduler(tid) in _REALTIME:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                n += 1
        except OSError:  # a thread that just ended
            pass
    return n


def watch(pid: int, soft: float, period: float, parent=os.getppid) -> str | None:
    """Watch ``pid`` (module docstring) while ``parent()`` is it; what was said, or None when it ended first."""
    soft_ns = int(soft * 1e9)
    since: dict[int, tuple[int, int]] = {}  # tid -> (voluntary switches, CPU time when they last changed)
    while parent() == pid:
        time.sleep(period)
        for tid in threads(pid):
            try:
                realtime = os.sched_getscheduler(tid) in _REALTIME
            except OSError:
                realtime = False
            c = counts(pid, tid) if realtime else None
            if c is None:
                since.pop(tid, None)
                continue
            run, vol = c
            first = since.get(tid)
            if first is None or first[0] != vol:
                since[tid] = (vol, run)
            elif run - first[1] >= soft_ns:
                try:
                    with open(f"/proc/{pid}/task/{tid}/comm") as f:
                        name = f.read().strip()
                except OSError:
                    name = "?"
                n = demote(pid)
                said = (f"[runaway_watcher] thread {tid} ({name}) of process {pid} ran {(run - first[1]) / 1e9:.1f} s "
                        f"of CPU without blocking (a runaway): its {n} real-time threads now run under the normal "
                        f"policy")
                print(said, file=sys.stderr, flush=True)
                return said
    return None


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    try:
        pid, soft, period = int(args[0]), float(args[1]), float(args[2])
        if not (pid > 0 and 0 < soft <= 3600 and 0 < period <= 60):
            raise ValueError
    except (IndexError, ValueError):
        print("usage: python -m bite_transfer_core.runaway_watcher PID SOFT PERIOD (SOFT in (0, 3600] s, "
              "PERIOD in (0, 60] s)", file=sys.stderr)
        return 2
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))  # (started by a real-time thread)
    except OSError:
        pass
    for sig in (signal.SIGINT, signal.SIGTERM):  # (the supervisor's SIGINT to the node's group): end quietly
        signal.signal(sig, lambda _signum, _frame: sys.exit(0))
    watch(pid, soft, period)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
