"""Tests of plant_sim.emulator: the clock, telemetry content and rates, frozen disarmed vehicles, the HOLD loiter."""

import math
from collections import Counter

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from mission import load_mission
from plant_sim.emulator import Emulator
from plant_sim.telemetry import DEFAULT_RATES_HZ, EARTH_RADIUS_M

from .support import MISSIONS, GroundStation, cruise, cruise_ideal, of_type, paper, speed_and_centre_distance


def counts_over(gcs, index: int, seconds: float, step: float = 0.02) -> Counter:
    """Message counts of vehicle ``index`` over the next ``seconds`` of advance(step) calls."""
    counts = Counter()
    for _ in range(round(seconds / step)):
        gcs.emulator.advance(step)
        counts.update(m.get_type() for m in gcs.read(index))
    return counts


def test_sysids_are_the_mission_ids():
    assert Emulator(paper()).sysids == [1, 2, 3, 4]


def test_sysid_outside_mavlink_range_is_rejected():
    m = paper()
    vehicles = [m.vehicles[0].model_copy(update={"id": 300}), *m.vehicles[1:]]
    with pytest.raises(ValueError, match=r"UAV1.*300.*1\.\.255"):
        Emulator(m.model_copy(update={"vehicles": vehicles}))


def test_clock_counts_whole_microseconds():
    e = Emulator(paper())
    assert e.time_us == 0
    e.advance(0.0)
    assert e.time_us == 0
    for _ in range(3):
        e.advance(0.0200004)
    assert e.time_us == 60_000
    with pytest.raises(ValueError, match="negative"):
        e.advance(-0.1)


def test_everything_is_due_at_time_zero():
    gcs = GroundStation(Emulator(paper()))
    gcs.emulator.advance(0.0)
    assert Counter(m.get_type() for m in gcs.read(0)) == Counter(list(DEFAULT_RATES_HZ))
    gcs.emulator.advance(0.0)
    assert gcs.read(0) == []


def test_telemetry_rates_over_ten_seconds():
    gcs = GroundStation(Emulator(paper()))
    gcs.emulator.advance(0.0)
    gcs.read(1)
    counts = counts_over(gcs, 1, 10.0)
    assert counts == Counter({name: round(10 * hz) for name, hz in DEFAULT_RATES_HZ.items()})


def test_fast_streams_come_exactly_once_per_20_ms_step():
    gcs = GroundStation(Emulator(paper()))
    for _ in range(100):
        gcs.emulator.advance(0.02)
        kinds = Counter(m.get_type() for m in gcs.read(0))
        assert kinds["LOCAL_POSITION_NED"] == kinds["DEBUG_VECT"] == 1


def test_rates_option_and_irregular_steps():
    gcs = GroundStation(Emulator(paper(), rates_hz={"GLOBAL_POSITION_INT": 25, "DEBUG_VECT": 0}))
    gcs.emulator.advance(0.0)
    gcs.read(0)
    counts = counts_over(gcs, 0, 4.0, step=0.004)
    assert counts["GLOBAL_POSITION_INT"] == 100 and counts["DEBUG_VECT"] == 0
    assert counts["LOCAL_POSITION_NED"] == 200


def test_unknown_rate_name_is_rejected():
    with pytest.raises(ValueError, match="POSITION_TARGET"):
        Emulator(paper(), rates_hz={"POSITION_TARGET": 5})


def test_set_message_interval_changes_the_rate():
    gcs = GroundStation(Emulator(paper()))
    gcs.emulator.advance(0.0)
    gcs.read(0)
    assert gcs.ack(0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 50_000) == 0
    assert counts_over(gcs, 0, 2.0)["ATTITUDE"] == 41  # the first at once, then every 50 ms
    assert gcs.ack(0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1) == 0
    assert counts_over(gcs, 0, 2.0)["ATTITUDE"] == 0


def first(gcs, index, name):
    gcs.emulator.advance(0.0)
    (msg,) = of_type(gcs.read(index), name)
    return msg


