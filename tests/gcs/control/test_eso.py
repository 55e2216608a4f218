"""Tests of gcs.control.eso: convergence and the frequency response of the baseline ESO.

The vehicle ``v' = a(t) + d(t)`` is solved in closed form here for a known
sinusoidal a(t) and a constant or sinusoidal disturbance d(t).
"""

import numpy as np
import pytest

from gcs.control.eso import ExtendedStateObserver

BANDWIDTH = 10.0
A_AMP, A_RATE = 3.0, 1.7  # known acceleration a(t) = A_AMP sin(A_RATE t) on every axis
D_DIR = np.array([1.0, 0.5, -2.0])  # disturbance per axis: d(t) = D_DIR * s(t)


def run(dt, duration, d_of_t, d_integral, v0=5.0, n=2):
    """Sampled truth for n vehicles and the ESO estimate at every sample."""
    t = np.arange(0.0, duration + 0.5 * dt, dt)
    a = A_AMP * np.sin(A_RATE * t)[:, None, None] * np.ones((1, n, 3))
    d = d_of_t(t)[:, None, None] * D_DIR * np.ones((1, n, 1))
    v = (v0 + A_AMP * (1 - np.cos(A_RATE * t)) / A_RATE)[:, None, None] + d_integral(t)[:, None, None] * D_DIR
    v = v * np.ones((1, n, 3))
    eso = ExtendedStateObserver(BANDWIDTH)
    eso.reset(v[0])
    est = [eso.estimate().copy()]
    for k in range(len(t) - 1):
        eso.update(dt, (v[k], v[k + 1]), (a[k], a[k + 1]))
        est.append(eso.estimate().copy())
    return t, d, np.array(est)


@pytest.mark.parametrize("dt, tol", [(1e-3, 1e-4), (0.02, 3e-2)])
def test_constant_disturbance_converges(dt, tol):
    """A constant disturbance is estimated after the transient (poles at -omega), to O(dt^2) at 50 Hz."""
    t, d, est = run(dt, 4.0, lambda t: 0.8 + 0 * t, lambda t: 0.8 * t)
    np.testing.assert_allclose(est[0], 0.0)
    assert np.abs(est - d)[t < 0.1].max() > 0.5  # not instantaneous
    np.testing.assert_allclose(est[t >= 2.0], d[t >= 2.0], atol=tol)


@pytest.mark.parametrize("dt, tol", [(1e-3, 1e-3), (0.02, 3e-2)])
@pytest.mark.parametrize("rate", [1.0, 3.0, 8.0])
def test_sinusoid_follows_transfer_function(dt, tol, rate):
    """The estimate of d = sin(rate t) is |T| sin(rate t + arg T) with T(s) = w^2 / (s^2 + 2 w s + w^2)."""
    t, d, est = run(dt, 8.0, lambda t: np.sin(rate * t), lambda t: (1 - np.cos(rate * t)) / rate)
    s = 1j * rate
    tf = BANDWIDTH**2 / (s**2 + 2 * BANDWIDTH * s + BANDWIDTH**2)
    expected = (np.abs(tf) * np.sin(rate * t + np.angle(tf)))[:, None, None] * D_DIR * np.ones((1, 2, 1))
    late = t >= 4.0
    scale = np.abs(D_DIR)
    np.testing.assert_allclose(est[late] / scale, expected[late] / scale, atol=tol)
    # The lag is real: the estimate is far from d itself.
    assert (np.abs(est[late] - d[late]) / scale).max(axis=0).min() > 0.9 * abs(1 - tf)


def test_bandwidth_must_be_positive():
    with pytest.raises(ValueError, match="bandwidth must be positive"):
        ExtendedStateObserver(0.0)
    with pytest.raises(ValueError, match="bandwidth must be positive"):
        ExtendedStateObserver(-1.0)


def test_reset_starts_at_zero_estimate():
    """reset takes the measured velocity and a zero disturbance estimate."""
    eso = ExtendedStateObserver(5.0)
    v = np.array([[1.0, 2.0, 3.0]])
    eso.reset(v)
    np.testing.assert_array_equal(eso.velocity, v)
    np.testing.assert_array_equal(eso.estimate(), np.zeros((1, 3)))


def test_an_estimate_handed_out_is_not_changed_by_a_later_update():
    """A step's disturbance estimate stays what it was when a later update advances some vehicles in place
    (the lossy-link path), so a recorded ControlOutput does not change afterwards."""
    eso = ExtendedStateObserver(5.0)
    eso.reset(np.zeros((2, 3)))
    eso.update(0.02, (np.zeros((2, 3)), np.full((2, 3), 0.1)), (np.zeros((2, 3)), np.zeros((2, 3))))
    before = eso.estimate()
    kept = before.copy()
    eso.update_vehicles(np.array([0]), np.array([0.02]), (np.zeros((1, 3)), np.full((1, 3), 0.3)),
                        (np.zeros((1, 3)), np.zeros((1, 3))))
    np.testing.assert_array_equal(before, kept)
    assert not np.array_equal(eso.estimate()[0], kept[0])  # the update did move vehicle 0's estimate
