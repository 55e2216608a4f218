"""The per-packet scalar maths of the emulator against independent references (scipy's Rotation, numpy).

The set-point decoder and the telemetry encoder run on every packet, so they
are plain float maths; these tests pin them to 1e-12.
"""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink
from scipy.spatial.transform import Rotation

from plant_sim.attitude import Airframe, decode_set_point
from plant_sim.telemetry import Home, TelemetryEncoder, VehicleState

RNG_SEED = 20240613


def reference_decode(q, pitch_rate, thrust, type_mask, speed, a: Airframe):
    """decode_set_point written with scipy's Rotation and numpy."""
    values = np.array([*q, pitch_rate, thrust], dtype=float)
    if type_mask & 0x80 or not np.all(np.isfinite(values)) or not np.any(values[:4]):
        return None
    yaw, pitch, roll = Rotation.from_quat(np.roll(values[:4], -1)).as_euler("ZYX")
    course, flight_path, bank = (np.pi / 2 - yaw + np.pi) % (2 * np.pi) - np.pi, pitch, -roll
    rate = 0.0 if type_mask & 0x02 else values[4]
    n = rate * max(speed, a.v_floor_mps) / a.gravity_mps2 + np.cos(flight_path) * np.cos(bank)
    thrust_n = np.clip(values[5], -1.0 if a.reverse_thrust else 0.0, 1.0) * a.thrust_scale_n
    return thrust_n, n * a.mass_kg * a.gravity_mps2, bank, course, flight_path


def approx(expected):
    return pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_decode_set_point_matches_scipy():
    rng = np.random.default_rng(RNG_SEED)
    for k in range(3000):
        q = rng.normal(size=4).astype(np.float32).astype(float).tolist()  # MAVLink carries float32
        if k % 7 == 0:
            q[k % 4] = 0.0
        rate, thrust = (float(np.float32(x)) for x in (rng.normal() * 0.5, rng.uniform(-1.5, 1.5)))
        mask = int(rng.choice([0, 0x02, 0x07]))
        a = Airframe(float(rng.uniform(0.5, 5.0)), 9.81, 1.0, float(rng.uniform(5, 50)), bool(k % 2))
        speed = float(rng.uniform(0.0, 40.0))
        sp = decode_set_point(q, rate, thrust, mask, speed, a)
        got = (sp.thrust_n, sp.lift_n, sp.bank_rad, sp.course_rad, sp.flight_path_rad)
        assert got == approx(reference_decode(q, rate, thrust, mask, speed, a))


def test_decode_set_point_takes_the_speed_lazily():
    a = Airframe(2.0, 9.81, 1.0, 20.0, False)
    q = [0.9, 0.1, 0.2, 0.3]
    assert decode_set_point(q, 0.3, 0.5, 0, lambda: 17.0, a) == decode_set_point(q, 0.3, 0.5, 0, 17.0, a)
    assert decode_set_point(q, 0.3, 0.5, 0x80, lambda: pytest.fail("speed not needed"), a) is None


class Reference:
    """The telemetry conversions as scipy's Rotation writes them."""

    def __init__(self):
        self.last = None
        self.rates = np.zeros(3)

    def attitude(self, s):
        euler = np.array([-s.bank, s.flight_path, (np.pi / 2 - s.course + np.pi) % (2 * np.pi) - np.pi])
        if self.last is None or s.time_us > self.last[0]:
            if self.last is not None:
                r0 = Rotation.from_euler("ZYX", self.last[1][::-1])
                self.rates = (r0.inv() * Rotation.from_euler("ZYX", euler[::-1])).as_rotvec() / (
                    (s.time_us - self.last[0]) * 1e-6)
            self.last = (s.time_us, euler)
        x, y, z, w = Rotation.from_euler("ZYX", euler[::-1]).as_quat()
        return [float(v) for v in (*euler, *self.rates)], [float(v) for v in (w, x, y, z, *self.rates)]


def test_attitude_messages_match_scipy():
    rng = np.random.default_rng(RNG_SEED + 2)
    encoder, reference = TelemetryEncoder(mavlink.MAVLink(None, 1, 1), Home(47.0, 8.0, 400.0)), Reference()
    t, chi, gamma, mu = 0, 0.3, 0.05, 0.2
    for _ in range(2000):
        t += int(rng.choice([0, 1, 20_000, 100_000]))
        step = float(rng.choice([0.0, 1e-9, 1e-4, 0.1, 3.0]))
        chi, mu = chi + rng.normal() * step, mu + rng.normal() * step
        gamma = float(np.clip(gamma + rng.normal() * step, -1.5, 1.5))
        s = VehicleState(t, (0.0, 0.0, 0.0), (20.0, 0.0, 0.0), 20.0, chi, gamma, mu, 0.5, (0.0, 0.0, 0.0), True)
        expected_attitude, expected_quaternion = reference.attitude(s)
        att = encoder.message("ATTITUDE", s)
        quat = encoder.message("ATTITUDE_QUATERNION", s)
        assert [att.roll, att.pitch, att.yaw, att.rollspeed, att.pitchspeed, att.yawspeed] == approx(expected_attitude)
        assert [quat.q1, quat.q2, quat.q3, quat.q4, quat.rollspeed, quat.pitchspeed,
                quat.yawspeed] == approx(expected_quaternion)


