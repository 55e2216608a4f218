"""Tests of gcs.control.controller: composition of the acceleration law (43) and the command filter.

The controller is built from the paper mission.  The commanded acceleration
is recovered from the returned command with ``F + G u`` (model.acceleration
of the deallocated command in the returned wind axes) and compared with (43)
written out here.  The command filter ``tau ds_f/dt = s_c - s_f`` is
reproduced here with its exact zero-order-hold discretisation.
"""

from pathlib import Path

import numpy as np
import pytest

import gcs.flight.assemble
from gcs.control import model
from mission import load_mission

MISSION = Path(__file__).parents[3] / "mission" / "paper.yaml"
DELTA_BOUNDS = (-np.ones(3), np.ones(3))
LAMBDA_L = np.array([3.0, 3.0, 8.0])  # printed
LAMBDA_Z = np.array([5.0, 5.0, 7.0])  # printed
TAU = 0.05  # mission command_filter_s
DT = 0.02  # mission control period


@pytest.fixture(scope="module")
def mission():
    return load_mission(MISSION)


def make(mission, observer="ido"):
    return gcs.flight.assemble.controller(mission, gcs.flight.assemble.Configuration("cbf", observer))


def commanded_acceleration(ctl, out, velocity):
    """F + G u of the command that was sent, in the axes it was computed in.

    F = [0, 0, -g] - k |v| v (k = 0 in the paper mission).
    """
    u = model.deallocate(out.command, ctl.mass, ctl.g)
    speed = np.linalg.norm(velocity, axis=1, keepdims=True)
    drift = np.array([0.0, 0.0, -ctl.g]) - ctl.drag[:, None] * speed * velocity
    return model.acceleration(u, out.frame_chi, out.frame_gamma, ctl.g, drift)


def leader(t):
    """The paper's l_d = 0.1 t^2 on every axis, and its derivatives."""
    return np.full(3, 0.1 * t * t), np.full(3, 0.2 * t), np.full(3, 0.2)


class _Result:
    def __init__(self, velocity):
        self.velocity = velocity


class ScriptedSafety:
    """Stands in for the CBF filter and returns a scripted safe velocity s_c(t)."""

    def __init__(self, signal):
        self.signal = signal
        self.t = 0.0

    def filter(self, position, nominal, moving=None, velocity=None):
        return _Result(self.signal(self.t))


def fly_on_slots(ctl, mission, times, velocity_offset=0.0, safety=None):
    """Step the controller with every follower exactly on its slot, moving with the leader."""
    offsets = np.array([v.offset_m for v in mission.vehicles], float)
    n = len(offsets)
    ctl.reset(times[0], np.zeros((n, 3)) + leader(times[0])[1], DELTA_BOUNDS)
    outs = []
    for t in times:
        if safety is not None:
            safety.t = t
        pos, vel, _ = leader(t)
        outs.append(ctl.step(t, offsets + pos, np.tile(vel, (n, 1)) + velocity_offset))
    return outs


def zoh_filter(safe, dt, tau):
    """s_f of tau ds_f/dt = s_c - s_f with s_c held between ticks, started at s_c(0)."""
    out = [safe[0]]
    for k in range(1, len(safe)):
        out.append(safe[k - 1] + (out[-1] - safe[k - 1]) * np.exp(-dt / tau))
    return np.array(out)


def test_mission_gains(mission):
    """The controller carries the printed gains lambda_l, lambda_z and the mission's filter constant."""
    ctl = make(mission)
    np.testing.assert_array_equal(ctl.law.position_gain, np.tile(LAMBDA_L, (4, 1)))
    np.testing.assert_array_equal(ctl.velocity_gain, np.tile(LAMBDA_Z, (4, 1)))
    assert ctl.tau == TAU and ctl.uniform
    np.testing.assert_array_equal(ctl.drag, 0.0)  # the paper's model has no drag


