"""Tests of gcs.control.apf: the repulsive potential field baseline.

The reference is the negative gradient of ``U = k/2 (1/rho - 1/rho0)^2``
(rho the distance to the safety surface), taken here by central finite
differences of U itself.
"""

import numpy as np
import pytest

from gcs.control.apf import APFConfig, PotentialFieldFilter


def potential(rho, gain, rho0):
    return np.where(rho < rho0, 0.5 * gain * (1.0 / rho - 1.0 / rho0) ** 2, 0.0)


def total_potential(position, centers, radii, config):
    """Sum of obstacle and vehicle-pair potentials for the whole fleet."""
    u = 0.0
    for p in position:
        rho = np.linalg.norm(p - centers, axis=1) - radii - config.margin_m
        u += potential(rho, config.obstacle_gain, config.influence_m).sum()
    d_s = config.min_separation_m + config.margin_m
    for i in range(len(position)):
        for j in range(i + 1, len(position)):
            rho = np.linalg.norm(position[i] - position[j]) - d_s
            u += potential(rho, config.vehicle_gain, config.influence_m)
    return u


def numeric_push(position, centers, radii, config, h=1e-6):
    """-grad U for each vehicle by central differences."""
    grad = np.zeros_like(position)
    for i in range(len(position)):
        for k in range(3):
            plus, minus = position.copy(), position.copy()
            plus[i, k] += h
            minus[i, k] -= h
            grad[i, k] = (total_potential(plus, centers, radii, config)
                          - total_potential(minus, centers, radii, config)) / (2 * h)
    return -grad


CONFIG = APFConfig(obstacle_gain=50.0, influence_m=10.0, vehicle_gain=5.0, margin_m=1.0, min_separation_m=2.0,
                   max_push_mps=1e6)


def test_repulsion_is_negative_gradient():
    """The push on each vehicle equals -grad U, obstacles and other vehicles together."""
    rng = np.random.default_rng(12)
    centers = np.array([[0.0, 0.0, 0.0], [12.0, 3.0, -2.0], [-4.0, 15.0, 1.0]])
    radii = np.array([3.0, 2.0, 4.0])
    checked = 0
    for _ in range(20):
        position = rng.uniform(-12, 18, (3, 3))
        rho = np.linalg.norm(position[:, None] - centers[None], axis=2) - radii - CONFIG.margin_m
        if rho.min() < 0.5:
            continue
        apf = PotentialFieldFilter(centers, radii, CONFIG)
        expected = numeric_push(position, centers, radii, CONFIG)
        np.testing.assert_allclose(apf.repulsion(position), expected, rtol=1e-5, atol=1e-7)
        checked += np.count_nonzero(np.linalg.norm(expected, axis=1) > 1e-3)
    assert checked >= 10


def test_single_obstacle_closed_form():
    """One obstacle: |push| = k (1/rho - 1/rho0) / rho^2 along the outward normal."""
    apf = PotentialFieldFilter(np.zeros((1, 3)), np.array([2.0]), CONFIG)
    direction = np.array([1.0, 2.0, -2.0]) / 3.0
    for dist in (3.5, 5.0, 9.0, 12.9):
        rho = dist - 3.0
        push = apf.repulsion(dist * direction[None])[0]
        expected = CONFIG.obstacle_gain * (1 / rho - 1 / CONFIG.influence_m) / rho**2
        np.testing.assert_allclose(push, expected * direction, rtol=1e-12)
        assert push @ direction > 0  # away from the obstacle


def test_zero_outside_influence():
    """No push once the surface is farther than rho0, from obstacles and from vehicles."""
    apf = PotentialFieldFilter(np.zeros((1, 3)), np.array([2.0]), CONFIG)
    far = np.array([[0.0, 13.01, 0.0], [0.0, -13.5, 0.0]])  # rho = 10.01 and 10.5 from the obstacle
    np.testing.assert_array_equal(apf.repulsion(far), 0.0)
    pair = np.array([[100.0, 0, 0], [100.0, 13.5, 0]])  # 13.5 - 3 = 10.5 > rho0
    np.testing.assert_array_equal(apf.repulsion(pair), 0.0)


def test_vehicles_push_each_other_apart_equally():
    """Two vehicles within range get equal and opposite pushes along their separation."""
    apf = PotentialFieldFilter(np.zeros((0, 3)), np.zeros(0), CONFIG)
    position = np.array([[0.0, 0.0, 0.0], [4.0, 3.0, 0.0]])  # distance 5, rho = 2
    push = apf.repulsion(position)
    np.testing.assert_allclose(push[0], -push[1], atol=1e-15)
    mag = CONFIG.vehicle_gain * (1 / 2.0 - 1 / CONFIG.influence_m) / 2.0**2
    np.testing.assert_allclose(push[0], -mag * np.array([0.8, 0.6, 0.0]), rtol=1e-12)


def test_vehicle_gain_zero_turns_pairs_off():
    cfg = APFConfig(vehicle_gain=0.0)
    apf = PotentialFieldFilter(np.zeros((0, 3)), np.zeros(0), cfg)
    np.testing.assert_array_equal(apf.repulsion(np.array([[0.0, 0, 0], [1.0, 0, 0]])), 0.0)


@pytest.mark.parametrize("cap", [0.5, 5.0])
def test_push_is_capped(cap):
    """Near the surface the total push is limited to max_push_mps, keeping its direction."""
    cfg = APFConfig(obstacle_gain=50.0, influence_m=10.0, max_push_mps=cap)
    apf = PotentialFieldFilter(np.zeros((1, 3)), np.array([2.0]), cfg)
    position = np.array([[0.0, 0.0, 3.2], [0.0, 0.0, 3.0], [0.0, 0.0, 1.0]])  # rho 0.2, 0 and inside
    push = apf.repulsion(position)
    np.testing.assert_allclose(np.linalg.norm(push, axis=1), cap, rtol=1e-12)
    np.testing.assert_allclose(push / cap, [[0, 0, 1]] * 3, atol=1e-12)
    assert np.all(np.isfinite(push))


def test_filter_adds_repulsion_to_nominal():
    """filter() returns the attractive (nominal) velocity plus the push."""
    apf = PotentialFieldFilter(np.array([[0.0, 0, 0]]), np.array([2.0]), CONFIG)
    position = np.array([[0.0, 6.0, 0.0]])
    nominal = np.array([[1.0, -2.0, 0.5]])
    rho = 3.0
    push = CONFIG.obstacle_gain * (1 / rho - 1 / CONFIG.influence_m) / rho**2
    np.testing.assert_allclose(apf.filter(position, nominal), nominal + [[0, push, 0]], rtol=1e-12)
