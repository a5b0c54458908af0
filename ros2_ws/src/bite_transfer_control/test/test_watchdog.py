"""The watchdog's decisions: every fault code, warnings, latching, refused and accepted resets,
the e-stop, the tare; the stale and frozen F/T stream, the compensated wrench's overload check and
its raw fallback, the mouth during a transfer (issue 11 item 4)."""

from __future__ import annotations

import numpy as np
import pytest
from bite_transfer_control.watchdog import (
    FAULT_CMD_INVALID,
    FAULT_CMD_OVERSPEED,
    FAULT_ESTOP,
    FAULT_FT_FROZEN,
    FAULT_FT_INVALID,
    FAULT_FT_OVERLOAD,
    FAULT_FT_STALE,
    FAULT_MOUTH_LOST,
    FAULT_MOUTH_STALE,
    OK,
    SOURCE_COMPENSATED,
    SOURCE_RAW_TARE,
    WARN,
    Watchdog,
    WatchdogParams,
)

PAYLOAD = np.array([0.1, -0.3, -0.6, 0.01, 0.02, 0.0])  # fork + food weight and bias, raw [N, N m]
NOISE = np.array([1e-3, -1e-3, 1e-3, 0.0, 0.0, 1e-5])  # a real sensor's readings always change a little


def reading(k: int = 1) -> np.ndarray:
    """The payload's raw reading with the k-th bit of noise (no two consecutive ones equal)."""
    return PAYLOAD + (k % 7) * NOISE


def healthy(now=0.0) -> Watchdog:
    wd = Watchdog()
    wd.on_ft(PAYLOAD, now)
    wd.on_mouth(True, now)
    wd.on_cmd([0.02, 0.0, -0.03, 0.0, 0.1, 0.0], now)
    return wd


def test_healthy_streams_are_ok_and_the_payload_is_tared():
    st = healthy().check(0.05)
    assert st.level == OK and not st.stop and st.faults == ()
    assert st.values["force"] == pytest.approx(0.0)


def test_no_or_stale_ft_is_a_fault():
    assert Watchdog().check(0.0).faults == (FAULT_FT_STALE,)
    wd = healthy()
    st = wd.check(0.2)  # 0.2 s without a reading, limit 0.1 s
    assert st.stop and FAULT_FT_STALE in st.faults and "0.200 s old" in st.message


def test_overload_beyond_the_tare_and_the_warning_before_it():
    wd = healthy()
    wd.on_ft(PAYLOAD + [0.0, 0.0, 2.0, 0, 0, 0], 0.01)  # 2.0 N: above 60 % of 3 N
    st = wd.check(0.01)
    assert st.level == WARN and "2.00 N" in st.message
    wd.on_ft(PAYLOAD + [2.5, 0.0, 2.0, 0, 0, 0], 0.02)  # 3.2 N
    st = wd.check(0.02)
    assert st.stop and st.faults == (FAULT_FT_OVERLOAD,) and "force 3.20 N (limit 3)" in st.message
    wd.on_ft(PAYLOAD + [0, 0, 0, 0.0, 0.6, 0.0], 0.03)  # torque 0.6 N m
    assert FAULT_FT_OVERLOAD in wd.check(0.03).faults


def test_faults_latch_until_a_reset_with_no_cause_left():
    wd = healthy()
    wd.on_ft(PAYLOAD + [0, 0, 6.0, 0, 0, 0], 0.01)
    assert wd.check(0.01).stop
    wd.on_ft(PAYLOAD, 0.02)  # the force is gone ...
    st = wd.check(0.02)
    assert st.stop and st.level == "FAULT" and "latched" in st.message  # ... but the fault stays
    ok, msg = wd.reset(0.02)
    assert ok, msg
    assert wd.check(0.03).level == OK


def test_reset_is_refused_while_the_cause_persists_and_never_re_tares():
    wd = healthy()
    wd.on_ft(PAYLOAD + [0, 0, 6.0, 0, 0, 0], 0.01)
    wd.check(0.01)
    ok, msg = wd.reset(0.01)
    assert not ok and msg.startswith("reset refused: FT_OVERLOAD: force 6.00 N")
    assert wd.check(0.02).stop  # still stopped


def test_nan_readings_and_commands_are_faults():
    wd = healthy()
    wd.on_ft([np.nan, 0, 0, 0, 0, 0], 0.01)
    assert FAULT_FT_INVALID in wd.check(0.01).faults
    wd = healthy()
    wd.on_ft([1.0, 2.0], 0.01)  # malformed
    assert FAULT_FT_INVALID in wd.check(0.01).faults
    wd = healthy()
    wd.on_cmd([np.inf, 0, 0, 0, 0, 0], 0.01)
    assert FAULT_CMD_INVALID in wd.check(0.01).faults