@pytest.mark.parametrize("slot_feedback", [False, True])
def test_first_tick_composes_eq43(mission, slot_feedback):
    """At the first tick (s_f = s_c, so ds_f/dt = 0) F + G u = -lambda_z (v - s_f) - d_hat; the printed (43)
    (slot_feedback) adds the pull -(l - kappa - l_d) towards the slot, which bypasses the safety filter."""
    rng = np.random.default_rng(31)
    offsets = np.array([v.offset_m for v in mission.vehicles], float)
    ctl = make(mission)
    ctl.slot_feedback = slot_feedback
    for _ in range(10):
        t = float(rng.uniform(0.5, 5.0))
        pos_l, vel_l, _ = leader(t)
        slot_error = rng.normal(scale=0.5, size=(4, 3))
        velocity = vel_l + rng.normal(scale=2.0, size=(4, 3))
        ctl.reset(t, velocity, DELTA_BOUNDS)
        out = ctl.step(t, offsets + pos_l + slot_error, velocity)
        np.testing.assert_allclose(out.virtual_velocity, vel_l - LAMBDA_L * slot_error, atol=1e-12)
        np.testing.assert_array_equal(out.filtered_velocity, out.safe_velocity)
        # A symmetric delta(0) bound gives a zero midpoint at the start.
        np.testing.assert_allclose(out.disturbance_estimate, 0.0, atol=1e-12)
        expected = -LAMBDA_Z * (velocity - out.filtered_velocity) - out.disturbance_estimate
        if slot_feedback:
            expected = expected - slot_error
        np.testing.assert_allclose(commanded_acceleration(ctl, out, velocity), expected, atol=1e-9)
        np.testing.assert_allclose(out.requested_input,
                                   model.deallocate(out.command, ctl.mass, ctl.g), atol=1e-12)  # no limits


def test_command_filter_state_is_exact_zoh(mission):
    """s_f is the exact discretisation of tau ds_f/dt = s_c - s_f with s_c held over each period."""
    ctl = make(mission, "none")
    times = np.arange(0, 60) * DT
    outs = fly_on_slots(ctl, mission, times)
    safe = np.array([o.safe_velocity for o in outs])
    np.testing.assert_allclose(safe, np.array([np.tile(leader(t)[1], (4, 1)) for t in times]), atol=1e-5)
    np.testing.assert_allclose(np.array([o.filtered_velocity for o in outs]), zoh_filter(safe, DT, TAU),
                               atol=1e-12)


def test_perfect_tracking_feeds_forward_the_filtered_rate(mission):
    """On the slots, no obstacles, no disturbance: F + G u = ds_f/dt - lambda_z (v - s_f).

    ds_f/dt is the rate of s_f over the period the command is held, which for
    the paper's ramp s_c = 0.2 t converges to the leader's acceleration 0.2.
    """
    ctl = make(mission, "none")
    times = np.arange(0, 75) * DT
    outs = fly_on_slots(ctl, mission, times)
    assert all(o.safety.status == "solved" and o.safety.active.sum() == 0 for o in outs[1:])
    safe = np.array([o.safe_velocity for o in outs])
    filtered = zoh_filter(safe, DT, TAU)
    rate = (safe - filtered) * (1 - np.exp(-DT / TAU)) / DT  # = (s_f(t + dt) - s_f(t)) / dt
    for k, (t, out) in enumerate(zip(times, outs)):
        velocity = np.tile(leader(t)[1], (4, 1))
        expected = rate[k] - LAMBDA_Z * (velocity - filtered[k])
        np.testing.assert_allclose(commanded_acceleration(ctl, out, velocity), expected, atol=1e-4,
                                   err_msg=f"t = {t:.2f}")
    np.testing.assert_allclose(rate[-1], 0.2, rtol=1e-4)


def test_command_filter_rate_tracks_ramp(mission):
    """A ramp s_c = s0 + b t: after the transient the feed-forward ds_f/dt equals b at the mission rate."""
    ctl = make(mission, "none")
    slope = np.array([0.5, -1.0, 2.0])
    safety = ScriptedSafety(lambda t: np.tile(np.array([1.0, 2.0, 3.0]) + slope * t, (4, 1)))
    ctl.safety = safety
    times = np.arange(0, 60) * DT
    outs = fly_on_slots(ctl, mission, times, safety=safety)
    out, t = outs[-1], times[-1]
    velocity = np.tile(leader(t)[1], (4, 1))
    feed_forward = commanded_acceleration(ctl, out, velocity) + LAMBDA_Z * (velocity - out.filtered_velocity)
    np.testing.assert_allclose(feed_forward, np.tile(slope, (4, 1)), rtol=1e-3)


