"""The watchdog's decisions: every fault code, warnings, latching, refused and accepted resets,
the e-stop, the tare."""

from __future__ import annotations

import numpy as np
import pytest
from bite_transfer_control.watchdog import (
    FAULT_CMD_INVALID,
    FAULT_CMD_OVERSPEED,
    FAULT_ESTOP,
    FAULT_FT_INVALID,
    FAULT_FT_OVERLOAD,
    FAULT_FT_STALE,
    FAULT_MOUTH_LOST,
    FAULT_MOUTH_STALE,
    OK,
    WARN,
    Watchdog,
    WatchdogParams,
)

PAYLOAD = np.array([0.1, -0.3, -0.6, 0.01, 0.02, 0.0])  # fork + food weight and bias, raw [N, N m]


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
    wd.on_ft(PAYLOAD + [0.0, 0.0, 3.5, 0, 0, 0], 0.01)  # 3.5 N: above 60 % of 5 N
    st = wd.check(0.01)
    assert st.level == WARN and "3.50 N" in st.message
    wd.on_ft(PAYLOAD + [4.0, 0.0, 3.5, 0, 0, 0], 0.02)  # 5.3 N
    st = wd.check(0.02)
    assert st.stop and st.faults == (FAULT_FT_OVERLOAD,) and "force 5.32 N (limit 5)" in st.message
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
    wd.on_ft(PAYLOAD, 0.9)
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
    wd.on_ft(PAYLOAD, 0.6)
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
