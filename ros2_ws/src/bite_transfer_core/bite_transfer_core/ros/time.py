"""Conversions between seconds and builtin_interfaces Time/Duration (one place for the rounding)."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Duration


def split_seconds(t: float) -> tuple[int, int]:
    """t [s] (finite, >= 0) -> (sec, nanosec) with 0 <= nanosec < 1e9, rounded to the nanosecond."""
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return int(sec), nsec


def duration_msg(t: float) -> Duration:
    """t [s] -> builtin_interfaces/Duration."""
    sec, nsec = split_seconds(t)
    return Duration(sec=sec, nanosec=nsec)


def to_seconds(stamp) -> float:
    """builtin_interfaces Time or Duration -> seconds [s]."""
    return stamp.sec + stamp.nanosec * 1e-9


def to_nanoseconds(stamp) -> int:
    """builtin_interfaces Time or Duration -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