def test_overspeed_commands_and_stale_commands():
    wd = healthy()
    wd.on_cmd([0.08, 0.08, 0.0, 0.0, 0.0, 0.0], 0.01)  # 0.113 m/s > 0.1
    st = wd.check(0.01)
    assert st.faults == (FAULT_CMD_OVERSPEED,) and "0.113 m/s" in st.message
    wd.on_cmd([0.0, 0.0, 0.0, 0.0, 0.0, 1.5], 0.02)
    assert FAULT_CMD_OVERSPEED in wd.check(0.02).faults
    wd = healthy()
    wd.on_cmd([0.5, 0, 0, 0, 0, 0], 0.0)
    wd.on_ft(reading(), 0.9)
    wd.on_mouth(True, 0.9)
    assert wd.check(0.9).level == OK  # 0.9 s old: no longer a current command


def test_mouth_is_watched_only_during_a_bite():
    wd = healthy()
    wd.on_mouth(False, 0.01)
    assert wd.check(0.01).level == OK
    wd.mouth_required = True
    assert wd.check(0.02).faults == (FAULT_MOUTH_LOST,)
    wd = healthy()
    wd.mouth_required = True
    wd.on_ft(reading(), 0.6)
    st = wd.check(0.6)
    assert st.faults == (FAULT_MOUTH_STALE,) and "0.600 s old" in st.message


def test_estop_latches_and_reset_releases_it():
    wd = healthy()
    wd.estop("operator pressed stop")
    st = wd.check(0.01)
    assert st.stop and st.faults == (FAULT_ESTOP,) and "operator pressed stop" in st.message
    ok, _ = wd.reset(0.01)
    assert ok and wd.check(0.02).level == OK


def test_a_refused_reset_keeps_the_estop():
    wd = healthy()
    wd.estop()
    wd.on_ft(PAYLOAD + [0, 0, 9.0, 0, 0, 0], 0.01)
    ok, _ = wd.reset(0.01)
    assert not ok
    assert set(wd.check(0.01).faults) == {FAULT_ESTOP, FAULT_FT_OVERLOAD}


def test_tare_moves_the_zero():
    wd = healthy()
    wd.on_ft(PAYLOAD + [0, 0, 2.0, 0, 0, 0], 0.01)  # a heavier bite after re-acquisition
    assert wd.tare()
    wd.on_ft(PAYLOAD + [0, 0, 2.0, 0, 0, 0], 0.02)
    assert wd.check(0.02).values["force"] == pytest.approx(0.0)


def test_params_are_validated():
    with pytest.raises(ValueError, match="max_force"):
        WatchdogParams(max_force=0.0)
    with pytest.raises(ValueError, match="warn_fraction"):
        WatchdogParams(warn_fraction=1.5)


# ----------------------------------------------------------------------------- issue 11 rules
def test_defaults_are_the_issues_limits():
    p = WatchdogParams()
    assert (p.max_force, p.max_torque, p.ft_timeout) == (3.0, 0.5, 0.05)


def test_the_stream_is_stale_after_50_ms_without_a_reading():
    wd = healthy()
    assert wd.check(0.049).level == OK
    st = wd.check(0.051)
    assert st.faults == (FAULT_FT_STALE,) and "0.051 s old (limit 0.05 s)" in st.message


def test_no_reading_yet_is_a_fault_that_the_first_readings_clear_without_a_reset():
    wd = Watchdog()
    st = wd.check(0.0)
    assert st.stop and st.faults == (FAULT_FT_STALE,) and "no F/T reading yet" in st.message
    assert wd.latched == ()
    wd.on_ft(reading(), 0.1)
    assert wd.check(0.1).level == OK  # nothing had gone wrong: nothing to acknowledge


def test_a_frozen_stream_faults_while_messages_keep_coming():
    wd = Watchdog()
    t = 0.0
    for k in range(50):  # 0.1 s of a healthy 500 Hz stream
        wd.on_ft(reading(k), t)
        assert wd.check(t).level == OK
        t += 0.002
    frozen_at = t - 0.002  # the last reading whose values changed
    first_fault = None
    for _ in range(50):  # 0.1 s more, every message the same values (the stamps would go on)
        wd.on_ft(reading(49), t)
        st = wd.check(t)
        if st.stop and first_fault is None:
            first_fault = t
            assert st.faults == (FAULT_FT_FROZEN,) and "unchanged for" in st.message
            assert FAULT_FT_STALE not in st.faults and st.values["ft_age"] == pytest.approx(0.0)
        t += 0.002
    assert first_fault - frozen_at == pytest.approx(0.05, abs=0.0021)  # the first tick past ft_timeout
    ok, msg = wd.reset(t)
    assert not ok and "FT_FROZEN" in msg  # still frozen
    wd.on_ft(reading(50), t)  # it changes again
    assert wd.check(t).faults == (FAULT_FT_FROZEN,) and "latched" in wd.check(t).message
    ok, msg = wd.reset(t)
    assert ok, msg
    assert wd.check(t).level == OK


def test_nan_and_inf_readings_are_invalid_not_frozen():
    wd = healthy()
    for k in range(40):  # 80 ms of NaN: identical, but invalid is the cause
        wd.on_ft([np.nan] * 6, 0.002 * k)
    st = wd.check(0.08)
    assert st.faults == (FAULT_FT_INVALID,)
    wd = healthy()
    wd.on_ft([0.0, 0.0, np.inf, 0.0, 0.0, 0.0], 0.01)
    assert wd.check(0.01).faults == (FAULT_FT_INVALID,)


