"""Shared pytest setup for every suite (package test/ folders and tests/).

Every test run gets its own ROS_DOMAIN_ID (derived from the pytest process id, range
1-101 so the DDS ports stay below the ephemeral range) and DDS discovery stays on
loopback; child processes inherit both.
"""

import os

if "BITE_TRANSFER_TEST_DOMAIN" not in os.environ:
    os.environ["BITE_TRANSFER_TEST_DOMAIN"] = str(1 + os.getpid() % 100)
os.environ["ROS_DOMAIN_ID"] = os.environ["BITE_TRANSFER_TEST_DOMAIN"]
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")


# ---- the host's share of this machine's CPUs (a shared VM): how much time its hypervisor took
# ("steal", /proc/stat) during each failed test and during the whole run, so that a timing failure
# on a contended host can be told from a regression (the figure goes into the failure's report).
import pytest  # noqa: E402


def _cpu_times() -> tuple[float, float] | None:
    """(steal, total) jiffies of all CPUs since boot; None where /proc/stat has no steal column."""
    try:
        with open("/proc/stat") as f:
            fields = [float(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return (fields[7], sum(fields[:8])) if len(fields) >= 8 else None


def _steal_since(start) -> str:
    now = _cpu_times()
    if start is None or now is None or now[1] <= start[1]:
        return "unknown"
    return f"{100.0 * (now[0] - start[0]) / (now[1] - start[1]):.0f} % of the CPU time"


_RUN_START = _cpu_times()

# ---- a test that runs ROS nodes as processes over DDS (marker ros_graph) and fails is run once more,
# reported as a rerun ("R" in the summary, "N rerun" at the end): ROS 2's own CI does the same for its
# launch tests (colcon test --retest-until-pass).  Their failures on this shared 2-core host are mostly
# a stalled stream or a late callback; one that fails twice fails the run.  BITE_TRANSFER_RERUNS=0 turns it off.
RERUNS = int(os.environ.get("BITE_TRANSFER_RERUNS", "1"))


def pytest_collection_modifyitems(config, items):
    if RERUNS <= 0 or not config.pluginmanager.hasplugin("rerunfailures"):
        return
    for item in items:
        if item.get_closest_marker("ros_graph") is not None and item.get_closest_marker("flaky") is None:
            item.add_marker(pytest.mark.flaky(reruns=RERUNS, reruns_delay=2))


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    item._steal_start = _cpu_times()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.failed and item.get_closest_marker("ros_graph") is not None:
        crash = getattr(report.longrepr, "reprcrash", None)
        _FAILED_ATTEMPTS.append((item.nodeid, report.when, crash.message.splitlines()[0][:600] if crash else ""))
    if report.failed:
        steal = _steal_since(getattr(item, "_steal_start", None))
        report.sections.append(("host", f"the hypervisor took (steal) {steal} from setup to this phase of the test"))


_FAILED_ATTEMPTS: list[tuple[str, str, str]] = []  # (test, phase, the first line of its error) of every failed try


def pytest_terminal_summary(terminalreporter):
    for nodeid, when, message in _FAILED_ATTEMPTS:  # (a rerun that passed hides its first error otherwise)
        terminalreporter.write_line(f"failed try ({when}): {nodeid}: {message}")
    terminalreporter.write_line(f"host: the hypervisor took (steal) {_steal_since(_RUN_START)} during this run")
