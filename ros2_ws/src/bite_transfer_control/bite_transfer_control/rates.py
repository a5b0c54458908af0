"""Achieved message rates (node-free): the figures the nodes report on /diagnostics and the
benchmarks print (median and 1st percentile of the per-interval rates)."""

from __future__ import annotations

import threading
import time

import numpy as np


class RateMeter:
    """Wall times of a stream's messages; ``report()`` gives the median and 1st percentile of the
    per-interval rates [Hz] since the last report (what a subscriber with no delay would see)."""

    def __init__(self):
        self._times: dict[str, list[float]] = {}
        self._lock = threading.Lock()

    def tick(self, name: str) -> None:
        t = time.monotonic()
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
        return out
