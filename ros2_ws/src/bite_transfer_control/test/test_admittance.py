"""Eqs. 19-20: the dead band, the PID outside it, the hand-over, the bounds, and a closed loop
against a spring-like mouth that keeps the contact force at the band's edge."""

from __future__ import annotations

import numpy as np
import pytest
from bite_transfer_control.admittance import FORCE, PASS_THROUGH, AdmittanceFilter, AdmittanceParams, deadband
from bite_transfer_control.kinematic import run_contact

NOMINAL = np.array([0.01, -0.02, 0.03, 0.1, 0.0, -0.2])


def test_deadband_is_eq_20():
    e = deadband([0.1, 0.3, -0.4], 0.25)
    np.testing.assert_allclose(e, [0.0, 0.05, -0.15], atol=1e-15)
    np.testing.assert_array_equal(deadband([0.25, -0.25, 0.0], 0.25), [0.0, 0.0, 0.0])
    # vectorised over leading axes
    assert deadband(np.ones((5, 3)), 0.25).shape == (5, 3)


def test_inside_the_band_the_nominal_twist_passes():
    filt = AdmittanceFilter()
    twist, mode = filt.step([0.2, -0.24, 0.1], NOMINAL, 0.01)
    assert mode == PASS_THROUGH
    np.testing.assert_array_equal(twist, NOMINAL)


def test_outside_the_band_the_force_command_replaces_the_nominal_one():
    filt = AdmittanceFilter(AdmittanceParams(kp=0.05, max_speed=1.0))
    twist, mode = filt.step([0.0, 0.0, 1.25], NOMINAL, 0.01)
    assert mode == FORCE
    np.testing.assert_allclose(twist, [0.0, 0.0, 0.05 * 1.0, 0.0, 0.0, 0.0])  # along the force, linear only


def test_force_command_speed_is_bounded():
    filt = AdmittanceFilter(AdmittanceParams(kp=1.0, max_speed=0.03))
    twist, _ = filt.step([10.0, -10.0, 5.0], NOMINAL, 0.01)
    assert np.linalg.norm(twist[:3]) == pytest.approx(0.03)
    assert np.linalg.norm(twist[:3] / np.linalg.norm(twist[:3]) - np.array([9.75, -9.75, 4.75]) / np.linalg.norm(
        [9.75, -9.75, 4.75])) < 1e-12


def test_integral_accumulates_is_clamped_and_restarts_in_the_band():
    filt = AdmittanceFilter(AdmittanceParams(kp=0.0, ki=0.1, max_speed=10.0, integral_limit=0.5))
    v = [filt.step([0.0, 1.25, 0.0], NOMINAL, 0.1)[0][1] for _ in range(10)]
    np.testing.assert_allclose(v[:5], 0.1 * 0.1 * np.arange(1, 6))  # ki * e * t, e = 1 N
    assert max(v) == pytest.approx(0.1 * 0.5)  # clamped at 0.5 N s
    filt.step([0.0, 0.0, 0.0], NOMINAL, 0.1)  # back in the band
    assert filt.step([0.0, 1.25, 0.0], NOMINAL, 0.1)[0][1] == pytest.approx(0.1 * 0.1)


def test_derivative_is_filtered():
    p = AdmittanceParams(kp=0.0, kd=0.01, max_speed=10.0, derivative_tau=0.05)
    filt = AdmittanceFilter(p)
    filt.step([0.0, 0.0, 0.5], NOMINAL, 0.01)  # first contact: no derivative yet
    v = filt.step([0.0, 0.0, 1.5], NOMINAL, 0.01)[0][2]
    raw = 0.01 * (1.0 / 0.01)  # kd * de/dt of the unfiltered step
    assert 0.0 < v < raw
    assert v == pytest.approx(raw * 0.01 / (0.05 + 0.01))


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, 0], [np.inf, 0, 0]])
def test_non_finite_or_malformed_force_is_refused(bad):
    with pytest.raises(ValueError, match="force"):
        AdmittanceFilter().step(bad, NOMINAL, 0.01)


def test_bad_twist_dt_and_params_are_refused():
    with pytest.raises(ValueError, match="nominal_twist"):
        AdmittanceFilter().step([0, 0, 0], [0.0] * 5, 0.01)
    with pytest.raises(ValueError, match="dt"):
        AdmittanceFilter().step([0, 0, 0], NOMINAL, 0.0)
    with pytest.raises(ValueError, match="force_threshold"):
        AdmittanceParams(force_threshold=-0.1)
    with pytest.raises(ValueError, match="at least one gain"):
        AdmittanceParams(kp=0.0, ki=0.0, kd=0.0)


def test_closed_loop_keeps_the_contact_force_at_the_band_edge():
    p = AdmittanceParams(kp=0.05, force_threshold=0.25)
    _, with_filter = run_contact(AdmittanceFilter(p))
    _, without = run_contact(None)
    assert without.max() > 5.0  # the follower alone keeps pushing: 200 N/m x 4 s x 0.02 m/s
    # with it, the force reaches the band edge and stays there, never more than one tick's
    # push (200 N/m x 0.02 m/s x 1 ms = 0.004 N) above it
    assert with_filter.max() <= 0.25 + 0.0041
    assert with_filter[-1000:].min() >= 0.25 - 0.01  # in contact, at the edge: the bite is still offered
