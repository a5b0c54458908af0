"""RateMeter: per-report percentiles, and slow-interval counts that pool exactly over reports."""

import pytest
from bite_transfer_control.rates import RateMeter


def test_a_report_gives_the_rates_and_counts_the_slow_intervals():
    meter = RateMeter(slow=250.0)
    t = 0.0
    for k in range(201):
        meter.tick("loop", t)
        t += 0.010 if k in (50, 100, 150) else 0.002  # three 10 ms gaps among 2 ms steps
    r = meter.report()
    assert r["loop rate median [Hz]"] == pytest.approx(500.0, rel=1e-6)
    assert r["loop intervals"] == 200 and r["loop intervals under 250 Hz"] == 3
    assert r["loop rate p1 [Hz]"] < 250.0  # 1.5 % of the intervals: the 1st percentile is one of them


def test_the_next_report_starts_from_the_last_tick():
    meter = RateMeter()
    for k in range(11):
        meter.tick("loop", 0.002 * k)
    meter.report()
    meter.tick("loop", 0.022)
    r = meter.report()
    assert r["loop intervals"] == 1 and r["loop rate median [Hz]"] == pytest.approx(500.0, rel=1e-6)
    assert meter.report() == {}
