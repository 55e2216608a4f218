"""A px4-profile vehicle decodes SET_ATTITUDE_TARGET as PX4's handle_message_set_attitude_target does, and flies
its attitude as PX4's fixed-wing attitude loop does (plant_sim.aircraft)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.control import model
from gcs.control.lag import AttitudeLag, LagModel
from gcs.control.model import Allocation
from gcs.link import setpoint
from mission import load_mission
from plant_sim.aircraft import Px4Fleet, coordinated_attitude
from plant_sim.emulator import Emulator
from tests.plant_sim.support import GroundStation, of_type
from tests.px4_support import MISSIONS, px4_mission

RATES = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
         | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
ACCEPTED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    return px4_mission(tmp_path_factory.mktemp("px4"))


@pytest.fixture
def gcs(mission):
    return GroundStation(Emulator(mission))


def held(gcs, i=0):
    return gcs.emulator.vehicles[i].set_point


def test_body_rates_beside_an_attitude_are_dropped(gcs):
    """Rates given (mask 0) or ignored: the same set-point; the pitch rate never becomes lift."""
    gcs.set_point(0, roll=0.2, pitch=0.1, pitch_rate=3.0, thrust=0.4, type_mask=0)
    with_rates = held(gcs)
    gcs.set_point(0, roll=0.2, pitch=0.1, pitch_rate=0.0, thrust=0.4, type_mask=RATES)
    assert held(gcs) == with_rates
    assert (with_rates.roll_rad, with_rates.pitch_rad) == pytest.approx((0.2, 0.1), abs=1e-6)


def test_the_yaw_is_not_flown(gcs):
    """Two set-points that differ only in yaw hold the same roll, pitch and throttle."""
    gcs.set_point(0, roll=-0.3, pitch=0.05, yaw=0.0, thrust=0.6, type_mask=RATES)
    first = held(gcs)
    gcs.set_point(0, roll=-0.3, pitch=0.05, yaw=2.0, thrust=0.6, type_mask=RATES)
    second = held(gcs)
    assert (second.roll_rad, second.pitch_rad) == pytest.approx((first.roll_rad, first.pitch_rad), abs=1e-6)
    assert second.throttle == first.throttle


def test_the_thrust_passes_through_as_the_throttle(gcs):
    gcs.set_point(0, thrust=0.37, type_mask=RATES)
    assert held(gcs).throttle == pytest.approx(0.37, abs=1e-7)


def test_a_set_point_without_thrust_is_no_offboard_signal(gcs):
    """The throttle-ignore bit: not flown, not fresh enough for OFFBOARD, counted and reported."""
    gcs.set_point(0, thrust=0.5, type_mask=RATES | mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
    v = gcs.emulator.vehicles[0]
    assert v.set_point is None and v.rejected["no_thrust"] == 1
    assert [m.text for m in of_type(gcs.read(0), "STATUSTEXT")] == ["Rejected 1: 1 nothrust"]
    assert gcs.set_mode(0, 6) == DENIED
    gcs.set_point(0, thrust=0.5, type_mask=RATES)  # the same with its thrust: an offboard signal
    assert gcs.set_mode(0, 6) == ACCEPTED


def test_a_rate_only_set_point_is_refused_and_reported(gcs):
    """ATTITUDE_IGNORE (body rates alone): a px4-profile vehicle refuses it, keeps its last set-point, counts it."""
    gcs.set_point(0, roll=0.1, thrust=0.5, type_mask=RATES)
    before = held(gcs)
    gcs.set_point(0, pitch_rate=0.5, thrust=0.5, type_mask=mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
    assert held(gcs) == before and gcs.emulator.vehicles[0].rejected["rate_only"] == 1
    gcs.emulator.advance(1.1)  # past the report interval
    gcs.set_point(0, pitch_rate=0.5, thrust=0.5, type_mask=mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
    assert "1 rates" in " ".join(m.text for m in of_type(gcs.read(0), "STATUSTEXT"))


def test_attitude_telemetry_is_the_body_attitude(gcs):
    """ATTITUDE of a px4-profile vehicle carries the body's roll and pitch, which flies at an angle of attack: in
    trimmed flight the pitch is the flight-path angle plus alpha, not the flight-path angle."""
    gcs.emulator.advance(0.5)
    f = gcs.emulator.fleet
    att = of_type(gcs.read(0), "ATTITUDE")[-1]
    _, _, gamma = f.flight_path()
    assert att.pitch == pytest.approx(f.pitch[0], abs=1e-6)
    assert abs(att.pitch - gamma[0]) > math.radians(1.0)  # alpha of about 3 deg at 18 m/s
    assert att.roll == pytest.approx(f.roll[0], abs=1e-6)


def fleet(mission, **changes) -> Px4Fleet:
    f = Emulator(mission).fleet
    f.B[:] = 0.0
    f.delta[:] = 0.0
    for k, v in changes.items():
        setattr(f, k, v)
    return f


def test_roll_and_pitch_follow_a_first_order_response(mission):
    """A small step (within the rate limits) reaches 1 - 1/e of itself after FW_R_TC / FW_P_TC."""
    f = fleet(mission)
    roll0, pitch0 = f.roll.copy(), f.pitch.copy()
    f.set_attitude_setpoint(roll0 + 0.1, pitch0 + 0.05, f.throttle)
    f.advance(0.4, 0.002)
    np.testing.assert_allclose(f.roll - roll0, 0.1 * (1 - math.exp(-1)), rtol=1e-3)
    np.testing.assert_allclose(f.pitch - pitch0, 0.05 * (1 - math.exp(-1)), rtol=1e-3)


def test_a_large_step_is_rate_limited(mission):
    """A 40 deg roll step starts at FW_R_RMAX (70 deg/s), a nose-down pitch step at FW_P_RMAX_NEG (60 deg/s)."""
    f = fleet(mission)
    roll0, pitch0 = f.roll.copy(), f.pitch.copy()
    f.set_attitude_setpoint(roll0 + math.radians(40), pitch0 - math.radians(35), f.throttle)
    f.advance(0.1, 0.002)
    np.testing.assert_allclose(f.roll - roll0, math.radians(7.0), rtol=1e-6)
    np.testing.assert_allclose(f.pitch - pitch0, -math.radians(6.0), rtol=1e-6)


def test_a_banked_turn_is_coordinated(mission):
    """Held at 30 deg of bank, level: no sideslip and the course turns at g tan(mu) / V."""
    f = fleet(mission)
    n = f.size
    speed = np.linalg.norm(f.velocity, axis=1)
    f.velocity = f.velocity * np.array([1.0, 1.0, 0.0]) * (18.0 / np.hypot(f.velocity[:, 0], f.velocity[:, 1]))[:, None]
    mu = np.full(n, math.radians(30))
    for _ in range(150):  # let the attitude settle on the level turn's set-point
        speed, course, _ = f.flight_path()
        f.set_command(f.mass * 0.0038 * speed ** 2, f.mass * f.g / np.cos(mu), mu)
        f.advance(0.02, 0.01)
    speed, course0, gamma = f.flight_path()
    yaw, alpha, _ = coordinated_attitude(f.velocity, f.roll, f.pitch)
    body_y = _body_y(f.roll, f.pitch, yaw)
    velocity_ned = np.column_stack([f.velocity[:, 1], f.velocity[:, 0], -f.velocity[:, 2]])
    np.testing.assert_allclose(np.einsum("ni,ni->n", body_y, velocity_ned), 0.0, atol=1e-9)  # no sideslip
    f.advance(0.5, 0.01)
    _, course1, _ = f.flight_path()
    rate = ((course1 - course0 + np.pi) % (2 * np.pi) - np.pi) / 0.5
    np.testing.assert_allclose(rate, f.g * np.tan(mu) / speed, rtol=0.02)
    np.testing.assert_allclose(f.bank, mu, atol=0.01)
    assert np.all((alpha > 0) & (alpha < 0.2))


def _body_y(roll, pitch, yaw):
    """The FRD body y axis in NED: the second column of R_z(yaw) R_y(pitch) R_x(roll), written out."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.column_stack([cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr])