@pytest.mark.parametrize("rate", [1.0, 3.0])
def test_command_filter_rate_tracks_sine(mission, rate):
    """A sine s_c: the feed-forward follows d/dt of the first-order filter's response, s/(1 + tau s) s_c."""
    ctl = make(mission, "none")
    amp = np.array([1.0, 2.0, -1.5])
    safety = ScriptedSafety(lambda t: np.tile(amp * np.sin(rate * t), (4, 1)))
    ctl.safety = safety
    times = np.arange(0, int(6 / DT)) * DT
    outs = fly_on_slots(ctl, mission, times, safety=safety)
    tf = 1j * rate / (1 + 1j * rate * TAU)
    for t, out in zip(times, outs):
        if t < 3.0:
            continue
        velocity = np.tile(leader(t)[1], (4, 1))
        feed_forward = commanded_acceleration(ctl, out, velocity) + LAMBDA_Z * (velocity - out.filtered_velocity)
        expected = amp * np.abs(tf) * np.sin(rate * t + np.angle(tf))
        np.testing.assert_allclose(feed_forward / (np.abs(amp) * rate), np.tile(expected / (np.abs(amp) * rate),
                                                                                 (4, 1)), atol=2e-2)


def test_wind_axes_follow_the_motion(mission):
    """The command's axes are the direction of travel (the safe velocity's while below v_floor)."""
    ctl = make(mission, "none")
    times = np.arange(1, 20) * DT
    outs = fly_on_slots(ctl, mission, times)
    for out in outs:
        np.testing.assert_allclose(out.frame_chi, np.pi / 4, atol=1e-6)
        np.testing.assert_allclose(out.frame_gamma, np.arctan2(1.0, np.sqrt(2.0)), atol=1e-6)


def test_observer_choice_is_validated(mission):
    ctl = make(mission)
    with pytest.raises(ValueError, match="observer must be one of"):
        type(ctl)(ctl.law, LAMBDA_Z, ctl.safety, ctl.reference, ctl.mass, ctl.limits, observer="kalman")
    with pytest.raises(ValueError, match="observer 'ido' selected but not given"):
        type(ctl)(ctl.law, LAMBDA_Z, ctl.safety, ctl.reference, ctl.mass, ctl.limits, observer="ido")
    with pytest.raises(ValueError, match="needs the bound on the exosystem's initial state"):
        ctl.reset(0.0, np.zeros((4, 3)))


def _fly_with_late_set_points(mission, told: bool, seed=4, duration=6.0):
    """The paper's plant, with each command taking effect 5-24 ms after its sample (some after the next one).

    Returns the fraction of samples at which the IDO encloses the true disturbance.
    """
    from plant_sim.scenario import fleet_from_mission

    rng = np.random.default_rng(seed)
    fleet, ctl = fleet_from_mission(mission), make(mission)
    dt, substep = 1.0 / mission.run.control_rate_hz, mission.run.plant_substep_s
    bound = mission.disturbance.initial_state_bound
    at_rest = model.Allocation(fleet.thrust.copy(), fleet.lift.copy(), fleet.bank.copy())  # until the first arrives
    ctl.reset(0.0, fleet.velocity, (np.asarray(bound.lower), np.asarray(bound.upper)),
              heading=mission.leader.initial_heading(),
              held=(at_rest, (fleet.command_chi.copy(), fleet.command_gamma.copy())) if told else None)
    queue, inside = [], []
    for k in range(int(duration / dt)):
        t = k * dt
        out = ctl.step(t, fleet.position.copy(), fleet.velocity.copy())
        lo, hi = out.ido_bounds
        truth = fleet.disturbance()
        inside.append(np.all((lo <= truth + 1e-9) & (truth <= hi + 1e-9)))
        applied = model.Allocation(*(np.float32(x).astype(float) for x in
                                     (out.command.thrust, out.command.lift, out.command.bank)))
        delay = rng.uniform(0.005, 0.024)
        ctl.commit(applied, (delay - 0.001, delay + 0.001) if told else None)
        queue.append((t + delay, applied, out.frame_chi, out.frame_gamma))
        now = t
        while queue and queue[0][0] < t + dt:  # the plant flies each command from its arrival
            at, cmd, chi, gamma = queue.pop(0)
            fleet.advance(at - now, substep)
            fleet.set_command(cmd.thrust, cmd.lift, cmd.bank, chi=chi, gamma=gamma)
            now = at
        fleet.advance(t + dt - now, substep)
    return np.mean(inside)


