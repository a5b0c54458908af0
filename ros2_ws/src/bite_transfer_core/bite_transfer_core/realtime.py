"""Real-time scheduling of a control process (node-free).

On a robot the control loop runs under SCHED_FIFO (ros2_control's controller_manager asks for
priority 50; libfranka needs a real-time kernel).  Here the whole graph shares two cores: under
the normal policy a process that wakes every 2 ms waited up to 40-60 ms for a core with the graph
running (even at nice -5); under SCHED_FIFO at most 6 ms (p99 0.3 ms late), measured with a 2 ms
sleeper on the development machine.  Threads started after the call (DDS's, the executor's)
inherit the policy.  The kernel's RT throttling (``sched_rt_runtime_us``, 95 % by default) leaves
the rest of the machine 5 %, which on two cores with a graph starting is not enough: a fresh
clone's suite had two SCHED_FIFO 35 nodes (their executor and DDS's asynchronous writer thread,
90 % of a core each) starve everything below them for minutes.  :func:`guard_runaway` (every
node's ``main()`` installs it) sets RLIMIT_RTTIME: a real-time thread that runs ``soft`` s of CPU
without once blocking makes the kernel send SIGXCPU, and the whole process goes back to the
normal policy, said in the log; past ``hard`` s (the handler never ran) the kernel kills it.

    chrt -f 40 bite-transfer run bite_transfer_control watchdog      # the same from a shell
"""

from __future__ import annotations

import os
import resource
import signal
import time
from collections.abc import Callable

FALLBACK_NICE = -5
RUNAWAY_SOFT = 2.0  # [s] of CPU under SCHED_FIFO without blocking: SIGXCPU, the process demoted
RUNAWAY_HARD = 6.0  # [s] the same, the demotion never ran: the kernel's SIGKILL


def set_fifo(priority: int) -> str:
    """This process to SCHED_FIFO at ``priority`` (1-99); without the permission (CAP_SYS_NICE),
    nice -5, and without that the normal policy.  Returns what it got, in words."""
    if not 1 <= priority <= 99:
        raise ValueError(f"priority must be in [1, 99], got {priority}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO {priority}"
    except (PermissionError, OSError):
        pass
    try:
        os.nice(FALLBACK_NICE)
        return f"nice {FALLBACK_NICE} (no permission for SCHED_FIFO)"
    except OSError:
        return "the normal policy (no permission for SCHED_FIFO or a negative nice)"


def set_normal(all_threads: bool = False) -> None:
    """Back to the normal policy: this thread (a child that must not preempt the control loop,
    e.g. a renderer), or every thread of the process (``all_threads``: the threads DDS started
    under SCHED_FIFO outlive rclpy's shutdown, until the context is collected)."""
    tids = [0]
    if all_threads:
        try:
            tids = [int(t) for t in os.listdir(f"/proc/{os.getpid()}/task")]
        except OSError:
            pass
    for tid in tids:
        try:
            if os.sched_getscheduler(tid) != os.SCHED_OTHER:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:  # a thread that just ended
            pass


def policy() -> str:
    """This process's policy in words."""
    p = os.sched_getscheduler(0)
    if p == os.SCHED_FIFO:
        return f"SCHED_FIFO {os.sched_getparam(0).sched_priority}"
    return f"SCHED_OTHER nice {os.nice(0)}"


def guard_runaway(soft: float = RUNAWAY_SOFT, hard: float = RUNAWAY_HARD,
                  report: Callable[[str], None] | None = None) -> bool:
    """Install the runaway guard (module docstring): RLIMIT_RTTIME ``soft``/``hard`` [s] and a
    SIGXCPU handler that puts every thread of the process under the normal policy and calls
    ``report`` with what happened.  From the main thread (Python's signal handlers run there).
    Returns whether the limit is set (not where the platform or the hard limit forbids it)."""
    if not 0.0 < soft <= hard:
        raise ValueError(f"the runaway limits must be 0 < soft <= hard, got {soft}, {hard}")

    def demote(_signum, _frame) -> None:
        was = policy()
        set_normal(all_threads=True)
        if report is not None:
            report(f"a real-time thread ran {soft:g} s of CPU without blocking (a runaway): every thread "
                   f"of this process now runs under the normal policy (was {was})")

    try:
        signal.signal(signal.SIGXCPU, demote)
        time.sleep(0.001)  # the calling thread's count starts from a sleep, not from its import
        resource.setrlimit(resource.RLIMIT_RTTIME, (int(soft * 1e6), int(hard * 1e6)))
    except (AttributeError, ValueError, OSError):
        return False
    return True
