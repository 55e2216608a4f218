"""Tests of plant_sim.attitude: every sign of the set-point contract, with values worked out by hand."""

import math
import struct

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from plant_sim.attitude import (
    Airframe,
    compose_quaternions,
    decode_set_point,
    decode_set_points,
    euler_of,
    flight_path_of,
    load_factor,
    quaternion_zyx,
    relative_rotation_vector,
    thrust_newtons,
    wrap_pi,
)

G = 9.81
DEG = np.pi / 180


def quaternion(roll=0.0, pitch=0.0, yaw=0.0):
    """[w, x, y, z] of FRD/NED Euler angles, built independently of the module under test."""
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
    return [w, x, y, z]


def quaternion_of(chi, gamma, mu):
    """[w, x, y, z] of the module's quaternion of ENU (chi, gamma, mu)."""
    roll, pitch, yaw = euler_of(chi, gamma, mu)
    x, y, z, w = quaternion_zyx(yaw, pitch, roll)
    return [w, x, y, z]


def airframe(**changes):
    return Airframe(**{"mass_kg": 2.0, "gravity_mps2": G, "v_floor_mps": 1.0, "thrust_scale_n": 20.0,
                       "reverse_thrust": False, **changes})


@pytest.mark.parametrize("yaw, course", [
    (0.0, np.pi / 2),             # north
    (np.pi / 2, 0.0),             # east
    (np.pi, -np.pi / 2),          # south
    (-np.pi / 2, -np.pi),         # west (wrap_pi gives -pi)
    (np.pi / 4, np.pi / 4),       # north-east
])
def test_yaw_becomes_course(yaw, course):
    chi, gamma, mu = flight_path_of(*quaternion(yaw=yaw))
    assert float(wrap_pi(chi - course)) == pytest.approx(0.0, abs=1e-12)
    assert gamma == pytest.approx(0.0, abs=1e-12) and mu == pytest.approx(0.0, abs=1e-12)


def test_right_bank_is_negative_mu():
    chi, gamma, mu = flight_path_of(*quaternion(roll=30 * DEG))
    np.testing.assert_allclose([chi, gamma, mu], [np.pi / 2, 0.0, -30 * DEG], atol=1e-12)


def test_climb_is_positive_gamma():
    chi, gamma, mu = flight_path_of(*quaternion(pitch=10 * DEG, yaw=np.pi / 2))
    np.testing.assert_allclose([chi, gamma, mu], [0.0, 10 * DEG, 0.0], atol=1e-12)


def test_combined_attitude_round_trips():
    rng = np.random.default_rng(3)
    chi = rng.uniform(-np.pi, np.pi, 20)
    gamma = rng.uniform(-1.2, 1.2, 20)
    mu = rng.uniform(-1.4, 1.4, 20)
    back = np.array([flight_path_of(*quaternion_of(*a)) for a in zip(chi, gamma, mu)]).T
    np.testing.assert_allclose(wrap_pi(back[0] - chi), 0.0, atol=1e-9)
    np.testing.assert_allclose(back[1:], [gamma, mu], atol=1e-9)


def test_decoding_agrees_with_scipy():
    rng = np.random.default_rng(4)
    xyzw = Rotation.random(50, random_state=5).as_quat() * rng.uniform(0.5, 2.0, (50, 1))  # not normalised
    yaw, pitch, roll = Rotation.from_quat(xyzw).as_euler("ZYX").T
    chi, gamma, mu = np.array([flight_path_of(*q) for q in np.roll(xyzw, 1, axis=1)]).T
    np.testing.assert_allclose(wrap_pi(chi - (np.pi / 2 - yaw)), 0.0, atol=1e-9)
    np.testing.assert_allclose([gamma, mu], [pitch, -roll], atol=1e-9)


def test_euler_angles_of_a_left_climbing_turn_to_the_west():
    roll, pitch, yaw = euler_of(np.pi, 5 * DEG, 20 * DEG)
    np.testing.assert_allclose([roll, pitch, yaw], [-20 * DEG, 5 * DEG, -np.pi / 2], atol=1e-12)


def test_quaternion_matches_scipy_convention():
    np.testing.assert_allclose(quaternion_of(0.0, 10 * DEG, -30 * DEG),
                               quaternion(roll=30 * DEG, pitch=10 * DEG, yaw=np.pi / 2), atol=1e-12)
    rng = np.random.default_rng(6)
    for chi, gamma, mu in zip(rng.uniform(-3, 3, 100), rng.uniform(-1.5, 1.5, 100), rng.uniform(-3, 3, 100)):
        roll, pitch, yaw = euler_of(chi, gamma, mu)
        np.testing.assert_allclose(quaternion_of(chi, gamma, mu), quaternion(roll, pitch, yaw), atol=1e-12)


