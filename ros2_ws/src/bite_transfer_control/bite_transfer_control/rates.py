"""Achieved message rates (node-free): the figures the nodes report on /diagnostics and the
benchmarks print (median and 1st percentile of the per-interval rates)."""

from __future__ import annotations

import threading
import time

import numpy as np

SLOW_RATE = 250.0  # [Hz] the control loops' bar for their 1st percentile (issue 11)


class RateMeter:
    """Wall times of a stream's messages; ``report()`` gives the median and 1st percentile of the
    per-interval rates [Hz] since the last report (what a subscriber with no delay would see),
    the number of intervals and how many were slower than ``slow`` [Hz]: summed over reports,
    the share of slow intervals is exact (the 1st percentile over all of them is at least
    ``slow`` when at most 1 % are slower), where per-report percentiles cannot be pooled."""

    def __init__(self, slow: float = SLOW_RATE):
        self.slow = slow
        self._times: dict[str, list[float]] = {}
        self._lock = threading.Lock()

    def tick(self, name: str, t: float | None = None) -> None:
        """A message of ``name`` now (or at ``t`` [s, monotonic])."""
        t = time.monotonic() if t is None else t
        with self._lock:
            self._times.setdefault(name, []).append(t)

    def report(self) -> dict:
        with self._lock:
            times, self._times = self._times, {k: v[-1:] for k, v in self._times.items()}
        out = {}
        for name, ts in sorted(times.items()):
            d = np.diff(ts)
            d = d[d > 0]
            if len(d):
                rate = 1.0 / d
                out[f"{name} rate median [Hz]"] = round(float(np.median(rate)), 1)
                out[f"{name} rate p1 [Hz]"] = round(float(np.percentile(rate, 1)), 1)
                out[f"{name} intervals"] = int(len(d))
                out[f"{name} intervals under {self.slow:g} Hz"] = int(np.sum(rate < self.slow))
        return out