def test_the_compensated_force_is_checked_against_the_hard_limit():
    wd = healthy()
    wd.on_ft_compensated([0.0, 0.0, 0.1, 0.0, 0.0, 0.0], 0.0)
    st = wd.check(0.01)
    assert st.level == OK and st.values["force_source"] == SOURCE_COMPENSATED
    assert st.values["force"] == pytest.approx(0.1)
    wd.on_ft(reading(2), 0.02)
    wd.on_ft_compensated([1.2, 0.0, -1.6, 0.0, 0.0, 0.0], 0.02)  # 2.0 N: above 60 % of 3 N
    st = wd.check(0.02)
    assert st.level == WARN and "2.00 N" in st.message and "compensated" in st.message
    wd.on_ft_compensated([3.0, 4.0, 0.0, 0.0, 0.0, 0.0], 0.03)  # 5 N at the tips
    st = wd.check(0.03)
    assert st.faults == (FAULT_FT_OVERLOAD,) and "force 5.00 N (limit 3)" in st.message
    assert "at the fork tips" in st.message
    wd = healthy()
    wd.on_ft_compensated([0.0, 0.0, 0.0, 0.0, 0.6, 0.0], 0.01)  # 0.6 N m about the tips
    assert wd.check(0.01).faults == (FAULT_FT_OVERLOAD,)


def test_a_fresh_compensated_wrench_overrides_the_raw_tare_and_its_loss_falls_back_to_it():
    wd = healthy()
    # the fork turned: raw gravity moved 3.5 N away from the tare, but the compensator says 0.1 N
    turned = PAYLOAD + [0.0, 3.5, 0.0, 0.0, 0.0, 0.0]
    t = 0.0
    for k in range(10):
        wd.on_ft(turned + (k % 3) * NOISE, t)
        wd.on_ft_compensated([0.1, 0.0, 0.0, 0.0, 0.0, 0.0], t)
        st = wd.check(t)
        assert st.level == OK and st.values["force_source"] == SOURCE_COMPENSATED
        t += 0.002
    last_compensated = t - 0.002
    while t - last_compensated <= 0.05:  # the compensator stops; raw goes on
        wd.on_ft(turned + (round(t * 500) % 3) * NOISE, t)
        assert wd.check(t).level == OK
        t += 0.002
    wd.on_ft(turned, t)
    st = wd.check(t)  # no fresh compensated wrench: the raw reading against the tare
    assert st.faults == (FAULT_FT_OVERLOAD,) and st.values["force_source"] == SOURCE_RAW_TARE
    assert "raw, beyond the tare" in st.message


def test_a_non_finite_compensated_wrench_is_invalid():
    wd = healthy()
    wd.on_ft_compensated([np.nan, 0.0, 0.0, 0.0, 0.0, 0.0], 0.01)
    st = wd.check(0.01)
    assert st.faults == (FAULT_FT_INVALID,) and "compensated" in st.message


def test_the_mouth_is_required_while_a_transfer_is_active():
    wd = Watchdog()
    wd.on_ft(reading(), 0.0)
    wd.on_transfer(True)
    st = wd.check(0.01)
    assert st.faults == (FAULT_MOUTH_STALE,) and "no /mouth_state" in st.message
    wd.on_transfer(False)  # the transfer ends: the cause is gone, the fault stays latched
    wd.on_ft(reading(2), 0.02)
    assert wd.check(0.02).faults == (FAULT_MOUTH_STALE,)
    assert wd.reset(0.02)[0]
    wd.on_transfer(True)
    wd.on_mouth(True, 0.03)
    wd.on_ft(reading(3), 0.03)
    assert wd.check(0.03).level == OK
    wd.on_mouth(False, 0.04)
    wd.on_ft(reading(4), 0.04)
    assert wd.check(0.04).faults == (FAULT_MOUTH_LOST,)
    ok, msg = wd.reset(0.04)
    assert not ok and "MOUTH_LOST" in msg


def test_malformed_inputs_are_faults_not_exceptions():
    wd = healthy()
    wd.on_cmd("fast", 0.01)
    wd.on_ft_compensated(None, 0.01)
    st = wd.check(0.01)
    assert set(st.faults) == {FAULT_CMD_INVALID, FAULT_FT_INVALID}


def test_every_cause_at_once_is_listed_one_line_each():
    wd = healthy()
    wd.estop("operator")
    wd.on_cmd([0.5, 0, 0, 0, 0, 0], 0.01)
    wd.on_transfer(True)
    wd.on_mouth(False, 0.01)
    st = wd.check(0.2)  # F/T stale too
    assert st.faults == (FAULT_CMD_OVERSPEED, FAULT_ESTOP, FAULT_FT_STALE, FAULT_MOUTH_LOST)
    assert len(st.message.splitlines()) == 4