@pytest.mark.parametrize("index", range(4))
def test_local_position_is_the_mission_start_in_ned(index):
    m = paper()
    gcs = GroundStation(Emulator(m))
    msg = first(gcs, index, "LOCAL_POSITION_NED")
    east, north, up = m.vehicles[index].position_m
    np.testing.assert_allclose([msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz], [north, east, -up, 0, 0, 0], atol=1e-6)
    assert msg.time_boot_ms == 0


def test_local_velocity_in_ned():
    m = cruise()
    msg = first(GroundStation(Emulator(m)), 0, "LOCAL_POSITION_NED")
    ve, vn, vu = m.vehicles[0].velocity_mps
    np.testing.assert_allclose([msg.vx, msg.vy, msg.vz], [vn, ve, -vu], atol=1e-5)


def test_global_position_is_the_mission_start():
    m = cruise()
    msg = first(GroundStation(Emulator(m)), 1, "GLOBAL_POSITION_INT")
    east, north, up = m.vehicles[1].position_m
    lat0 = m.home.latitude_deg
    lat = lat0 + math.degrees(north / EARTH_RADIUS_M)
    lon = m.home.longitude_deg + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    assert (msg.lat, msg.lon) == (round(lat * 1e7), round(lon * 1e7))
    assert (msg.alt, msg.relative_alt) == (round((m.home.altitude_m + up) * 1000), round(up * 1000))
    ve, vn, vu = m.vehicles[1].velocity_mps
    assert (msg.vx, msg.vy, msg.vz) == (round(vn * 100), round(ve * 100), round(-vu * 100))
    assert msg.hdg == 4500  # course 45 deg from east = heading 045


def test_home_position():
    m = paper()
    msg = first(GroundStation(Emulator(m)), 0, "HOME_POSITION")
    assert (msg.latitude, msg.longitude, msg.altitude) == (473977420, 85455940, 488000)
    assert (msg.x, msg.y, msg.z, list(msg.q)) == (0, 0, 0, [1, 0, 0, 0])


def test_attitude_reports_the_held_bank_and_the_course():
    """The ideal profile's vehicle: its attitude is the wind frame's (tests/plant_sim/test_px4_profile.py has the
    px4 profile's body attitude)."""
    gcs = GroundStation(Emulator(cruise_ideal()))
    gcs.emulator.advance(0.0)
    gcs.offboard(0, roll=0.4, pitch=0.05, yaw=math.radians(45), thrust=0.3)  # a right bank: mu = -0.4
    gcs.emulator.advance(0.1)
    (msg,) = of_type(gcs.read(0), "ATTITUDE")
    speed, chi, gamma = gcs.emulator.fleet.flight_path()
    assert msg.roll == pytest.approx(0.4, abs=1e-6)
    assert msg.pitch == pytest.approx(gamma[0], abs=1e-6)
    assert msg.yaw == pytest.approx(math.pi / 2 - chi[0], abs=1e-6)
    assert msg.yawspeed > 0.0  # a right turn: the heading increases