def test_the_lift_is_limited_by_the_stall(mission):
    """Pitched far up at a slow speed, the lift is 0.5 rho V^2 S C_L_max, not more."""
    f = fleet(mission)
    slow = f.velocity / np.linalg.norm(f.velocity, axis=1, keepdims=True) * 8.0
    f.velocity = slow
    f.roll, f.pitch = np.zeros(f.size), np.full(f.size, math.radians(25))
    f._forces(f.velocity, f.roll, f.pitch, f.throttle)
    m = f.model
    np.testing.assert_allclose(f.lift, m.dynamic_pressure_area(8.0) * m.lift_coefficient_max)


def test_the_motor_lags_and_thrust_falls_with_airspeed(mission):
    f = fleet(mission)
    t0 = f.throttle.copy()
    f.set_attitude_setpoint(f.roll_set, f.pitch_set, np.ones(f.size))
    f.advance(0.1, 0.001)
    np.testing.assert_allclose(f.throttle, 1 - (1 - t0) * math.exp(-1), rtol=1e-4)
    speed = np.linalg.norm(f.velocity, axis=1)
    np.testing.assert_allclose(f.thrust, f.throttle * 30.0 * (1 - speed / 60.0), rtol=1e-9)


def test_the_ground_stations_lag_model_predicts_the_vehicles_attitude(mission):
    """gcs.control.lag, led within the rate limits, predicts the plant's roll, pitch and throttle exactly."""
    f = fleet(mission)
    a = {k: np.array([v] * f.size) for k, v in mission.aircraft(mission.vehicles[0]).si().items()}
    lag = AttitudeLag(LagModel.of(a), 0.02)
    lag.reset(np.column_stack([f.roll, f.pitch, f.throttle]))
    rng = np.random.default_rng(3)
    for _ in range(100):
        wanted = lag.state + rng.uniform(-0.05, 0.05, (f.size, 3))
        lead = lag.lead(wanted)
        f.set_attitude_setpoint(*lead.T)
        f.advance(0.02, 0.002)
        lag.advance(lead)
    np.testing.assert_allclose(np.column_stack([f.roll, f.pitch, f.throttle]), lag.state, atol=1e-6)


