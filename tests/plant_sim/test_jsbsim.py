"""The JSBSim Aerosonde plant: airframe checks, PX4 loop step responses, frames, disturbance force, fleet API."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from plant_sim.jsbsim import Airframe, JSBSimFleet, TrimError, identify_gains
from plant_sim.jsbsim.airframe import G, new_fdm
from plant_sim.jsbsim.frames import FT, LocalFrame
from plant_sim.jsbsim.steps import step_responses


@pytest.fixture(scope="module")
def airframe():
    return Airframe(altitude=588.0)


@pytest.fixture(scope="module")
def parameters(airframe):
    return identify_gains(airframe)


def book_lift_coefficient(alpha):
    """Beard and McLain (2012) eqs. (4.9)-(4.10) with table E.2, written out independently of the XML."""
    m, alpha0, cl0, cla = 50.0, 0.4712, 0.28, 3.45
    num = 1 + np.exp(-m * (alpha - alpha0)) + np.exp(m * (alpha + alpha0))
    sigma = num / ((1 + np.exp(-m * (alpha - alpha0))) * (1 + np.exp(m * (alpha + alpha0))))
    return (1 - sigma) * (cl0 + cla * alpha) + sigma * 2 * np.sign(alpha) * np.sin(alpha) ** 2 * np.cos(alpha)


def test_the_aircraft_file_is_the_books_lift_curve_and_weight(airframe):
    for alpha in np.radians([-10.0, 0.0, 5.0, 15.0, 25.0, 27.0, 35.0]):
        np.testing.assert_allclose(airframe.lift_coefficient(alpha), book_lift_coefficient(alpha), atol=1e-6)
    np.testing.assert_allclose(airframe.mass, 13.5, rtol=1e-6)
    np.testing.assert_allclose(airframe.wing_area, 0.55, rtol=1e-6)


@pytest.mark.parametrize("airspeed", [17.0, 20.0, 25.0, 30.0])
def test_level_trim_holds_altitude_and_speed_with_the_surfaces_fixed(airframe, airspeed):
    trim = airframe.trim(airspeed)
    assert 0.0 < trim.throttle < 1.0 and abs(trim.pitch_command) < 1.0
    fdm = new_fdm(1.0 / 240.0)
    fdm["ic/h-sl-ft"], fdm["ic/vt-fps"], fdm["ic/alpha-rad"], fdm["ic/gamma-rad"] = (
        airframe.altitude / FT, airspeed / FT, trim.alpha, 0.0)
    fdm["fcs/pitch-cmd-norm"], fdm["fcs/throttle-pos-norm"] = trim.pitch_command, trim.throttle
    fdm.run_ic()
    for _ in range(5 * 240):
        fdm.run()
    assert abs(fdm["position/h-sl-meters"] - airframe.altitude) < 0.05
    assert abs(fdm["velocities/vt-fps"] * FT - airspeed) < 0.01
    assert abs(fdm["attitude/theta-rad"] - trim.alpha) < 1e-3


def test_no_level_trim_below_the_stall_or_beyond_full_throttle(airframe):
    stall = airframe.stall_speed()
    slowest = airframe.min_level_speed(0.8 * stall, 1.1 * stall)
    # The book's C_L_delta_e < 0 makes the nose-up elevator add lift: level flight goes a little below the
    # wing's stall speed sqrt(2 m g / (rho S C_L_max)), never more than a few per cent.
    assert 0.93 * stall < slowest < stall
    _, alpha_stall = airframe.max_lift()
    assert abs(airframe.trim(slowest + 0.02).alpha - alpha_stall) < math.radians(0.5)
    with pytest.raises(TrimError, match="past the stall|not making good progress"):
        airframe.trim(slowest - 0.1)
    with pytest.raises(TrimError, match="needs throttle"):
        airframe.trim(34.0)


def test_thrust_falls_with_airspeed_and_is_sane_for_the_weight(airframe):
    static = airframe.thrust(0.1, 1.0)
    assert 0.8 < static / airframe.weight < 1.5
    thrusts = [airframe.thrust(v, 1.0) for v in (0.1, 10.0, 20.0, 30.0)]
    assert all(a > b for a, b in itertools.pairwise(thrusts))
    assert airframe.thrust(30.0, 0.5) == 0.0  # the propeller's exit speed 17 m/s is below the airspeed
    np.testing.assert_allclose(airframe.thrust(0.1, 0.5) / static, 0.25, rtol=1e-3)  # quadratic in throttle


def test_turn_rate_at_30_degrees_of_bank_is_g_tan_phi_over_v(parameters):
    fleet = JSBSimFleet([[0.0, 0.0, 100.0]], [[25.0, 0.0, 0.0]], parameters=parameters)
    trim = fleet.trims[0]
    # Pitch up by the extra angle of attack of n = 1/cos(30 deg) so that the turn stays close to level.
    extra_alpha = (1 / math.cos(math.radians(30)) - 1) * 0.625 / 3.45
    fleet.set_attitude_setpoint(math.radians(30.0), trim.alpha + extra_alpha, trim.throttle + 0.05)
    fleet.advance(6.0)
    courses, banks, speeds, climbs = [], [], [], []
    for _ in range(20):
        fleet.advance(0.1)
        courses.append(fleet.course[0])
        banks.append(fleet.attitude[0, 0])
        speeds.append(np.linalg.norm(fleet.velocity[0]))
        climbs.append(fleet.velocity[0, 2])
    assert max(abs(c) for c in climbs) < 1.0
    rate = np.diff(np.unwrap(courses)) / 0.1
    expected = -G * np.tan(np.array(banks[1:])) / np.array(speeds[1:])  # a right bank turns chi clockwise
    np.testing.assert_allclose(rate, expected, rtol=0.03)


def test_gains_follow_the_rule_from_the_derivatives(airframe, parameters):
    d = airframe.derivatives(airframe.trim(parameters.airspeed_trim))
    assert d["roll_damping"] < 0 < d["roll_control"] and d["pitch_control"] > 0 and d["yaw_control"] > 0
    np.testing.assert_allclose(parameters.roll_rate_ff, -d["roll_damping"] / d["roll_control"], rtol=1e-9)
    omega = 5 / parameters.roll_time_constant
    np.testing.assert_allclose(parameters.roll_rate_p * d["roll_control"],
                               max(omega + d["roll_damping"], omega / 2), rtol=1e-9)
    # The pitch P gives the short period (alpha, q) a damping ratio of 0.7.
    z_a, m_a, m_q, m_u = d["lift_slope"], d["pitch_stiffness"], d["pitch_damping"], d["pitch_control"]
    x = m_u * parameters.pitch_rate_p - m_q
    poles = np.roots([1.0, z_a + x, z_a * x - m_a])
    np.testing.assert_allclose(-poles.real[0] / abs(poles[0]), 0.7, rtol=1e-6)
    np.testing.assert_allclose(parameters.pitch_rate_i, parameters.pitch_rate_p / parameters.pitch_time_constant)


@pytest.fixture(scope="module")
def steps():
    return step_responses(6.0)


def test_bank_and_pitch_steps_settle_at_their_set_points_like_a_first_order_lag(steps):
    bank, pitch = steps[0], steps[1]
    tc = 0.4
    # Measured: bank 63 % at 0.28 s, pitch at 0.29 s; the bounds leave 25 % either side of those numbers.
    assert 0.5 * tc <= bank.time_to_63 <= 0.9 * tc
    assert 0.5 * tc <= pitch.time_to_63 <= 0.9 * tc
    assert bank.overshoot < 0.02 and pitch.overshoot < 0.05
    assert abs(bank.final - bank.target) < math.radians(0.3)
    assert abs(pitch.final - pitch.target) < math.radians(0.2)
    assert bank.settling_time < 3.0 and pitch.settling_time < 2.0


def test_the_bank_step_ends_in_the_load_factor_of_a_level_turn(steps):
    load = steps[3]
    np.testing.assert_allclose(load.final, 1 / math.cos(math.radians(30)), rtol=0.02)


def test_a_right_bank_turns_right_heading_north_and_climbing(parameters):
    fleet = JSBSimFleet([[0.0, 0.0, 50.0], [100.0, 0.0, 50.0]], [[0.0, 25.0, 0.0], [0.0, 24.9, 2.0]],
                        parameters=parameters)
    np.testing.assert_allclose(fleet.attitude[0, 2], 0.0, atol=1e-9)   # heading north: psi = 0
    np.testing.assert_allclose(fleet.course[0], math.pi / 2, atol=1e-6)  # ... and chi = pi/2
    assert fleet.velocity[1, 2] > 1.9 and fleet.attitude[1, 1] > fleet.attitude[0, 1]  # climbing: up and nose up
    trim = fleet.trims[0]
    fleet.set_attitude_setpoint([math.radians(20.0), 0.0], [trim.alpha, fleet.attitude[1, 1]], trim.throttle)
    fleet.advance(3.0)
    assert fleet.attitude[0, 0] > 0 and fleet.attitude[0, 2] > 0.1  # right wing down, NED yaw increased
    assert fleet.course[0] < math.pi / 2 - 0.1 and fleet.position[0, 0] > 1.0  # ENU course decreased: east
    assert fleet.position[0, 1] > 50.0 and fleet.position[1, 2] > 50.0 + 3.0


def test_positions_are_the_integral_of_the_velocities(parameters):
    fleet = JSBSimFleet([[-300.0, 200.0, 80.0]], [[20.0, -15.0, 0.0]], parameters=parameters)
    np.testing.assert_allclose(fleet.position[0], [-300.0, 200.0, 80.0], atol=1e-6)
    start, travelled = fleet.position[0], np.zeros(3)
    for _ in range(100):
        before = fleet.velocity[0]
        fleet.advance(0.05)
        travelled += 0.025 * (before + fleet.velocity[0])
    np.testing.assert_allclose(fleet.position[0] - start, travelled, atol=0.05)


def test_local_frame_round_trip():
    frame = LocalFrame(47.4, 8.5, 488.0)
    enu = np.array([1234.5, -987.6, 55.0])
    np.testing.assert_allclose(frame.enu_of(*frame.geodetic_of(enu)), enu, atol=1e-9)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_constant_external_force_adds_force_over_mass(parameters, axis):
    fleet = JSBSimFleet([[0.0, 0.0, 100.0], [0.0, 500.0, 100.0]], [[25.0, 0.0, 0.0]] * 2, parameters=parameters)
    force = np.zeros(3)
    force[axis] = 0.2 * G * fleet.mass  # 26.5 N, ENU
    fleet.set_external_force(np.array([force, np.zeros(3)]))
    # JSBSim applies a force set now from its next step, and its Adams-Bashforth 2 integrator weighs the first
    # step's change by 1.5: skip both steps.  Later the aircraft answers the velocity it gains (the thrust falls
    # with airspeed, sideslip and angle of attack change) by 1-2 % of the force per 10 ms, the vertical force
    # fastest, through the angle of attack.
    fleet.advance(2 * fleet.jsbsim_dt)
    before = fleet.velocity
    fleet.advance(2 * fleet.jsbsim_dt)
    change = (fleet.velocity - before) / (2 * fleet.jsbsim_dt)
    # Aircraft 0 has the force, aircraft 1 does not.
    np.testing.assert_allclose(change[0] - change[1], force / fleet.mass, atol=0.03 * 0.2 * G)


def test_fleet_refuses_mismatched_shapes_and_rates(parameters):
    with pytest.raises(ValueError, match=r"positions \(2, 3\) and velocities \(1, 3\)"):
        JSBSimFleet(np.zeros((2, 3)), [[25.0, 0.0, 0.0]], parameters=parameters)
    with pytest.raises(ValueError, match="whole multiple"):
        JSBSimFleet([[0, 0, 0]], [[25.0, 0, 0]], parameters=parameters, jsbsim_rate=200.0, loop_rate=120.0)


def test_throttle_passes_through_the_motor_lag(parameters):
    fleet = JSBSimFleet([[0.0, 0.0, 100.0]], [[25.0, 0.0, 0.0]], parameters=parameters)
    start = fleet.throttle[0]
    fleet.set_attitude_setpoint(0.0, fleet.trims[0].alpha, 1.0)
    fleet.advance(0.1)  # one motor time constant
    np.testing.assert_allclose((fleet.throttle[0] - start) / (1.0 - start), 1 - math.exp(-1), atol=0.02)
    np.testing.assert_allclose(fleet.property("fcs/throttle-pos-norm")[0], fleet.throttle[0])