def test_vfr_hud_and_extended_state():
    m = cruise()
    gcs = GroundStation(Emulator(m))
    gcs.emulator.advance(0.0)
    msgs = gcs.read(0)
    (hud,), (ext,) = of_type(msgs, "VFR_HUD"), of_type(msgs, "EXTENDED_SYS_STATE")
    assert hud.groundspeed == pytest.approx(math.hypot(*m.vehicles[0].velocity_mps), rel=1e-6)
    assert hud.heading == 45 and hud.alt == pytest.approx(m.home.altitude_m + m.vehicles[0].position_m[2])
    assert ext.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    gcs.arm(0)
    gcs.emulator.vehicles[0].schedule.set_interval("EXTENDED_SYS_STATE", 1_000_000, 0)
    assert first(gcs, 0, "EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_IN_AIR


def test_debug_vect_is_the_true_disturbance_in_ned():
    gcs = GroundStation(Emulator(paper()))
    gcs.arm(2)
    for _ in range(37):
        gcs.emulator.advance(0.02)
    gcs.read(2)
    gcs.emulator.advance(0.02)
    (dist,) = of_type(gcs.read(2), "DEBUG_VECT")
    d_east, d_north, d_up = gcs.emulator.fleet.disturbance()[2]
    assert dist.name == "DIST" and dist.time_usec == gcs.emulator.time_us == 760_000
    np.testing.assert_allclose([dist.x, dist.y, dist.z], [d_north, d_east, -d_up], rtol=1e-6, atol=1e-7)


def test_disarmed_vehicles_are_frozen_and_the_clock_waits_for_an_armed_one():
    e = Emulator(paper())
    start = e.fleet.position.copy(), e.fleet.delta.copy()
    e.advance(1.0)
    assert e.fleet.time == 0.0
    np.testing.assert_array_equal(e.fleet.position, start[0])
    GroundStation(e).arm(1)
    e.advance(1.0)
    assert e.fleet.time == pytest.approx(1.0)
    frozen = [0, 2, 3]
    np.testing.assert_array_equal(e.fleet.position[frozen], start[0][frozen])
    np.testing.assert_array_equal(e.fleet.delta[frozen], start[1][frozen])
    np.testing.assert_array_equal(e.fleet.velocity[frozen], 0.0)
    assert not np.allclose(e.fleet.delta[1], start[1][1])


def test_offboard_set_point_flies():
    mission = cruise()
    start_velocity = np.asarray(mission.vehicles[0].velocity_mps)  # 18 m/s along (4, 4, 0.4): heading 045
    assert math.degrees(math.atan2(start_velocity[1], start_velocity[0])) == pytest.approx(45.0)
    gcs = GroundStation(Emulator(mission))
    # wings level, level flight, heading 045 with the n = 1 lift of the pitch-rate field at 18 m/s
    gcs.offboard(0, yaw=math.radians(45), pitch_rate=0.0, thrust=0.1)
    e = gcs.emulator
    before = e.fleet.position[0].copy()
    e.advance(0.5)
    # it holds the heading and horizontal speed it started with
    np.testing.assert_allclose(e.fleet.position[0, :2] - before[:2], 0.5 * start_velocity[:2], rtol=0.05)


@pytest.mark.parametrize("load, index", [(paper, 0), (paper, 3), (cruise, 0), (cruise, 2)])
def test_hold_loiters_at_cruise_speed_on_the_circle(load, index):
    m = load()
    d = m.vehicle_defaults
    gcs = GroundStation(Emulator(m, rates_hz=dict.fromkeys(DEFAULT_RATES_HZ, 0.0)))  # no telemetry: faster
    gcs.arm(index)
    e = gcs.emulator
    start_altitude = e.fleet.position[index, 2]
    centre = e.loiter.centre[index].copy()
    for _ in range(90 * 25):
        e.advance(0.04)
    speed, distance = speed_and_centre_distance(e, index)
    assert speed == pytest.approx(d.cruise_speed_mps, rel=0.10)
    assert distance == pytest.approx(d.loiter_radius_m, rel=0.20)
    assert e.fleet.position[index, 2] == pytest.approx(start_altitude, abs=3.0)
    np.testing.assert_array_equal(e.loiter.centre[index], centre)
    assert e.fleet.bank[index] > 0.0  # counter-clockwise: a left turn


def test_hold_centre_is_one_radius_left_of_the_course():
    m = cruise()
    e = Emulator(m)
    GroundStation(e).arm(0)
    course = math.atan2(m.vehicles[0].velocity_mps[1], m.vehicles[0].velocity_mps[0])
    left = course + math.pi / 2
    expected = np.array(m.vehicles[0].position_m[:2]) + 60.0 * np.array([math.cos(left), math.sin(left)])
    np.testing.assert_allclose(e.loiter.centre[0], expected, atol=1e-9)
    assert e.loiter.altitude[0] == m.vehicles[0].position_m[2]


def test_failsafe_hold_starts_where_offboard_was_lost():
    """Pins the offboard failsafe's HOLD: the loiter begins where the vehicle was when set-points stopped."""
    gcs = GroundStation(Emulator(cruise()))
    gcs.offboard(1, yaw=math.radians(45), thrust=0.1)
    e = gcs.emulator
    while e.mode(1) == "OFFBOARD":
        e.advance(0.02)
    np.testing.assert_allclose(e.loiter.altitude[1], e.fleet.position[1, 2], atol=0.5)
    speed, distance = speed_and_centre_distance(e, 1)
    assert distance == pytest.approx(60.0, abs=1.0)


def test_fleet_schedule_rows_are_the_vehicles_schedules():
    e = Emulator(paper())
    e.vehicles[2].schedule.set_interval("ATTITUDE", 30_000, 10_000)
    k = e.schedule.rows[2]._interval  # the row of the fleet's arrays, not a copy
    assert k.base is e.schedule.interval_us
    assert e.schedule.interval_us[2].tolist() == [e.vehicles[2].schedule.interval_us[n] or 0 for n in DEFAULT_RATES_HZ]
    assert e.schedule.next_us[2, list(DEFAULT_RATES_HZ).index("ATTITUDE")] == 30_000
    assert e.next_due_us() == 0  # the rest is due at once
    e.advance(0.0)
    assert e.next_due_us() == 20_000
    for v in e.vehicles:
        for name in DEFAULT_RATES_HZ:
            v.schedule.set_interval(name, None, 0)
    assert e.next_due_us() is None


def test_explicit_system_ids_for_a_fleet_beyond_255():
    m = paper()
    e = Emulator(m, sysids=[7, 7, 8, 9])
    assert e.sysids == [7, 7, 8, 9] and e.vehicles[1].sysid == 7
    with pytest.raises(ValueError, match=r"sysids: need 4 MAVLink system ids in 1\.\.255, got 3"):
        Emulator(m, sysids=[1, 2, 3])
    with pytest.raises(ValueError, match=r"sysids: need 4 MAVLink system ids in 1\.\.255"):
        Emulator(m, sysids=[1, 2, 3, 256])


@pytest.mark.parametrize("position, velocity", [
    ([3e7, -3e7, 5e6], [4e4, -4e4, 1e4]),  # flown off the map: beyond int32 mm and int16 cm/s
    ([math.nan, 0.0, 0.0], [math.nan, 1.0, 0.0]),
    ([math.inf, 0.0, -math.inf], [0.0, -math.inf, 0.0]),
])
def test_a_vehicle_far_off_the_map_still_gets_its_telemetry_out(position, velocity):
    """A diverged flight must not stop the emulator: integer fields saturate, and every stream still goes."""
    gcs = GroundStation(Emulator(paper()))
    fleet = gcs.emulator.fleet
    fleet.position[1], fleet.velocity[1] = position, velocity
    gcs.emulator.advance(0.0)
    counts = counts_over(gcs, 1, 2.0)
    assert set(counts) >= set(DEFAULT_RATES_HZ) - {"HOME_POSITION"}
    assert counts["GLOBAL_POSITION_INT"] >= 20 and counts["VFR_HUD"] >= 8


def test_one_vectorised_integration_steps_the_whole_fleet():
    """However many vehicles fly, an advance is one integration of the fleet's arrays: the dynamics
    are called once per advance with every vehicle's rows, never once per vehicle."""
    mission = load_mission(MISSIONS / "swarm-100.yaml")
    gcs = GroundStation(Emulator(mission))
    for i in range(len(mission.vehicles)):
        gcs.offboard(i, thrust=0.5)
    e = gcs.emulator
    calls = []
    derivative = e.fleet._derivative
    e.fleet._derivative = lambda t, y, rows=None: calls.append(len(y)) or derivative(t, y, rows)  # this fleet only
    for _ in range(5):
        e.advance(0.02)
    steps = 5 * math.ceil(0.02 / mission.run.plant_substep_s - 1e-9)  # RK4 substeps
    assert calls == [100] * 4 * steps