def test_position_messages_take_arrays_or_tuples():
    encoder = TelemetryEncoder(mavlink.MAVLink(None, 1, 1), Home(47.0, 8.0, 400.0))
    args = dict(time_us=120_000, speed=21.0, course=0.4, flight_path=0.1, bank=0.2, throttle=0.6, armed=True)
    vectors = dict(position=[10.5, -20.25, 100.0], velocity=[18.0, 9.0, -1.5], disturbance=[0.1, -0.2, 0.3])
    as_tuples = VehicleState(**args, **{k: tuple(v) for k, v in vectors.items()})
    as_arrays = VehicleState(**args, **{k: np.array(v) for k, v in vectors.items()})
    for name in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD", "DEBUG_VECT"):
        a, b = encoder.message(name, as_tuples), encoder.message(name, as_arrays)
        assert a.to_dict() == b.to_dict()
    local = encoder.message("LOCAL_POSITION_NED", as_tuples)
    assert (local.x, local.y, local.z, local.vx, local.vy, local.vz) == (-20.25, 10.5, -100.0, 9.0, 18.0, 1.5)
    gpi = encoder.message("GLOBAL_POSITION_INT", as_tuples)
    lat = 47.0 + math.degrees(-20.25 / 6378137.0)
    assert gpi.lat == round(lat * 1e7) and gpi.relative_alt == 100_000 and (gpi.vx, gpi.vy, gpi.vz) == (900, 1800, 150)


@pytest.mark.parametrize("course, heading", [(math.pi / 2, 0), (math.nextafter(math.pi / 2, 4.0), 0),
                                             (math.pi / 2 - 1e-9, 0), (0.0, 90), (-math.pi / 2, 180), (math.pi, 270),
                                             (math.nan, 0)])
def test_headings_are_whole_degrees_in_0_to_359_and_centidegrees_below_36000(course, heading):
    """North is 0 and east 90 (ENU course measured from east); a course a hair past north, whose heading in
    degrees rounds to 360.0, is north, as is a vehicle without a course yet."""
    encoder = TelemetryEncoder(mavlink.MAVLink(None, 1, 1), Home(47.0, 8.0, 400.0))
    s = VehicleState(time_us=0, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), speed=0.0, course=course,
                     flight_path=0.0, bank=0.0, throttle=0.0, disturbance=(0.0, 0.0, 0.0), armed=False)
    assert encoder.message("VFR_HUD", s).heading == heading
    assert encoder.message("GLOBAL_POSITION_INT", s).hdg == 100 * heading


@pytest.mark.parametrize("body", [False, True])
def test_fleet_encoder_gives_each_encoders_fields_bit_for_bit(body):
    """FleetEncoder's fields of the numpy-built streams are, value for value and bit for bit, what each vehicle's
    TelemetryEncoder gives for its VehicleState: random states (a NaN course, headings near 0 and 360 deg, positions
    off the integer range), the body's own attitude or the wind frame's, rates over several instants."""
    from plant_sim.telemetry import FLEET_STREAMS, FleetEncoder

    rng = np.random.default_rng(11 + body)
    n, home = 40, Home(47.397742, 8.545594, 488.0)
    scalar = [TelemetryEncoder(mavlink.MAVLink(None), home) for _ in range(n)]
    fleet = [TelemetryEncoder(mavlink.MAVLink(None), home) for _ in range(n)]
    rows = np.arange(n)
    for t in (0, 20_000, 40_000, 40_000, 100_000):
        position = rng.normal(0.0, 300.0, (n, 3))
        position[0] = (3e6, -3e6, 5e5)  # beyond int32 at 1e7 per degree and 1000 per metre
        velocity = rng.normal(0.0, 20.0, (n, 3))
        speed = np.linalg.norm(velocity, axis=1)
        course = rng.uniform(-math.pi, math.pi, n)
        course[1], course[2], course[3] = math.nan, math.pi / 2 + 1e-17, math.pi / 2 - 1e-12
        flight_path, bank, throttle = rng.uniform(-0.3, 0.3, n), rng.uniform(-0.8, 0.8, n), rng.uniform(-1.2, 1.2, n)
        euler = rng.uniform(-1.0, 1.0, (n, 3)) if body else None
        encoder = FleetEncoder(home, t, position, velocity, speed, course, flight_path, bank, throttle, euler)
        states = [VehicleState(t, *row, armed=True, disturbance=(0.0, 0.0, 0.0),
                               body=None if euler is None else tuple(euler[i].tolist()))
                  for i, row in enumerate(zip(position.tolist(), velocity.tolist(), speed.tolist(), course.tolist(),
                                              flight_path.tolist(), bank.tolist(), throttle.tolist()))]
        for name in FLEET_STREAMS:
            got = encoder.fields(name, rows, fleet)
            for i, s in enumerate(states):
                want = scalar[i].fields(name, s)
                mine = [np.broadcast_to(np.asarray(v), (n,))[i].item() for v in got]
                assert len(mine) == len(want), name
                for a, b in zip(mine, want):
                    assert type(a) is type(b) or (isinstance(b, int) and float(a).is_integer()), (name, i, a, b)
                    assert repr(float(a)) == repr(float(b)), (name, i, a, b)
