"""The Smith predictor of a lossy, late link: states carried through the set-points already sent."""

from __future__ import annotations

import numpy as np

from gcs.control import model
from gcs.control.prediction import effect_times, input_at, predict

G = 9.81


def test_effect_times_are_window_middles_made_monotone_and_the_first_is_forever():
    eff = effect_times([-np.inf, 0.05, 0.04, 0.10], [0.07, 0.07, 0.06, 0.12])
    np.testing.assert_allclose(eff, [-np.inf, 0.06, 0.06, 0.11])
    np.testing.assert_array_equal(input_at(eff, [0.0, 0.061, 0.1, 0.2]), [0, 2, 2, 3])


def _inputs(accels, chi, gamma, velocity):
    """(u, chi, gamma) per set-point (K, 1, ...) that give each acceleration at this velocity (no drag)."""
    u = [model.equivalent_input(np.asarray(a, float)[None], np.array([chi]), np.array([gamma]), G,
                                model.drift(velocity, G, 0.0)) for a in accels]
    k = len(accels)
    return np.stack(u), np.full((k, 1), chi), np.full((k, 1), gamma)


def test_a_held_set_point_carries_the_state_along_a_parabola():
    p0, v0 = np.array([[1.0, 2.0, 3.0]]), np.array([[10.0, 0.0, 0.0]])
    a = np.array([0.0, 2.0, -1.0])  # lateral and vertical: the course stays 0, the speed stays 10
    inputs = _inputs([a], 0.0, 0.0, v0)
    p, v = predict(p0, v0, np.array([0.0]), 0.1, np.array([-np.inf]), inputs, np.zeros((1, 3)), G,
                   np.zeros(1), v_floor=1.0, max_step_s=0.001)
    np.testing.assert_allclose(p[0], p0[0] + v0[0] * 0.1 + 0.5 * a * 0.01, atol=2e-4)
    np.testing.assert_allclose(v[0], v0[0] + a * 0.1, atol=5e-3)


def test_the_next_set_point_takes_over_at_its_effect_time_and_the_disturbance_adds():
    p0, v0 = np.zeros((1, 3)), np.array([[0.0, 0.0, 0.0]])
    up, down = np.array([0.0, 0.0, 4.0]), np.array([0.0, 0.0, -2.0])
    inputs = _inputs([up, down], 0.0, np.pi / 2, v0)  # at rest: the commanded frame, pointing up
    d = np.array([[0.0, 0.0, 0.5]])
    p, v = predict(p0, v0, np.array([0.0]), 0.1, np.array([-np.inf, 0.04]), inputs, d, G, np.zeros(1),
                   v_floor=1.0, max_step_s=0.002)
    vz = (up[2] + 0.5) * 0.04 + (down[2] + 0.5) * 0.06
    np.testing.assert_allclose(v[0, 2], vz, atol=1e-9)
    assert p[0, 2] > 0


def test_a_sample_at_or_after_the_effect_instant_is_kept():
    p0, v0 = np.ones((2, 3)), np.ones((2, 3))
    inputs = _inputs([np.zeros(3)], 0.0, 0.0, v0[:1])
    inputs = tuple(np.repeat(x, 2, axis=1) for x in inputs)
    p, v = predict(p0, v0, np.array([0.2, 0.3]), 0.2, np.array([-np.inf]), inputs, np.zeros((2, 3)), G,
                   np.zeros(2), v_floor=1.0)
    np.testing.assert_array_equal(p, p0)
    np.testing.assert_array_equal(v, v0)
