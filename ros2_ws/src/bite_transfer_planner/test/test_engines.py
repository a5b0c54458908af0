"""engines.py and ``--engine local|ray`` (issue 15, item 4): the same jobs give the same results on
local processes and on Ray tasks; a Ray worker killed mid-run has its job run again, and a job
lost on every attempt is reported (status WORKER_LOST), never dropped.

Ray listens on every interface and probes a public DNS address, so here it runs only inside a
loopback-only network namespace (ARCHITECTURE.md): each Ray test runs the real CLI under
``unshare -n`` with only ``lo`` up, a local Ray instance of 2 CPUs started by that CLI.  They are
skipped where this process may not make a network namespace (neither root nor user namespaces).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest
from bite_transfer_planner.cli import evaluate as evaluate_cli
from bite_transfer_planner.engines import Engine, Lost, Progress, run
from bite_transfer_planner.evaluation.runner import LOST_STATUS
from bite_transfer_planner.goals.learned_training import make_dataset

TIMING = {"plan_time"}  # the only fields of a record that depend on the machine
CMD = [sys.executable, "-m", "bite_transfer_planner.cli.evaluate", "--regimes", "ce,distance", "--no-progress"]


def _unshare_ok() -> bool:
    try:
        return subprocess.run(["unshare", "-n", "true"], capture_output=True, timeout=10).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


needs_netns = pytest.mark.skipif(not _unshare_ok(), reason="Ray runs here only in a loopback-only network "
                                                           "namespace, and unshare -n is not permitted")


def in_netns(argv: list[str]) -> list[str]:
    """``argv`` in a fresh network namespace with only loopback up (nothing reaches another address)."""
    return ["unshare", "-n", "bash", "-c", 'ip link set lo up && exec "$@"', "netns", *argv]


def _square(context, x: int) -> int:
    return x * x + (0 if context is None else context)


def test_local_engines_agree_and_count():
    state = Progress()
    one = dict(run(_square, [(i,) for i in range(7)], Engine("local", 1), progress=False, state=state))
    two = dict(run(_square, [(i,) for i in range(7)], Engine("local", 2), progress=False))
    assert one == two == {i: i * i for i in range(7)}
    assert state.done == 7 and state.lost == 0 and not state.interrupted


def test_the_dataset_is_the_same_on_every_engine():
    a = make_dataset(900, 3, 100, boundary_fraction=0.5)
    b = make_dataset(900, 3, 100, boundary_fraction=0.5, engine=Engine("local", 2))
    assert np.array_equal(a.X, b.X) and np.array_equal(a.y, b.y) and np.array_equal(a.groups, b.groups)
    assert a.meta == b.meta and a.meta["n_scenes"] == 9


@pytest.mark.parametrize("kwargs, words", [
    ({"name": "dask"}, "engine"), ({"workers": 0}, "workers"), ({"workers": 2.5}, "workers"),
    ({"name": "local", "address": "auto"}, "address"), ({"name": "ray", "address": " "}, "address"),
    ({"retries": -1}, "retries"),
])
def test_bad_engines_are_refused(kwargs, words):
    with pytest.raises(ValueError, match=words):
        Engine(**kwargs)


def test_the_cli_refuses_an_address_without_ray(tmp_path, capsys):
    assert evaluate_cli.main(["--trials", "1", "--address", "auto", "--out", str(tmp_path)]) == 2
    assert "address" in capsys.readouterr().err


def _records(path) -> dict:
    res = json.load(open(os.path.join(path, "results.json")))
    return {(r["trial"], r["regime"]): {k: v for k, v in r.items() if k not in TIMING} for r in res["records"]}, res


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The reference: 3 trials x (ce, distance) on 2 local processes."""
    out = tmp_path_factory.mktemp("local")
    assert evaluate_cli.main(["--trials", "3", "--regimes", "ce,distance", "--workers", "2", "--no-progress",
                              "--out", str(out)]) == 0
    return _records(out)[0]


