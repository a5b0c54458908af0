"""The planner node's planning machine, without ROS: one planning slot, a worker thread, a
publisher thread.

    worker = PlanningWorker(clock=lambda: node.get_clock().now().to_msg(), log=node.get_logger())
    answer = worker.submit(PlanningTask(scene, "ce", publish=on_plan))  # blocks, bounded
    ...
    worker.shutdown()

* One plan at a time: :meth:`PlanningWorker.submit` while another task holds the slot answers
  BUSY at once (no queue), so a caller knows immediately that its plan is not coming.
* The worker thread owns the BitePlanner: its pybullet client is not thread-safe, so it is
  created, used and closed only there.  The caller waits on an event for at most
  ``(timeout or rrt_timeout) + sampling_timeout + response_margin`` s; if that runs out it
  gets TIMEOUT, the slot stays taken until the worker is really done, and that late plan is
  not published (the caller was told there is none).
* A successful plan is handed to the task's ``publish`` on the publisher thread once its
  caller has been answered, so the worker takes the next task at once; every outcome is
  logged there too.
* Anything raised while planning becomes PLANNING_FAILED with its message (the traceback goes
  to the log): a node built on this never dies on a request.  :meth:`shutdown` answers a
  waiting caller PLANNING_FAILED "shutting down", and later callers BUSY.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from bite_transfer_core.frames import ARM_JOINT_NAMES

from bite_transfer_planner.costs.model import Weights
from bite_transfer_planner.pipeline import BitePlanner, PlanResult, Status
from bite_transfer_planner.scene import Scene

RESPONSE_MARGIN = 5.0  # [s] added to the planning budgets for the caller's wait


@dataclass
class PlanningTask:
    """One plan to make: the arguments of BitePlanner.plan (``start_q`` (7,) [rad] or None =
    home; ``timeout`` [s] or None = the planner's budgets), ``publish(result, stamp)`` for a
    successful plan once the caller has its answer, and a label for the log line."""

    scene: Scene
    method: str = "ce"
    weights: Weights | None = None
    seed: int = 0
    timeout: float | None = None
    start_q: np.ndarray | None = None
    publish: Callable[[PlanResult, object], None] | None = None
    label: str = ""


@dataclass(frozen=True)
class Answer:
    """The outcome of a task: the PlanResult and the ``clock()`` stamp taken when it was planned
    (None when it was not planned: BUSY, TIMEOUT, shutdown)."""

    result: PlanResult
    stamp: object = None


@dataclass
class _Job:
    task: PlanningTask
    started: float  # time.monotonic()
    done: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)
    answer: Answer | None = None
    abandoned: bool = False  # the caller got TIMEOUT: do not publish


def failed(message: str) -> Answer:
    return Answer(PlanResult(Status.PLANNING_FAILED, message))


class PlanningWorker:
    """The slot, the worker thread (owns the BitePlanner made by ``planner_factory``) and the
    publisher thread.  ``clock()`` stamps each plan (the node's ROS time); ``log`` has
    debug/info/warning/error (an rclpy logger or a logging.Logger)."""

    def __init__(self, clock: Callable[[], object] = lambda: None, log=None,
                 planner_factory: Callable[[], BitePlanner] = BitePlanner, response_margin: float = RESPONSE_MARGIN):
        self._clock = clock
        self._log = log if log is not None else logging.getLogger(__name__)
        self._factory = planner_factory
        self._margin = float(response_margin)
        self._slot_lock = threading.Lock()
        self._job: _Job | None = None
        self._jobs: queue.Queue = queue.Queue()
        self._announce: queue.Queue = queue.Queue()
        self._stopping = threading.Event()
        self._worker = threading.Thread(target=self._worker_loop, name="planner-worker", daemon=True)
        self._publisher = threading.Thread(target=self._publisher_loop, name="planner-publisher", daemon=True)
        self._publisher.start()
        self._worker.start()

    @property
    def busy(self) -> bool:
        """A task holds the slot (it is being planned, or planned late after a TIMEOUT)."""
        return self._job is not None

    def wait_bound(self, task: PlanningTask) -> float:
        """[s] how long :meth:`submit` waits for ``task``."""
        params = task.scene.params
        return (task.timeout or params.rrt_timeout) + params.sampling_timeout + self._margin

    def submit(self, task: PlanningTask) -> Answer:
        """Plan ``task`` on the worker thread and wait for it (at most :meth:`wait_bound` s)."""
        with self._slot_lock:
            if self._stopping.is_set():
                return Answer(PlanResult(Status.BUSY, "node shutting down"))
            if self._job is not None:
                return Answer(PlanResult(Status.BUSY, f"busy: planning another request for "
                                                      f"{time.monotonic() - self._job.started:.1f} s; retry later"))
            job = self._job = _Job(task, time.monotonic())
        self._jobs.put(job)
        wait = self.wait_bound(task)
        if not job.done.wait(wait):
            with job.lock:
                if job.answer is None:
                    job.abandoned = True
            if job.abandoned:
                message = (f"no result within {wait:.1f} s (planning budget + sampling budget + margin); "
                           "the planner stays busy until it finishes")
                self._log.warning(message)
                return Answer(PlanResult(Status.TIMEOUT, message))
        return job.answer

    def shutdown(self, timeout: float = 2.0) -> None:
        """Stop both threads (waiting at most ``timeout`` s for each); a caller still waiting
        gets PLANNING_FAILED "planner node shutting down"."""
        self._stopping.set()
        with self._slot_lock:
            job = self._job
        if job is not None:
            with job.lock:
                if job.answer is None:
                    job.answer = failed("planner node shutting down")
            job.done.set()
        self._jobs.put(None)
        self._worker.join(timeout)
        self._announce.put(None)
        self._publisher.join(timeout)

    # --- worker thread ------------------------------------------------------------------
    def _worker_loop(self) -> None:
        planner, error = self._make_planner()
        try:
            while not self._stopping.is_set():
                job = self._jobs.get()
                if job is None or self._stopping.is_set():
                    break
                planned = False
                try:
                    if planner is None:
                        planner, error = self._make_planner()
                    if planner is None:
                        answer = failed(f"could not create the planner: {error}")
                    else:
                        answer, planned = self._plan(planner, job.task)
                except Exception as exc:  # the request boundary: report the bug, keep serving
                    self._log.error(f"planning failed: {exc}\n{traceback.format_exc()}")
                    answer = failed(f"{type(exc).__name__}: {exc}")
                self._finish(job, answer)
                if planned:
                    self._announce.put((job, answer))
        finally:
            if planner is not None:
                planner.close()

    def _make_planner(self) -> tuple[BitePlanner | None, str]:
        t0 = time.perf_counter()
        try:
            planner = self._factory()
        except Exception as exc:  # answered PLANNING_FAILED with this message; retried on the next task
            self._log.error(f"could not create the BitePlanner: {exc}\n{traceback.format_exc()}")
            return None, f"{type(exc).__name__}: {exc}"
        self._log.info(f"planner ready ({time.perf_counter() - t0:.2f} s to load the robot)")
        return planner, ""

    def _plan(self, planner: BitePlanner, task: PlanningTask) -> tuple[Answer, bool]:
        """(the answer, whether it was planned) for ``task``."""
        if task.start_q is not None:
            q = np.asarray(task.start_q, float)
            lo, hi = planner.robot.lower, planner.robot.upper
            out = np.flatnonzero((q < lo) | (q > hi))
            if out.size:
                k = int(out[0])
                return Answer(PlanResult(Status.INVALID_REQUEST, f"start.position: {ARM_JOINT_NAMES[k]} = {q[k]:.3f} "
                                         f"rad outside its limits [{lo[k]:.3f}, {hi[k]:.3f}]")), False
        try:
            result = planner.plan(task.scene, task.method, task.weights, task.seed, task.timeout, task.start_q)
        finally:
            task.scene.close()
        if not isinstance(result, PlanResult):
            raise TypeError(f"BitePlanner.plan returned {type(result).__name__}, not a PlanResult")
        if result.status is Status.SUCCESS and result.plan is None:
            result = PlanResult(Status.PLANNING_FAILED, "planner reported SUCCESS without a plan",
                                timings=result.timings)
        return Answer(result, self._clock()), True

    def _finish(self, job: _Job, answer: Answer) -> None:
        with job.lock:
            if job.answer is None:  # not already answered by shutdown()
                job.answer = answer
        with self._slot_lock:
            if self._job is job:
                self._job = None
        job.done.set()

    # --- publisher thread ---------------------------------------------------------------
    def _publisher_loop(self) -> None:
        """Log every planned outcome and publish successful plans, in order, after their answer."""
        while True:
            item = self._announce.get()
            if item is None:
                break
            job, answer = item
            try:
                self._announce_one(job, answer)
            except Exception as exc:  # logged; the node keeps serving
                self._log.error(f"publishing the plan failed: {exc}\n{traceback.format_exc()}")

    def _announce_one(self, job: _Job, answer: Answer) -> None:
        result, task = answer.result, job.task
        total = result.timings.get("total", float("nan"))
        label = f" ({task.label})" if task.label else ""
        if result.status is Status.SUCCESS:
            self._log.info(f"{task.method}: SUCCESS in {total:.2f} s, J_C {result.plan.comfort_cost:.3f} "
                           f"J_E {result.plan.efficiency_cost:.3f} total {result.plan.total_cost:.3f}, "
                           f"{len(result.alternatives)} alternatives{label}: {result.message}")
        else:
            self._log.warning(f"{task.method}: {result.status.name} after {total:.2f} s: {result.message}{label}")
        with job.lock:
            late = job.abandoned
        if late:
            self._log.warning(f"{task.method}: finished after its caller got TIMEOUT; not published")
        elif result.status is Status.SUCCESS and task.publish is not None:
            task.publish(result, answer.stamp)