def test_the_residual_of_the_lag_prediction_is_within_the_stated_model_error():
    """The ground station's Px4Encoder (lead, and the input as a ramp) against the vehicle in cruise.yaml's
    disturbance, told d with an error of up to 0.3 m/s^2 per axis, a new random command every period (load factor
    0.5-1.5, bank +-29 deg, thrust +-3 N off the drag): the plant's acceleration departs from F + G u along the ramp
    plus d by no more than cruise.yaml's observer.ido.model_error_mps2, at every substep of every period (6 s)."""
    m = load_mission(MISSIONS / "cruise.yaml")
    stated = np.array(m.observer.ido.model_error_mps2)
    f = Emulator(m).fleet
    period = 1.0 / m.run.control_rate_hz
    encoder = setpoint.Px4Encoder(setpoint.Px4Scales.of(m), period)
    mass, g, k = encoder.scales.mass, m.gravity_mps2, m.vehicle_defaults.drag_per_m
    rng = np.random.default_rng(1)
    worst, substeps, peak = np.zeros(3), 20, 0.0
    for _ in range(300):
        speed, chi, gamma = f.flight_path()
        peak = max(peak, np.abs(f.delta @ f.C.T).max())
        command = Allocation(thrust=np.clip(mass * k * speed**2 + rng.uniform(-3.0, 3.0, f.size), 0.0, None),
                             lift=mass * g * (1 + rng.uniform(-0.5, 0.5, f.size)), bank=rng.uniform(-0.5, 0.5, f.size))
        estimate = f.delta @ f.C.T + rng.uniform(-0.3, 0.3, (f.size, 3))
        sp, applied = encoder.send(command, chi, gamma, speed, estimate)
        f.set_attitude_setpoint(*setpoint.roll_pitch(sp.quaternion), sp.thrust.astype(float))
        u0, u1 = model.deallocate(applied, mass, g), model.deallocate(applied.ramp_to, mass, g)
        for j in range(1, substeps + 1):
            f.advance(period / substeps, period / substeps)
            v = f.velocity
            plant = f._forces(v, f.roll, f.pitch, f.throttle) - [0.0, 0.0, g]  # without d
            _, c, gm = model.flight_path(v, chi, gamma, m.vehicle_defaults.v_floor_mps)
            known = model.acceleration(u0 + (u1 - u0) * j / substeps, c, gm, g, model.drift(v, g, k))
            worst = np.maximum(worst, np.abs(plant - known).max(axis=0))
    assert peak > 0.5, peak  # the disturbance is there, and turns the path
    assert np.all(worst <= stated), worst
    assert np.all(worst >= 0.2 * stated)  # the bound is not vacuous: the residual reaches a fair part of it


def test_a_command_within_the_reach_is_where_the_ramp_ends():
    """With safety.robust.autopilot_lag (cruise-6dof.yaml): a command drawn within the reach the last period
    returned (``Allocation.reach``) is where the next ramp ends, within ``safety.robust.lag_tolerance_g``, and the
    ramp starts where the last one ended; both ends lie in the reach's box.  The vehicle flies the ramp (the lag
    prediction is exact on this plant: test_the_lag_prediction_matches_the_fleet)."""
    m = load_mission(MISSIONS / "cruise-6dof.yaml")
    assert m.safety.robust.autopilot_lag
    tol = m.safety.robust.lag_tolerance_g
    f = Emulator(m).fleet
    period = 1.0 / m.run.control_rate_hz
    encoder = setpoint.Px4Encoder(setpoint.Px4Scales.of(m), period, autopilot_lag=True)
    mass, g = encoder.scales.mass, m.gravity_mps2
    rng = np.random.default_rng(5)
    speed, chi, gamma = f.flight_path()
    sp, applied = encoder.send(Allocation(thrust=mass * 0.5, lift=mass * g, bank=np.zeros(f.size)), chi, gamma,
                               speed, f.delta @ f.C.T)
    misses = []
    for _ in range(150):
        reach, start = applied.reach, model.deallocate(applied.ramp_to, mass, g)
        f.set_attitude_setpoint(*setpoint.roll_pitch(sp.quaternion), sp.thrust.astype(float))
        f.advance(period, period / 10)
        share = rng.uniform(0.0, 1.0, (f.size, 3))
        target = reach.rows_lower + share * (reach.rows_upper - reach.rows_lower)
        wanted = np.linalg.solve(reach.rows, target[..., None])[..., 0]
        speed, chi, gamma = f.flight_path()
        sp, applied = encoder.send(model.allocate(wanted, mass, g), chi, gamma, speed, f.delta @ f.C.T)
        first, end = model.deallocate(applied, mass, g), model.deallocate(applied.ramp_to, mass, g)
        for u in (first, end):
            assert np.all(u >= reach.lower - 2e-3) and np.all(u <= reach.upper + 2e-3)
        np.testing.assert_allclose(first, start, atol=2e-3)
        misses.append(np.linalg.norm(end - wanted, axis=1).max())
    assert max(misses) <= tol, max(misses)