@needs_netns
def test_ray_gives_the_local_engine_s_results(local_run, tmp_path):
    proc = subprocess.run(in_netns(CMD + ["--trials", "3", "--workers", "2", "--engine", "ray",
                                          "--out", str(tmp_path)]), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    ray_records, res = _records(tmp_path)
    assert res["timing"]["engine"] == "ray" and res["timing"]["workers"] == 2
    assert ray_records == local_run
    assert sum(r["status"] == "SUCCESS" for r in ray_records.values()) >= 4


@needs_netns
def test_the_dataset_generator_on_ray_makes_the_same_dataset(tmp_path):
    script = ("import sys, numpy as np\n"
              "from bite_transfer_planner.engines import Engine\n"
              "from bite_transfer_planner.goals.learned_training import make_dataset\n"
              "d = make_dataset(900, 3, 100, boundary_fraction=0.5, engine=Engine('ray', 2))\n"
              "np.savez(sys.argv[1], X=d.X, y=d.y, groups=d.groups)\n")
    path = tmp_path / "ray_dataset.npz"
    proc = subprocess.run(in_netns([sys.executable, "-c", script, str(path)]), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ray_set, local = np.load(path), make_dataset(900, 3, 100, boundary_fraction=0.5)
    assert np.array_equal(ray_set["X"], local.X) and np.array_equal(ray_set["y"], local.y)
    assert np.array_equal(ray_set["groups"], local.groups)


def _kill_one_busy_worker(proc: subprocess.Popen, after: float = 1.0, timeout: float = 240.0) -> int | None:
    """SIGKILL one Ray worker ``after`` s into its first task (``ray::_call``: engines' task); its pid."""
    end = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < end:
        busy = [p for p in psutil.process_iter(["pid", "cmdline"])
                if (p.info["cmdline"] or [""])[0].startswith("ray::_call")]
        if busy:
            time.sleep(after)
            try:
                busy[0].send_signal(signal.SIGKILL)
                return busy[0].pid
            except psutil.NoSuchProcess:
                continue
        time.sleep(0.05)
    return None


@needs_netns
@pytest.mark.parametrize("retries", [1, 0])
def test_a_killed_worker_s_plan_is_run_again_or_reported(local_run, tmp_path, retries):
    proc = subprocess.Popen(in_netns(CMD + ["--trials", "3", "--workers", "2", "--engine", "ray",
                                            "--retries", str(retries), "--out", str(tmp_path)]),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        killed = _kill_one_busy_worker(proc)
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed is not None, "no Ray task was seen running"
    assert proc.returncode == 0, out[-2000:] + err[-3000:]
    records, _ = _records(tmp_path)
    assert set(records) == set(local_run)  # every (trial, regime) accounted for
    lost = {k for k, r in records.items() if r["status"] == LOST_STATUS}
    if retries:
        assert not lost and records == local_run
    else:
        assert len(lost) == 1, lost
        (key,) = lost
        assert "WorkerCrashedError" in records[key]["message"] or "died" in records[key]["message"]
        assert f"trial {key[0]} {key[1]}" in err and "lost" in err
        assert {k: r for k, r in records.items() if k != key} == {k: r for k, r in local_run.items() if k != key}


def test_lost_is_what_a_failed_job_becomes():
    """(the Lost record: the named status and the reason, every figure None)"""
    from bite_transfer_planner.evaluation.runner import lost_plan
    from bite_transfer_planner.evaluation.trials import REGIMES, make_trials

    rec = lost_plan((make_trials(1, 0)[0], REGIMES["ce"], None, None), Lost("WorkerCrashedError: died", 2))
    assert rec["status"] == LOST_STATUS and "WorkerCrashedError" in rec["message"] and "2 attempts" in rec["message"]
    assert rec["total_cost"] is None and rec["trial"] == 0 and rec["regime"] == "ce"
