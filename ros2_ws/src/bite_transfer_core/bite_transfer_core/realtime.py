"""Real-time scheduling of a control process (node-free).

On a robot the control loop runs under SCHED_FIFO (ros2_control's controller_manager asks for
priority 50; libfranka needs a real-time kernel).  Here the whole graph shares two cores: under
the normal policy a process that wakes every 2 ms waited up to 40-60 ms for a core with the graph
running (even at nice -5); under SCHED_FIFO at most 6 ms (p99 0.3 ms late), measured with a 2 ms
sleeper on the development machine.  Threads started after the call (DDS's, the executor's)
inherit the policy; the kernel's RT throttling (``sched_rt_runtime_us``, 95 % by default) keeps
a runaway process from locking the machine.

    chrt -f 40 bite-transfer run bite_transfer_control watchdog      # the same from a shell
"""

from __future__ import annotations

import os

FALLBACK_NICE = -5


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
