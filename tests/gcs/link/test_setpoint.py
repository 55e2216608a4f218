"""The set-point contract end to end: gcs encodes, pymavlink packs and parses, plant_sim decodes."""

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.control.model import Allocation
from gcs.link import frames, setpoint
from plant_sim.attitude import Airframe, decode_set_point

G = 9.81


def _scales(n, mass=1.5, scale=40.0, reverse=True, v_floor=1.0):
    return setpoint.SetpointScales(np.full(n, mass), np.full(n, scale), np.full(n, reverse), v_floor, G)


def _over_the_wire(command, chi, gamma, speed, scales):
    """Encode, pack and parse with pymavlink, decode in the plant; return the decoded set-points."""
    sp = setpoint.encode(command, chi, gamma, speed, scales)
    sender = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    receiver = mavlink.MAVLink(None)
    out = []
    for i in range(len(chi)):
        target = i % 255 + 1
        msg = receiver.parse_char(setpoint.message(sp, i, target, 1234).pack(sender))
        assert msg.get_type() == "SET_ATTITUDE_TARGET" and (msg.target_system, msg.target_component) == (target, 1)
        assert msg.type_mask == (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                                 | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
        frame = Airframe(float(scales.mass[i]), G, scales.v_floor, float(scales.thrust_scale[i]),
                         bool(scales.reverse_thrust[i]))
        out.append(decode_set_point(msg.q, msg.body_pitch_rate, msg.thrust, msg.type_mask, float(speed[i]), frame))
    return sp, out


def test_random_states_round_trip_within_float32():
    rng = np.random.default_rng(3)
    n = 500
    chi = rng.uniform(-np.pi, np.pi, n)
    gamma = rng.uniform(-1.3, 1.3, n)
    mu = rng.uniform(-3.0, 3.0, n)
    lift = rng.uniform(-30, 60, n)
    thrust = rng.uniform(-39, 39, n)
    speed = rng.choice([0.0, 0.4, 5.0, 25.0], n)
    scales = _scales(n)
    cmd = Allocation(thrust, lift, mu)
    sp, decoded = _over_the_wire(cmd, chi, gamma, speed, scales)
    got = np.array([[d.thrust_n, d.lift_n, d.bank_rad, d.course_rad, d.flight_path_rad] for d in decoded])
    np.testing.assert_allclose(got[:, 0], thrust, atol=1e-5)
    np.testing.assert_allclose(got[:, 1], lift, atol=2e-4, rtol=1e-5)
    np.testing.assert_allclose(got[:, 2], mu, atol=1e-5)
    np.testing.assert_allclose(frames.wrap_pi(got[:, 3] - chi), 0.0, atol=1e-5)
    np.testing.assert_allclose(got[:, 4], gamma, atol=1e-5)
    # the ground station's own account of what the vehicle holds is the vehicle's
    held = setpoint.held(sp, speed, scales)
    np.testing.assert_allclose(held.thrust, got[:, 0], atol=1e-9)
    np.testing.assert_allclose(held.lift, got[:, 1], atol=1e-6)
    np.testing.assert_allclose(held.bank, got[:, 2], atol=1e-9)


@pytest.mark.parametrize("chi_deg, yaw_deg", [(90, 0), (0, 90), (-90, 180), (180, -90)])
def test_headings_north_east_south_west(chi_deg, yaw_deg):
    """ENU course 90 deg (north) is NED yaw 0; east is yaw 90; south 180; west -90."""
    roll, pitch, yaw = frames.euler_from_wind(0.0, np.radians(chi_deg), 0.0)
    assert abs(frames.wrap_pi(yaw - np.radians(yaw_deg))) < 1e-12
    _, decoded = _over_the_wire(Allocation(np.zeros(1), np.full(1, G * 1.5), np.zeros(1)),
                                np.radians([chi_deg]), np.zeros(1), np.full(1, 10.0), _scales(1))
    assert abs(frames.wrap_pi(decoded[0].course_rad - np.radians(chi_deg))) < 1e-6


def test_left_turn_is_negative_roll_and_climb_positive_pitch():
    """mu > 0 increases chi: a left turn, which FRD calls negative roll.  gamma > 0 is nose up."""
    roll, pitch, _ = frames.euler_from_wind(0.3, 0.0, 0.2)
    assert roll == pytest.approx(-0.3) and pitch == pytest.approx(0.2)
    q = frames.quaternion_from_wind(0.3, np.pi / 2, 0.0)[0]  # heading north, banked left
    # body y (right wing) of a left bank points up: its NED z component is negative
    w, x, y, z = q
    right_wing_down = 2 * (y * z + w * x)  # R[2,1] of the body-to-NED rotation
    assert right_wing_down < 0
    _, (left, right) = _over_the_wire(Allocation(np.zeros(2), np.full(2, 20.0), np.array([0.4, -0.4])),
                                      np.zeros(2), np.array([0.2, -0.2]), np.full(2, 12.0), _scales(2))
    assert left.bank_rad > 0 > right.bank_rad
    assert left.flight_path_rad > 0 > right.flight_path_rad


def test_load_factor_survives_rest_through_the_speed_floor():
    """At V = 0 both sides floor the speed at v_floor, so a 3 g pull from rest arrives as 3 g."""
    scales = _scales(1, mass=2.0)
    cmd = Allocation(np.zeros(1), np.full(1, 3 * 2.0 * G), np.zeros(1))
    sp, (d,) = _over_the_wire(cmd, np.zeros(1), np.zeros(1), np.zeros(1), scales)
    assert sp.body_pitch_rate[0] == pytest.approx(G * 2.0)  # (g / 1 m/s) (3 - 1)
    assert d.lift_n == pytest.approx(3 * 2.0 * G, rel=1e-6)


def test_thrust_range_without_reverse_clips_at_zero_and_full_scale():
    scales = _scales(3, scale=20.0, reverse=False)
    cmd = Allocation(np.array([-5.0, 10.0, 50.0]), np.full(3, 15.0), np.zeros(3))
    sp, decoded = _over_the_wire(cmd, np.zeros(3), np.zeros(3), np.full(3, 15.0), scales)
    np.testing.assert_allclose(sp.thrust, [0.0, 0.5, 1.0])
    np.testing.assert_allclose([d.thrust_n for d in decoded], [0.0, 10.0, 20.0], atol=1e-5)
    np.testing.assert_allclose(setpoint.held(sp, np.full(3, 15.0), scales).thrust, [0.0, 10.0, 20.0], atol=1e-5)


def test_enu_ned_swap():
    np.testing.assert_array_equal(frames.ned_from_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(frames.enu_from_ned(frames.ned_from_enu([[1.0, 2.0, 3.0]])), [[1.0, 2.0, 3.0]])


def test_quaternions_are_scipys_zyx():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(11)
    mu, chi, gamma = rng.uniform(-3, 3, 200), rng.uniform(-3.1, 3.1, 200), rng.uniform(-1.5, 1.5, 200)
    roll, pitch, yaw = frames.euler_from_wind(mu, chi, gamma)
    xyzw = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll])).as_quat()
    np.testing.assert_allclose(frames.quaternion_from_wind(mu, chi, gamma), np.roll(xyzw, 1, axis=1), atol=1e-12)
    back = frames.wind_from_quaternion(np.roll(xyzw, 1, axis=1))
    np.testing.assert_allclose(back[0], mu, atol=1e-9)
    np.testing.assert_allclose(frames.wrap_pi(back[1] - chi), 0.0, atol=1e-9)
    np.testing.assert_allclose(back[2], gamma, atol=1e-9)


