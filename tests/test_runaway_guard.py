"""The runaway guard (bite_transfer_core realtime.guard_runaway): a real-time thread that spins is put
back under the normal policy (with every thread of its process) and says so; one that blocks now and
then is left alone; every node's main() installs it.

Real processes under SCHED_FIFO (``chrt -f``): skipped where this host may not set it.  What it
guards against: a fresh clone's suite had two SCHED_FIFO 35 nodes spin at 90 % of a core each for
minutes at start-up and starve the rest of the machine (the kernel's RT throttle leaves it 5 %).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
from rosproc import ROOT, process, realtime

SPIN = r"""
import json, os, sys, threading, time
from bite_transfer_core.realtime import guard_runaway, policy
said = []
helper = threading.Thread(target=time.sleep, args=(30.0,), daemon=True)
helper.start()  # started under SCHED_FIFO: inherits it
print(json.dumps({"installed": guard_runaway(soft=0.3, hard=5.0, report=said.append),
                  "helper_before": os.sched_getscheduler(helper.native_id)}), flush=True)
work, rest, end = float(sys.argv[1]), float(sys.argv[2]), time.monotonic() + 3.0
t0 = time.monotonic()
while time.monotonic() < end and policy().startswith("SCHED_FIFO"):
    t = time.monotonic()
    while time.monotonic() - t < work and policy().startswith("SCHED_FIFO"):
        pass
    if rest:
        time.sleep(rest)
print(json.dumps({"after": time.monotonic() - t0, "policy": policy(), "said": said,
                  "helper": os.sched_getscheduler(helper.native_id)}), flush=True)
"""


def _fifo_permitted() -> bool:
    return realtime(["x"], 10)[:2] == ["chrt", "-f"]


needs_fifo = pytest.mark.skipif(not _fifo_permitted(), reason="no permission for SCHED_FIFO here")


def _run(work: float, rest: float) -> tuple[dict, dict]:
    out = subprocess.run(realtime([sys.executable, "-c", SPIN, str(work), str(rest)], 10),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    first, last = (json.loads(line) for line in out.stdout.strip().splitlines()[-2:])
    return first, last


@needs_fifo
def test_a_spinning_real_time_thread_puts_its_process_back_under_the_normal_policy_and_says_so():
    first, last = _run(work=10.0, rest=0.0)  # never blocks
    assert first == {"installed": True, "helper_before": os.SCHED_FIFO}
    assert 0.25 < last["after"] < 2.0, last  # the 0.3 s soft limit, a tick or a second's signal late
    assert last["policy"].startswith("SCHED_OTHER") and last["helper"] == os.SCHED_OTHER, last
    assert len(last["said"]) == 1 and "ran 0.3 s of CPU without blocking" in last["said"][0], last
    assert "was SCHED_FIFO 10" in last["said"][0]


@needs_fifo
def test_a_real_time_thread_that_blocks_now_and_then_is_left_alone():
    _, last = _run(work=0.1, rest=0.002)  # 100 ms of work, then a sleep: a busy control loop
    assert last["after"] >= 2.9 and last["policy"] == "SCHED_FIFO 10" and last["said"] == [], last
    assert last["helper"] == os.SCHED_FIFO


def test_the_limits_are_checked():
    from bite_transfer_core.realtime import guard_runaway

    for soft, hard in ((0.0, 1.0), (2.0, 1.0), (-1.0, -1.0)):
        with pytest.raises(ValueError, match="0 < soft <= hard"):
            guard_runaway(soft, hard)


@needs_fifo
def test_a_node_runs_under_the_guard():
    """The watchdog's process, under SCHED_FIFO as the graph starts it: RLIMIT_RTTIME is set once
    the node is built (its import and set-up are not counted)."""
    from bite_transfer_core.realtime import RUNAWAY_HARD, RUNAWAY_SOFT

    exe = os.path.join(ROOT, "ros2_ws", "install", "bite_transfer_control", "lib", "bite_transfer_control",
                       "watchdog")
    env = {"ROS_DOMAIN_ID": str(160 + os.getpid() % 50), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    want = f"{int(RUNAWAY_SOFT * 1e6)} {int(RUNAWAY_HARD * 1e6)}"
    with process(realtime([exe], 40), env=env) as proc:
        seen, deadline = None, time.monotonic() + 60.0
        while time.monotonic() < deadline and proc.poll() is None:
            with open(f"/proc/{proc.pid}/limits") as f:
                line = next(x for x in f if x.startswith("Max realtime timeout"))
            seen = " ".join(line.split()[3:5])
            if seen == want:
                break
            time.sleep(0.2)
        assert proc.poll() is None, "the watchdog exited"
        assert seen == want, f"RLIMIT_RTTIME {seen}, not {want}"
        assert os.sched_getscheduler(proc.pid) == os.SCHED_FIFO  # (nothing spun: left alone)
