"""Bounded waits on rclpy futures from a thread that is not the executor's (the demo, the replay, tests).

:func:`on_executor` runs a call on the executor's own thread: rclpy's ActionClient records a goal's
(and a result request's) future after sending it, so called from another thread the answer can be
taken and dropped first ("Ignoring unexpected goal response"; the demo then waited for a result that
had come).  No rclpy import: any executor with ``create_task`` and ``wake`` serves.
"""

from __future__ import annotations

import time


def wait(future, timeout: float, what: str):
    """The result of ``future`` (anything with ``done()`` and ``result()``); TimeoutError after
    ``timeout`` [s], naming ``what``."""
    end = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > end:
            raise TimeoutError(f"no answer for {what} within {timeout:g} s")
        time.sleep(0.005)
    return future.result()


def on_executor(executor, fn, timeout: float = 10.0):
    """fn() run on ``executor``'s thread; its return value (e.g. the future a ``send_goal_async`` made)."""
    task = executor.create_task(fn)
    executor.wake()
    return wait(task, timeout, f"the executor to run {getattr(fn, '__name__', fn)}")