@pytest.mark.parametrize("n", [5, 40])
def test_the_fleets_set_points_packed_at_once_are_the_packets_sent_one_by_one(n):
    """Link.send_rows (RowPacker over setpoint.columns) against Link.send of setpoint.message for each vehicle:
    the same bytes, sequence numbers (across their wrap) and counters; n = 40 packs in numpy, n = 5 row by row."""
    from gcs.link.network import PipeConnection
    from gcs.link.vehicles import Link
    rng = np.random.default_rng(n)
    sp = setpoint.Setpoints(quaternion=rng.normal(size=(n, 4)).astype(np.float32),
                            body_pitch_rate=rng.normal(size=n).astype(np.float32),
                            thrust=rng.uniform(0, 1, n).astype(np.float32))
    sp.thrust[::3] = 0.0
    sp.body_pitch_rate[::4] = 0.0
    sysids = [i + 1 for i in range(n)]
    sent = []
    for fleet in (True, False):
        out = []
        conns = [PipeConnection(f"pipe:{s}", out.append, lambda: [], write_many=lambda items, out=out: out.extend(
            b for _, b in items), key=s) for s in sysids]
        conns[1].mav.seq = 250  # near the wrap
        link = Link(conns, [(s, f"UAV{s}") for s in sysids])
        for conn, s in zip(conns, sysids):
            link.vehicles[s].connection = conn
        for ms in (7, 2 ** 32 + 9):
            if fleet:
                link.send_rows(sysids, setpoint.PACKER, setpoint.columns(sp, sysids, ms),
                               lambda i, ms=ms: setpoint.message(sp, i, sysids[i], ms))
            else:
                for i, s in enumerate(sysids):
                    link.send(s, setpoint.message(sp, i, s, ms))
        sent.append((out, [(c.mav.seq, c.mav.total_packets_sent, c.mav.total_bytes_sent) for c in conns]))
    assert sent[0] == sent[1]
    assert len(sent[0][0]) == 2 * n
