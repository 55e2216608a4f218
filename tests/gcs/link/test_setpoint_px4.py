"""The px4 set-point profile: what the ground station encodes, checked against hand-computed rotations and
against the vehicle's own decoding (plant_sim.attitude.decode_px4_set_point and the Px4Fleet's aerodynamics)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.control.model import Allocation
from gcs.link import setpoint
from plant_sim.aircraft import AircraftModel, coordinated_attitude
from plant_sim.attitude import decode_px4_set_point
from tests.px4_support import px4_mission

G = 9.81
SPEED = 18.0


@pytest.fixture(scope="module")
def scales(tmp_path_factory):
    return setpoint.Px4Scales.of(px4_mission(tmp_path_factory.mktemp("px4")))


def rx(a):
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def ry(a):
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def rz(a):
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def by_hand(scales, lift, bank, course, gamma):
    """alpha from C_L0 + C_L_alpha alpha = L / (0.5 rho V^2 S), the body R_wind R_y(alpha) written out, and its
    ZYX Euler angles: roll phi = atan2(R32, R33), pitch theta = -asin(R31), yaw psi = atan2(R21, R11)."""
    a = {k: float(v[0]) for k, v in scales.aircraft.items()}
    c_l = lift / (0.5 * a["air_density_kgpm3"] * SPEED ** 2 * a["wing_area_m2"])
    alpha = (c_l - a["lift_coefficient_zero"]) / a["lift_curve_slope_per_rad"]
    wind = rz(math.pi / 2 - course) @ ry(gamma) @ rx(-bank)  # NED: yaw from north, FRD roll right-wing-down
    body = wind @ ry(alpha)
    return (math.atan2(body[2, 1], body[2, 2]), -math.asin(body[2, 0]), math.atan2(body[1, 0], body[0, 0])), alpha


CASES = {  # (n, bank mu, course chi, flight path gamma): a 30 deg bank, a climb, a dive
    "30 deg bank": (1 / math.cos(math.radians(30)), math.radians(30), 0.4, 0.0),
    "climb": (1.0, 0.0, 1.2, math.radians(8)),
    "dive": (1.0, math.radians(-20), -2.5, math.radians(-12)),
}


def wire(sp, i=0):
    """The packet of vehicle i through pymavlink: its decoded fields."""
    sender = mavlink.MAVLink(file=None, srcSystem=255, srcComponent=190)
    packet = setpoint.message(sp, i, 1, 1234).pack(sender)
    return mavlink.MAVLink(file=None).parse_char(packet)


@pytest.mark.parametrize("case", CASES)
def test_euler_angles_are_those_of_the_hand_computed_body_attitude(scales, case):
    """The quaternion's Euler angles equal those of R_wind(chi, gamma, mu) R_y(alpha) computed by hand; in the bank
    the pitch is NOT gamma + alpha."""
    n, mu, chi, gamma = CASES[case]
    lift = n * 3.0 * G * np.ones(1)
    sp = setpoint.encode_px4(Allocation(np.array([5.0]), lift, np.array([mu])), np.array([chi]), np.array([gamma]),
                             np.array([SPEED]), scales)
    expected, alpha = by_hand(scales, float(lift[0]), mu, chi, gamma)
    msg = wire(sp)
    w, x, y, z = msg.q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(2 * (w * y - z * x))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    np.testing.assert_allclose([roll, pitch, yaw], expected, atol=2e-6)
    if case == "30 deg bank":
        assert abs(pitch - (gamma + alpha)) > 1e-3  # the naive sum is off in a bank


@pytest.mark.parametrize("case", CASES)
def test_round_trip_through_the_vehicle_gives_the_commanded_lift_and_bank(scales, case):
    """Encoded, sent, decoded as PX4 does and flown with no sideslip along (chi, gamma): the vehicle's lift model at
    that attitude gives back L and mu, and the throttle through T_max(V) gives back T (plus the polar's drag)."""
    n, mu, chi, gamma = CASES[case]
    lift, thrust = n * 3.0 * G, 6.0
    sp = setpoint.encode_px4(Allocation(np.array([thrust]), np.array([lift]), np.array([mu])), np.array([chi]),
                             np.array([gamma]), np.array([SPEED]), scales)
    msg = wire(sp)
    decoded, why = decode_px4_set_point(msg.q, msg.thrust, msg.type_mask)
    assert why is None
    velocity = SPEED * np.array([[math.cos(gamma) * math.cos(chi), math.cos(gamma) * math.sin(chi), math.sin(gamma)]])
    model = AircraftModel.of([{k: float(v[0]) for k, v in scales.aircraft.items()}])
    _, alpha, lift_direction = coordinated_attitude(velocity, np.array([decoded.roll_rad]),
                                                    np.array([decoded.pitch_rad]))
    flown_lift = float(model.dynamic_pressure_area(SPEED)[0] * model.lift_coefficient(alpha)[0])
    assert flown_lift == pytest.approx(lift, rel=1e-5)
    e_chi = np.array([-math.sin(chi), math.cos(chi), 0.0])
    e_gamma = np.array([-math.sin(gamma) * math.cos(chi), -math.sin(gamma) * math.sin(chi), math.cos(gamma)])
    assert math.atan2(lift_direction[0] @ e_chi, lift_direction[0] @ e_gamma) == pytest.approx(mu, abs=1e-5)
    c_l = lift / float(model.dynamic_pressure_area(SPEED)[0])
    extra = float(scales.polar_drag_less_model(np.array([SPEED]), np.array([c_l]))[0])
    assert decoded.throttle * float(model.max_thrust(SPEED)[0]) == pytest.approx(thrust + extra, rel=1e-5)
    held = setpoint.held(sp, np.array([SPEED]), scales, np.array([chi]), np.array([gamma]))
    np.testing.assert_allclose([held.thrust[0], held.lift[0], held.bank[0]], [thrust, lift, mu], rtol=1e-5, atol=1e-5)


def test_every_body_rate_is_ignored_and_zero(scales):
    """PX4 drops the rates beside an attitude, so the profile sends none: all three ignore bits, all rates 0."""
    sp = setpoint.encode_px4(Allocation(np.full(4, 5.0), np.full(4, 40.0), np.zeros(4)), np.zeros(4), np.zeros(4),
                             np.full(4, SPEED), scales)
    msg = wire(sp, 1)
    rates = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
             | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
    assert msg.type_mask == rates
    assert (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate) == (0.0, 0.0, 0.0)
    assert 0.0 < msg.thrust < 1.0


def test_lift_beyond_the_stall_is_capped_and_held_says_so(scales):
    """A lift beyond C_L_max at this speed flies C_L_max's angle; held() reports the lift the wing gives."""
    a = scales.aircraft
    q_s = float(scales.dynamic_pressure_area(np.array([12.0]))[0])
    most = float(a["lift_coefficient_max"][0]) * q_s
    sp = setpoint.encode_px4(Allocation(np.array([5.0]), np.array([2 * most]), np.zeros(1)), np.zeros(1), np.zeros(1),
                             np.array([12.0]), scales)
    held = setpoint.held(sp, np.array([12.0]), scales, np.zeros(1), np.zeros(1))
    assert held.lift[0] == pytest.approx(most, rel=1e-5)


def test_the_throttle_is_within_zero_and_one(scales):
    """A thrust beyond T_max(V) is full throttle; a negative one is idle, not reverse."""
    sp = setpoint.encode_px4(Allocation(np.array([-10.0, 500.0, -10.0, 500.0]), np.full(4, 30.0), np.zeros(4)),
                             np.zeros(4), np.zeros(4), np.full(4, SPEED), scales)
    np.testing.assert_array_equal(sp.thrust, [0.0, 1.0, 0.0, 1.0])