def test_compose_is_the_hamilton_product():
    i, j, k, one = (1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    assert compose_quaternions(i, j) == k and compose_quaternions(j, i) == (0.0, 0.0, -1.0, 0.0)
    assert compose_quaternions(one, i) == i and compose_quaternions(i, i) == (0.0, 0.0, 0.0, -1.0)


def test_rotation_vector_matches_scipy():
    rng = np.random.default_rng(7)
    for scale in (1.0, 1e-3, 1e-6, 1e-10, 0.0):
        for _ in range(100):
            a = rng.uniform(-3, 3, 3)
            b = a + rng.normal(size=3) * scale
            expected = (Rotation.from_euler("ZYX", a).inv() * Rotation.from_euler("ZYX", b)).as_rotvec()
            got = relative_rotation_vector(quaternion_zyx(*a), quaternion_zyx(*b))
            np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("speed, floored", [(0.4, 1.0), (1.0, 1.0), (18.0, 18.0)])
def test_pitch_rate_decodes_with_the_floored_speed(speed, floored):
    gamma, mu = 0.1, 0.3
    n = load_factor(0.2, speed, gamma, mu, v_floor=1.0, g=G)
    assert n == pytest.approx(0.2 * floored / G + np.cos(gamma) * np.cos(mu), rel=1e-12)


def test_load_factor_one_and_a_half_at_cruise():
    # n = 1.5 level and wings level at 15 m/s: pitch rate = g/V (n - 1) = 0.327 rad/s
    rate = G / 15.0 * 0.5
    assert load_factor(rate, 15.0, 0.0, 0.0, 1.0, G) == pytest.approx(1.5)


@pytest.mark.parametrize("field, reverse, newtons", [
    (0.5, False, 10.0), (1.7, False, 20.0), (-0.3, False, 0.0),
    (0.5, True, 10.0), (1.7, True, 20.0), (-0.3, True, -6.0), (-4.0, True, -20.0),
])
def test_thrust_clipping(field, reverse, newtons):
    assert thrust_newtons(field, 20.0, reverse) == pytest.approx(newtons)


def test_decode_full_set_point():
    # Right bank 30 deg (mu = -30 deg), climbing 5 deg, heading east, n from the pitch rate at 12 m/s.
    gamma, mu, speed = 5 * DEG, -30 * DEG, 12.0
    rate = G / speed * (1.4 - np.cos(gamma) * np.cos(mu))
    sp = decode_set_point(quaternion(roll=30 * DEG, pitch=gamma, yaw=np.pi / 2), rate, 0.25, 0, speed, airframe())
    np.testing.assert_allclose([sp.course_rad, sp.flight_path_rad, sp.bank_rad], [0.0, gamma, mu], atol=1e-9)
    assert sp.lift_n == pytest.approx(1.4 * 2.0 * G)
    assert sp.thrust_n == pytest.approx(5.0)


def test_pitch_rate_ignored_means_straight_in_the_vertical_plane():
    # MAVSDK's set_attitude sends type_mask 0x07: n = cos(gamma) cos(mu)
    gamma, mu = 10 * DEG, 20 * DEG
    sp = decode_set_point(quaternion(roll=-mu, pitch=gamma), 5.0, 0.5, 0x07, 15.0, airframe())
    assert sp.lift_n == pytest.approx(np.cos(gamma) * np.cos(mu) * 2.0 * G)
    assert sp.bank_rad == pytest.approx(mu)


@pytest.mark.parametrize("q, rate, thrust, mask", [
    (quaternion(), 0.0, 0.5, 0x80),                  # body-rate set-point: attitude ignored
    (quaternion(), float("nan"), 0.5, 0),
    (quaternion(), 0.0, float("inf"), 0),
    ([float("nan"), 0, 0, 0], 0.0, 0.5, 0),
    ([0.0, 0.0, 0.0, 0.0], 0.0, 0.5, 0),             # no rotation at all
])
def test_unflyable_set_points_are_ignored(q, rate, thrust, mask):
    assert decode_set_point(q, rate, thrust, mask, 10.0, airframe()) is None


def test_the_fleet_decoder_gives_the_scalar_decoders_bits():
    """decode_set_points (numpy, for the fleet) and decode_set_point (plain floats, one set-point): the same
    operations in the same order, so the same bits, flyable or not, for any field values and type mask."""
    rng = np.random.default_rng(7)
    n = 4000
    q = rng.normal(size=(n, 4)).astype(np.float32).astype(float)
    q[::9] = [1.0, 0.0, 0.0, 0.0]
    q[1::9, 2] = rng.uniform(-1e-7, 1e-7, len(q[1::9]))  # near the identity: the angles' small ends
    q[2::50] = 0.0
    specials = [math.nan, math.inf, -math.inf, 1e38, 1e-45, -0.0]
    q[3::37, 1] = rng.choice(specials, len(q[3::37]))
    rate = rng.uniform(-5, 5, n)
    rate[4::41] = rng.choice(specials, len(rate[4::41]))
    thrust = rng.uniform(-1.5, 1.5, n)
    thrust[5::43] = rng.choice(specials, len(thrust[5::43]))
    mask = rng.choice([0, 0x02, 0x05, 0x07, 0x80, 0x45, 0xFF], n)
    speed = rng.uniform(0.0, 40.0, n)
    mass, scale = rng.uniform(1, 10, n), rng.uniform(5, 50, n)
    reverse = rng.random(n) < 0.5
    ok, *decoded = decode_set_points(q, rate, thrust, mask, speed, mass, G, 5.0, scale, reverse)
    bits = [[struct.pack("<d", x) for x in row] for row in zip(*(d.tolist() for d in decoded))]
    for i in range(n):
        sp = decode_set_point(q[i].tolist(), rate[i], thrust[i], int(mask[i]), float(speed[i]),
                              Airframe(float(mass[i]), G, 5.0, float(scale[i]), bool(reverse[i])))
        assert (sp is not None) == bool(ok[i]), i
        if sp is not None:
            want = [sp.thrust_n, sp.lift_n, sp.bank_rad, sp.course_rad, sp.flight_path_rad]
            assert bits[i] == [struct.pack("<d", x) for x in want], i
