"""The planner node's planning machine (worker.PlanningWorker) on its own, with the real
BitePlanner: one slot (BUSY), invalid starts, the bounded wait (TIMEOUT, a late plan is not
published), shutdown, and failures answered PLANNING_FAILED.  Small budgets (N = 30, K = 3)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.pipeline import Status
from bite_transfer_planner.scene import Scene
from bite_transfer_planner.worker import PlanningTask, PlanningWorker

SMALL = PlannerParams(n_samples=30, n_clusters=3)


class Log:
    """Collects what the worker logs (it takes any object with debug/info/warning/error)."""

    def __init__(self):
        self.lines: list[tuple[str, str]] = []

    def _add(self, level):
        return lambda text: self.lines.append((level, text))

    def __getattr__(self, level):
        if level in ("debug", "info", "warning", "error"):
            return self._add(level)
        raise AttributeError(level)

    def has(self, level: str, part: str) -> bool:
        return any(lv == level and part in text for lv, text in self.lines)


class Published:
    def __init__(self):
        self.items: list = []
        self.event = threading.Event()

    def __call__(self, result, stamp):
        self.items.append((result, stamp))
        self.event.set()


def task(publish=None, params=SMALL, **kw) -> PlanningTask:
    return PlanningTask(Scene.build("carrot", "vertical", params=params), kw.pop("method", "distance"),
                        seed=kw.pop("seed", 4), publish=publish, **kw)


@pytest.fixture
def log():
    return Log()


@pytest.fixture
def worker(log):
    stamps = iter(range(1000))
    w = PlanningWorker(clock=lambda: next(stamps), log=log)
    try:
        yield w
    finally:
        w.shutdown()


def submit_in_thread(worker, t):
    out = {}
    th = threading.Thread(target=lambda: out.setdefault("answer", worker.submit(t)))
    th.start()
    return th, out


def wait_until(predicate, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not reached in time"
        time.sleep(0.005)


def test_success_is_answered_then_published(log):
    worker = PlanningWorker(clock=lambda: "stamp-1", log=log)
    try:
        slot_taken_at_publish = []

        class AfterAnswer(Published):
            def __call__(self, result, stamp):
                slot_taken_at_publish.append(worker.busy)  # False: the caller has its answer
                super().__call__(result, stamp)

        published = AfterAnswer()
        answer = worker.submit(task(published))
        assert answer.result.status is Status.SUCCESS, answer.result.message
        assert answer.stamp == "stamp-1" and answer.result.plan.method == "distance"
        assert published.event.wait(5.0)
        assert published.items == [(answer.result, "stamp-1")] and slot_taken_at_publish == [False]
        wait_until(lambda: log.has("info", "distance: SUCCESS"))
        assert not worker.busy
    finally:
        worker.shutdown()


def test_second_task_while_planning_is_busy_at_once(worker):
    th, out = submit_in_thread(worker, task(params=PlannerParams()))
    wait_until(lambda: worker.busy)
    t0 = time.monotonic()
    busy = worker.submit(task())
    assert busy.result.status is Status.BUSY and busy.result.message.startswith("busy: planning another request")
    assert time.monotonic() - t0 < 0.5
    th.join(30.0)
    assert out["answer"].result.status is Status.SUCCESS, out["answer"].result.message
    assert worker.submit(task()).result.status is Status.SUCCESS  # the slot is free again


def test_start_outside_the_joint_limits_is_invalid_and_not_published(worker):
    q = np.zeros(7)
    q[3] = 2.5
    published = Published()
    answer = worker.submit(task(published, start_q=q))
    assert answer.result.status is Status.INVALID_REQUEST
    assert answer.result.message.startswith("start.position: panda_joint4 = 2.500 rad outside its limits [")
    unknown = worker.submit(task(published, method="teleport"))
    assert unknown.result.status is Status.INVALID_REQUEST and unknown.result.message.startswith("method: unknown")
    time.sleep(0.1)
    assert not published.items


def test_wait_runs_out_the_slot_stays_taken_and_the_late_plan_is_not_published(log):
    # A wait bound (budgets + margin = 0.05 s) far shorter than the plan: a full ce plan (N = 150)
    # after the worker has loaded the robot.
    full = PlannerParams()
    margin = 0.05 - full.rrt_timeout - full.sampling_timeout
    worker = PlanningWorker(log=log, response_margin=margin)
    try:
        published = Published()
        late = worker.submit(task(published, params=full, method="ce"))
        assert late.result.status is Status.TIMEOUT and late.result.message.startswith("no result within")
        assert worker.busy, "the slot is freed only when the worker is done"
        assert worker.submit(task()).result.status is Status.BUSY
        wait_until(lambda: log.has("warning", "not published"))
        assert not published.items and not worker.busy
    finally:
        worker.shutdown()


def test_shutdown_releases_a_waiting_caller(worker):
    th, out = submit_in_thread(worker, task(params=PlannerParams()))
    wait_until(lambda: worker.busy)
    worker.shutdown()
    th.join(5.0)
    assert not th.is_alive()
    assert out["answer"].result.status is Status.PLANNING_FAILED
    assert out["answer"].result.message == "planner node shutting down"
    after = worker.submit(task())
    assert after.result.status is Status.BUSY and after.result.message == "node shutting down"


def test_an_exception_while_planning_is_planning_failed_and_the_worker_goes_on(worker, log):
    answer = worker.submit(task(seed=-1))  # numpy refuses a negative seed deep inside the pipeline
    assert answer.result.status is Status.PLANNING_FAILED
    assert answer.result.message == "ValueError: expected non-negative integer"
    assert log.has("error", "Traceback")
    assert worker.submit(task()).result.status is Status.SUCCESS


def test_a_planner_that_cannot_be_created_is_planning_failed(log):
    def no_robot():
        raise OSError("panda.urdf: not found")

    worker = PlanningWorker(log=log, planner_factory=no_robot)
    try:
        answer = worker.submit(task())
        assert answer.result.status is Status.PLANNING_FAILED
        assert answer.result.message == "could not create the planner: OSError: panda.urdf: not found"
        assert log.has("error", "could not create the BitePlanner")
    finally:
        worker.shutdown()
