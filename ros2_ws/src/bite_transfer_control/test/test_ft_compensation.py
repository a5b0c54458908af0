"""F/T gravity and bias compensation (Appendix C, Eqs. 17-18): recovery of known payloads."""

import numpy as np
import pytest
from bite_transfer_control.ft_compensation import GRAVITY, calibrate, calibration_orientations

MASS = 0.062                                  # [kg] fork + a piece of carrot
COM = np.array([0.004, 0.085, -0.002])        # [m] in the sensor frame (fork along +y)
F_BIAS = np.array([0.8, -1.2, 2.5])           # [N]
T_BIAS = np.array([0.03, -0.02, 0.05])        # [N m]


def readings(R, rng=None, force_noise=0.0, torque_noise=0.0, external=None):
    u = np.einsum("nji,j->ni", R, GRAVITY)
    f = MASS * u + F_BIAS
    t = np.cross(COM, MASS * u) + T_BIAS
    if external is not None:
        f = f + external
    if rng is not None:
        f = f + rng.normal(scale=force_noise, size=f.shape)
        t = t + rng.normal(scale=torque_noise, size=t.shape)
    return f, t


def test_exact_readings_recover_mass_com_and_biases():
    R = calibration_orientations(8, 0.6)
    f, t = readings(R)
    cal = calibrate(f, t, R)
    assert cal.mass == pytest.approx(MASS, rel=1e-9)
    np.testing.assert_allclose(cal.com, COM, atol=1e-9)
    np.testing.assert_allclose(cal.force_bias, F_BIAS, atol=1e-9)
    np.testing.assert_allclose(cal.torque_bias, T_BIAS, atol=1e-9)
    assert cal.residual_force < 1e-9 and cal.residual_torque < 1e-9 and cal.n_poses == 8


def test_noisy_readings_like_an_ati_mini45():
    """ATI Mini45 resolution ~0.02 N / 0.0005 N m; 12 poses."""
    rng = np.random.default_rng(0)
    R = calibration_orientations(12, 0.7)
    f, t = readings(R, rng, force_noise=0.02, torque_noise=0.0005)
    cal = calibrate(f, t, R)
    assert abs(cal.mass - MASS) < 0.004            # better than 4 g
    assert np.linalg.norm(cal.com - COM) < 0.01    # within 1 cm
    assert np.linalg.norm(cal.force_bias - F_BIAS) < 0.05
    assert np.linalg.norm(cal.torque_bias - T_BIAS) < 0.002
    assert 0.01 < cal.residual_force < 0.04


def test_compensation_leaves_only_the_external_wrench():
    R = calibration_orientations(8, 0.6)
    cal = calibrate(*readings(R), R)
    # a new pose, at rest: nothing external
    r_new = calibration_orientations(5, 1.1)[3:4]
    f, t = readings(r_new)
    fe, te = cal.compensate(f, t, r_new)
    np.testing.assert_allclose(fe, 0.0, atol=1e-9)
    np.testing.assert_allclose(te, 0.0, atol=1e-9)
    # the mouth pushes back on the fork with 1.5 N along -z of the sensor
    push = np.array([0.0, 0.0, -1.5])
    f, t = readings(r_new, external=push)
    fe, _ = cal.compensate(f[0], t[0], r_new[0])  # single readings work too
    np.testing.assert_allclose(fe, push, atol=1e-9)


def test_paper_model_with_a_known_lever():
    """The paper's 7 unknowns: mass and biases with the centre of mass on a known lever r."""
    R = calibration_orientations(8, 0.6)
    f, t = readings(R)
    cal = calibrate(f, t, R, com=COM)
    assert cal.mass == pytest.approx(MASS, rel=1e-9)
    np.testing.assert_allclose(cal.torque_bias, T_BIAS, atol=1e-9)
    np.testing.assert_allclose(cal.com, COM)


def test_bad_input_is_refused_with_the_field_named():
    R = calibration_orientations(8, 0.6)
    f, t = readings(R)
    with pytest.raises(ValueError, match="poses: need at least 3"):
        calibrate(f[:2], t[:2], R[:2])
    same = np.repeat(np.eye(3)[None], 6, axis=0)  # never tilted: the mass and bias are not separable
    with pytest.raises(ValueError, match="gravity directions do not span"):
        calibrate(*readings(same), same)
    bad = f.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="force: contains NaN"):
        calibrate(bad, t, R)
    with pytest.raises(ValueError, match="R: not rotation matrices"):
        calibrate(f, t, R * 1.1)
    with pytest.raises(ValueError, match="force/torque/R"):
        calibrate(f, t[:4], R)
    with pytest.raises(ValueError, match="com"):
        calibrate(f, t, R, com=[0.0, np.nan, 0.0])
