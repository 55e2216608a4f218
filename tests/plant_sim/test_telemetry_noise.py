"""The emulator's bounded telemetry noise (``run.telemetry_noise``): on what is sent, never on the plant."""

import numpy as np
import pytest

from plant_sim.emulator import Emulator

from .support import GroundStation, cruise, of_type

BOUND = np.array([0.05, 0.08, 0.02])  # m/s per ENU axis
POSITION_BOUND = np.array([0.5, 0.3, 0.1])  # m


def noisy(seed=0, velocity=BOUND, position=POSITION_BOUND):
    m = cruise()
    run = m.run.model_copy(update={"seed": seed, "telemetry_noise": m.run.telemetry_noise.model_copy(
        update={"velocity_mps": velocity.tolist(), "position_m": position.tolist()})})
    return m.model_copy(update={"run": run})


def flown(mission, steps=60):
    """Telemetry of vehicle 0 flying a held set-point: (sent NED position, sent NED velocity, DIST, the plant's
    true ENU position, velocity and disturbance), one row per 20 ms step."""
    gcs = GroundStation(Emulator(mission))
    gcs.offboard(0, thrust=0.3)
    gcs.read(0)
    rows = []
    for _ in range(steps):
        gcs.emulator.advance(0.02)
        msgs = gcs.read(0)
        (local,) = of_type(msgs, "LOCAL_POSITION_NED")
        (dist,) = of_type(msgs, "DEBUG_VECT")
        f = gcs.emulator.fleet
        rows.append(([local.x, local.y, local.z], [local.vx, local.vy, local.vz], [dist.x, dist.y, dist.z],
                     f.position[0].copy(), f.velocity[0].copy(), f.disturbance()[0].copy()))
    return [np.array(col) for col in zip(*rows)]


def ned(enu):
    return np.stack([enu[:, 1], enu[:, 0], -enu[:, 2]], axis=1)


def test_sent_velocity_and_position_carry_uniform_noise_within_the_bound():
    pos, vel, _, true_pos, true_vel, _ = flown(noisy())
    vel_err = vel - ned(true_vel)
    pos_err = pos - ned(true_pos)
    vel_bound, pos_bound = BOUND[[1, 0, 2]], POSITION_BOUND[[1, 0, 2]]  # NED order
    tol = 1e-5 * (1 + np.abs(vel).max())  # float32 on the wire
    assert np.all(np.abs(vel_err) <= vel_bound + tol)
    assert np.all(np.abs(pos_err) <= pos_bound + 1e-3)
    # uniform over the whole range, a new draw each message: it reaches most of the bound, and changes
    assert np.all(np.abs(vel_err).max(axis=0) > 0.7 * vel_bound)
    assert np.all(np.abs(pos_err).max(axis=0) > 0.7 * pos_bound)
    assert np.all(np.std(np.diff(vel_err, axis=0), axis=0) > 0.3 * vel_bound)


def test_the_plant_and_the_true_disturbance_are_untouched():
    """The same flight with and without noise: identical plant trajectory and DIST (the truth)."""
    quiet = flown(noisy(velocity=np.zeros(3), position=np.zeros(3)))
    loud = flown(noisy())
    for k in (2, 3, 4, 5):  # DIST, true position, velocity, disturbance
        np.testing.assert_array_equal(loud[k], quiet[k])
    assert not np.array_equal(loud[1], quiet[1])


def test_noise_is_deterministic_given_the_seed():
    a, b, c = flown(noisy(seed=3)), flown(noisy(seed=3)), flown(noisy(seed=4))
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.array_equal(a[1], c[1])


@pytest.mark.parametrize("key, value, match", [
    ("velocity_mps", [0.1, -0.1, 0.1], "greater than or equal to 0"),
    ("position_m", [0.1, 0.1], "at least 3"),
])
def test_bad_noise_bounds_are_rejected(tmp_path, key, value, match):
    import yaml

    from mission import MissionError, load_mission

    from .support import MISSIONS

    data = yaml.safe_load((MISSIONS / "cruise.yaml").read_text())
    data["run"]["telemetry_noise"] = {key: value}
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(MissionError, match=rf"run\.telemetry_noise\.{key}.*{match}"):
        load_mission(path)
