"""Tests of gcs.control.tracking: the batched constant-acceleration Kalman filter.

The reference is filterpy's own ``KalmanFilter``, one per vehicle and axis,
with the same F, Q, H and R.  The latency test flies a simple manoeuvring
vehicle (a climbing, accelerating turn) known in closed form and compares
the tracker's prediction at the control instant with the stale sample.
"""

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

from gcs.control.tracking import StateTracker, TrackingConfig, transition

CONFIG = TrackingConfig(jerk_noise_density=5.0, position_noise_m=0.05, velocity_noise_mps=0.05,
                        initial_acceleration_std_mps2=8.0)


def reference_filters(n, config):
    filters = []
    for _ in range(n):
        row = []
        for _ in range(3):
            kf = KalmanFilter(dim_x=3, dim_z=2)
            kf.H = np.array([[1.0, 0, 0], [0, 1.0, 0]])
            kf.R = np.diag([config.position_noise_m**2, config.velocity_noise_mps**2])
            row.append(kf)
        filters.append(row)
    return filters


def test_batched_equals_one_filterpy_filter_per_vehicle_and_axis():
    """Irregular sample times per vehicle, repeats and an out-of-order sample: the same x and P as filterpy."""
    rng = np.random.default_rng(3)
    n = 5
    tracker, ref = StateTracker(n, CONFIG), reference_filters(n, CONFIG)
    last = np.full(n, np.nan)
    sample_time = np.zeros(n)
    for step in range(60):
        if step:
            advance = rng.choice([0.0, 0.02, 0.04, 0.06], size=n)  # 0: the link repeated the old state
            sample_time = sample_time + advance
        position, velocity = rng.normal(scale=20, size=(n, 3)), rng.normal(scale=5, size=(n, 3))
        if step == 30:  # one vehicle gets an old, reordered sample: ignored
            sample_time[2] -= 0.5
        tracker.update(sample_time, position, velocity)
        for i in range(n):
            if np.isnan(last[i]):
                for a, kf in enumerate(ref[i]):
                    kf.x = np.array([position[i, a], velocity[i, a], 0.0])
                    kf.P = np.diag([CONFIG.position_noise_m**2, CONFIG.velocity_noise_mps**2,
                                    CONFIG.initial_acceleration_std_mps2**2])
                last[i] = sample_time[i]
            elif sample_time[i] > last[i]:
                dt = sample_time[i] - last[i]
                for a, kf in enumerate(ref[i]):
                    kf.F = transition(dt)
                    kf.Q = Q_continuous_white_noise(3, dt, CONFIG.jerk_noise_density)
                    kf.predict()
                    kf.update(np.array([position[i, a], velocity[i, a]]))
                last[i] = sample_time[i]
        if step == 30:
            sample_time[2] += 0.5
    assert len(tracker._step._by_ns) >= 3  # several sample intervals, each discretised once
    for i in range(n):
        for a, kf in enumerate(ref[i]):
            np.testing.assert_allclose(tracker.state[i, :, a], kf.x.ravel(), rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(tracker.covariance[i], kf.P, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(tracker.time, last)


def truth(t):
    """A climbing turn that speeds up: radius 60 m, speed 15 + 0.3 t m/s, climb 2 sin(0.4 t) m/s.

    Returns position and velocity, (len(t), 3) each.
    """
    t = np.asarray(t, dtype=float)
    radius, v0, dv = 60.0, 15.0, 0.3
    angle = (v0 * t + 0.5 * dv * t * t) / radius
    speed = v0 + dv * t
    position = np.stack([radius * np.sin(angle), radius * (1 - np.cos(angle)), -5.0 * np.cos(0.4 * t)], axis=1)
    velocity = np.stack([speed * np.cos(angle), speed * np.sin(angle), 2.0 * np.sin(0.4 * t)], axis=1)
    return position, velocity


@pytest.mark.parametrize("seed", [0, 1])
def test_prediction_beats_raw_telemetry_under_100ms_latency(seed):
    """Every control instant sees the state sampled 100 ms before (50 Hz, noisy); the KF prediction to the
    instant is far closer to the truth than the raw stale state: RMS error below a quarter, in position and
    velocity."""
    rng = np.random.default_rng(seed)
    n, period, latency = 3, 0.02, 0.1
    tracker = StateTracker(n, CONFIG)
    offsets = np.array([0.0, 3.0, 7.0])  # three vehicles, each at another point of the manoeuvre
    raw_err, kf_err = [], []
    for k in range(1, 1000):
        t = k * period
        sampled = t - latency
        pos, vel = (np.stack(x, axis=0) for x in zip(*(truth([sampled + o]) for o in offsets)))
        pos, vel = pos[:, 0], vel[:, 0]
        noisy_pos = pos + rng.normal(scale=CONFIG.position_noise_m, size=pos.shape)
        noisy_vel = vel + rng.normal(scale=CONFIG.velocity_noise_mps, size=vel.shape)
        tracker.update(np.full(n, sampled), noisy_pos, noisy_vel)
        p_hat, v_hat = tracker.predict(t)
        now_pos, now_vel = (np.stack(x, axis=0)[:, 0] for x in zip(*(truth([t + o]) for o in offsets)))
        if t > 2.0:  # after the filter has settled
            raw_err.append((np.linalg.norm(noisy_pos - now_pos, axis=1), np.linalg.norm(noisy_vel - now_vel, axis=1)))
            kf_err.append((np.linalg.norm(p_hat - now_pos, axis=1), np.linalg.norm(v_hat - now_vel, axis=1)))
    raw, kf = np.array(raw_err), np.array(kf_err)  # (K, 2, n)
    rms_raw, rms_kf = np.sqrt((raw**2).mean(axis=(0, 2))), np.sqrt((kf**2).mean(axis=(0, 2)))
    assert rms_raw[0] > 1.0  # 15 m/s for 100 ms: the stale position is more than a metre off
    assert np.all(rms_kf < 0.25 * rms_raw), (rms_kf, rms_raw)


def test_repeated_state_is_not_fused_again_and_prediction_grows_with_age():
    """A state repeated with the same sample time changes nothing; predict() extrapolates it to any instant."""
    tracker = StateTracker(1, CONFIG)
    tracker.update(np.array([0.0]), np.zeros((1, 3)), np.array([[2.0, 0.0, 0.0]]))
    tracker.update(np.array([0.02]), np.array([[0.04, 0.0, 0.0]]), np.array([[2.0, 0.0, 0.0]]))
    state, cov = tracker.state.copy(), tracker.covariance.copy()
    tracker.update(np.array([0.02]), np.array([[9.0, 9.0, 9.0]]), np.array([[9.0, 9.0, 9.0]]))
    np.testing.assert_array_equal(tracker.state, state)
    np.testing.assert_array_equal(tracker.covariance, cov)
    p, v = tracker.predict(0.52)
    x = state[0]
    np.testing.assert_allclose(p[0], x[0] + 0.5 * x[1] + 0.125 * x[2])
    np.testing.assert_allclose(v[0], x[1] + 0.5 * x[2])
    tracker.forget([0])
    tracker.update(np.array([1.0]), np.full((1, 3), 5.0), np.zeros((1, 3)))
    np.testing.assert_array_equal(tracker.state[0, 0], [5.0, 5.0, 5.0])
    np.testing.assert_array_equal(tracker.state[0, 2], 0.0)