def test_set_points_that_arrive_late_keep_the_ido_interval_when_the_delay_is_known(mission):
    """Protection pinned: the IDO's latency term (:class:`gcs.control.ido.LateInput`, ``_late_input``).

    Delays beyond the next sample chain two switches in one observer step; told, the IDO holds on every
    sample; not told (the input taken as applied at the sample), the same flight misses d (measured on 3 of
    300 samples)."""
    assert _fly_with_late_set_points(mission, told=True) == 1.0
    assert _fly_with_late_set_points(mission, told=False) < 1.0


def test_each_vehicle_has_its_own_robust_window(mission):
    """The robust filter keeps each vehicle safe from its own sample to the next command: its window is the
    period plus its state's age.  A stale vehicle (0.3 s, beyond stale_after_s, not lost) has the longer
    window; a vehicle the link reports lost, sampled 2 s ago, is sent no command and gets the period alone;
    to the others both are moving obstacles whose growth covers their age, so neither stretches anyone
    else's window (one fleet-wide window made the others' QP infeasible on most steps of a cut-vehicle
    flight)."""
    ctl = gcs.flight.assemble.controller(mission, gcs.flight.assemble.Configuration("robust", "ido"))
    windows = []
    inner = ctl.guard.filter

    at_sample = []

    def recording(*args, **kwargs):
        windows.append(np.broadcast_to(args[7], (len(args[0]),)).copy())
        at_sample.append(np.broadcast_to(kwargs["at_sample"], (len(args[0]),)).copy())
        return inner(*args, **kwargs)
    ctl.guard.filter = recording
    offsets = np.array([v.offset_m for v in mission.vehicles], float)
    n = len(offsets)
    ctl.reset(0.0, np.zeros((n, 3)) + leader(0.0)[1], DELTA_BOUNDS)
    times = DT * np.arange(1, 6)
    for t in times:
        pos, vel, _ = leader(t)
        sample = np.full(n, t)
        lost = np.zeros(n, bool)
        if t > times[1]:
            sample[0], lost[0] = t - 2.0, True  # vehicle 0 lost, its last state 2 s old
            sample[1] = t - 0.3                 # vehicle 1 0.3 s behind: untrusted, not lost
        ctl.step(t, offsets + pos, np.tile(vel, (n, 1)), sample_time=sample, lost=lost)
    assert len(windows) == len(times)
    expected = np.full(n, DT)
    expected[1] += 0.3
    for window, exact in zip(windows[2:], at_sample[2:]):
        np.testing.assert_allclose(window, expected, atol=1e-9)
        np.testing.assert_array_equal(exact, [False, False] + [True] * (n - 2))  # stale states are not
    assert at_sample[0].all()


def test_commit_says_how_far_the_applied_input_strays_from_the_command(mission):
    """ControlOutput.departure: the larger of the applied input's distances from the command at its start and
    at its ramp's end, |u| in g per vehicle; zero where the vehicle applies the command as it is."""
    ctl = make(mission)
    t = 1.0
    pos_l, vel_l, _ = leader(t)
    offsets = np.array([v.offset_m for v in mission.vehicles], float)
    ctl.reset(t, np.tile(vel_l, (4, 1)), DELTA_BOUNDS)
    out = ctl.step(t, offsets + pos_l, np.tile(vel_l, (4, 1)))
    asked = model.deallocate(out.command, ctl.mass, ctl.g)
    start = asked + np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, -0.2, 0.0], [0.0, 0.0, 0.05]])
    end = asked + np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.3], [0.0, 0.1, 0.0], [0.0, 0.0, 0.0]])
    applied = model.allocate(start, ctl.mass, ctl.g)
    applied = model.Allocation(applied.thrust, applied.lift, applied.bank, ramp_to=model.allocate(end, ctl.mass, ctl.g))
    ctl.commit(applied)
    np.testing.assert_allclose(out.departure, [0.0, 0.3, 0.2, 0.05], atol=1e-9)
