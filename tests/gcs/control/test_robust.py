"""The robust barrier filter on u (gcs.control.robust): each barrier holds at every instant of the hold, not
only at the samples, under the worst disturbance in the box; its answer is flyable as it is; culled rows hold
too; infeasible steps are reported with their cause.

The truth here is an independent integration of the point mass, dv/dt = F + G(v) u + d with u held, in small
RK4 steps, with the disturbance held at the corner of its box that pushes hardest into the barrier.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs.control import model
from gcs.control import robust as robust_module
from gcs.control.robust import RobustBarrierFilter, RobustConfig

G = model.GRAVITY


def make(centers, radii, limits, stall=0.0, config=None, n=None):
    n = len(limits) if n is None else n
    return RobustBarrierFilter(centers, radii, config or RobustConfig(position_gain=2.0, velocity_gain=4.0),
                               model.FleetLimits.of(limits), np.ones(n), np.full(n, stall), G, 1.0, 0.0,
                               [f"V{i}" for i in range(n)], [f"O{j}" for j in range(len(radii))])


def frame(velocity):
    _, chi, gamma = model.flight_path(velocity, 0.0, 0.0, 1.0)
    return chi, gamma, model.wind_axes(chi, gamma)


def fly(filt, position, velocity, nominal_of, d_true, box, period, steps, substeps=40):
    """Closed loop: the filter decides u at each sample, the truth integrates it held; the true positions and
    velocities at every substep, and the statuses."""
    p, v = np.array(position, float), np.array(velocity, float)
    path, speeds, statuses = [p.copy()], [np.linalg.norm(v, axis=1)], []
    h = period / substeps
    for _ in range(steps):
        chi, gamma, rot = frame(v)
        drift = model.drift(v, G)
        nominal = model.equivalent_input(nominal_of(p, v), chi, gamma, G, drift)
        res = filt.filter(p, v, nominal, rot, drift, box, np.zeros(len(p)), period)
        statuses.append(res.status)
        u = res.input

        def accel(vel, pos, chi=chi, gamma=gamma, u=u):
            _, c, g = model.flight_path(vel, chi, gamma, 1.0)
            return model.acceleration(u, c, g, G, model.drift(vel, G)) + d_true(pos)

        for _ in range(substeps):
            k1v = accel(v, p)
            k2v = accel(v + 0.5 * h * k1v, p)
            k3v = accel(v + 0.5 * h * k2v, p)
            k4v = accel(v + h * k3v, p)
            p = p + h * (v + h / 6 * (k1v + k2v + k3v))
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            path.append(p.copy())
            speeds.append(np.linalg.norm(v, axis=1))
    return np.array(path), np.array(speeds), statuses


OBSTACLE = np.array([[30.0, 0.8, 0.0]])
RADIUS = np.array([4.0])  # barrier at 5 m with the default 1 m margin
BOX = (np.full((1, 3), -2.0), np.full((1, 3), 2.0))


def into_obstacle(p, v):
    """A nominal that flies at the obstacle's centre at 10 m/s (a slot inside it), gravity compensated."""
    to = OBSTACLE[0] - p
    want = 10.0 * to / np.linalg.norm(to, axis=1, keepdims=True)
    return 2.0 * (want - v)


def pushing_in(p):
    """The disturbance at the corner of its box that pushes towards the obstacle."""
    return 2.0 * np.sign(OBSTACLE[0] - p)


def clearance(path):
    return (np.linalg.norm(path[:, 0] - OBSTACLE[0], axis=1) - RADIUS[0] - 1.0).min()


@pytest.mark.parametrize("rate_hz", [10, 50])
def test_obstacle_barrier_holds_between_samples(rate_hz):
    """Robust to the disturbance and to sampling: a vehicle driven at an obstacle, with the disturbance at the
    edge of its box pushing it in, never enters the barrier (radius + margin) at any substep."""
    filt = make(OBSTACLE, RADIUS, [model.InputLimits()])
    path, _, statuses = fly(filt, [[0.0, 0.0, 0.0]], [[10.0, 0.0, 0.0]], into_obstacle, pushing_in, BOX,
                            1.0 / rate_hz, steps=8 * rate_hz)
    assert "fallback" not in statuses
    assert clearance(path) >= 0.0  # without the filter the same flight goes through (the test below)


def test_without_the_filter_the_vehicle_enters(monkeypatch):
    """Negative control: the same flight with the filter passing the nominal through flies into the obstacle."""
    monkeypatch.setattr(RobustBarrierFilter, "filter", lambda self, p, v, nominal, *a, **k: robust_module.RobustResult(
        np.asarray(nominal), "solved", 0))
    filt = make(OBSTACLE, RADIUS, [model.InputLimits()])
    path, _, _ = fly(filt, [[0.0, 0.0, 0.0]], [[10.0, 0.0, 0.0]], into_obstacle, pushing_in, BOX, 0.1, steps=80)
    assert clearance(path) < -RADIUS[0]  # through the barrier and the obstacle itself


def test_pair_barrier_holds_head_on(monkeypatch):
    """Two vehicles flown at each other: the pair barrier (minimum separation + margin) holds at every substep."""
    filt = make(np.zeros((0, 3)), np.zeros(0), [model.InputLimits()] * 2)

    def at_each_other(p, v):
        target = p[::-1]
        want = 8.0 * (target - p) / np.linalg.norm(target - p, axis=1, keepdims=True)
        return 2.0 * (want - v)

    def squeeze(p):
        return 2.0 * np.sign(p[::-1] - p)

    box = (np.full((2, 3), -2.0), np.full((2, 3), 2.0))
    path, _, statuses = fly(filt, [[0.0, 0.0, 0.0], [40.0, 0.3, 0.0]], [[8.0, 0, 0], [-8.0, 0, 0]], at_each_other,
                            squeeze, box, 0.05, steps=120)
    gap = np.linalg.norm(path[:, 0] - path[:, 1], axis=1) - (2.0 + 1.0)
    assert "fallback" not in statuses and gap.min() >= 0.0
    monkeypatch.setattr(RobustBarrierFilter, "filter", lambda self, p, v, nominal, *a, **k: robust_module.RobustResult(
        np.asarray(nominal), "solved", 0))
    nominal_only = fly(filt, [[0.0, 0.0, 0.0], [40.0, 0.3, 0.0]], [[8.0, 0, 0], [-8.0, 0, 0]], at_each_other, squeeze,
                       box, 0.05, steps=60)[0]
    assert (np.linalg.norm(nominal_only[:, 0] - nominal_only[:, 1], axis=1) - 3.0).min() < 0  # negative control


def test_answer_is_flyable_and_speed_barrier_holds():
    """A limited aircraft with drag whose nominal asks it to brake in level flight: the filter's answer is flyable
    as it is (the projection onto the limits leaves it alone) and the speed never drops below stall + margin,
    with the disturbance at its bound against the motion."""
    lim = model.InputLimits(thrust_max_n=0.7 * G, reverse_thrust=False, bank_max_rad=np.radians(45),
                            load_factor_min=-1.0, load_factor_max=3.0, stall_speed_mps=11.0)
    drag = 0.0038
    filt = RobustBarrierFilter(np.zeros((0, 3)), np.zeros(0), RobustConfig(), model.FleetLimits.of([lim]),
                               np.ones(1), np.full(1, 11.0), G, 1.0, drag, ["V0"], [])
    p, v = np.array([[0.0, 0.0, 0.0]]), np.array([[16.0, 0.0, 0.0]])
    box = (np.full((1, 3), -0.5), np.full((1, 3), 0.5))
    speeds, moved = [], 0
    for _ in range(500):
        chi, gamma, rot = frame(v)
        drift = model.drift(v, G, drag)
        nominal = np.array([[-1.0, 0.0, 1.0]])  # brake (no reverse thrust): drag would bleed the speed away
        res = filt.filter(p, v, nominal, rot, drift, box, np.zeros(1), 0.02)
        u = res.input
        assert res.status in ("solved", "widened")
        np.testing.assert_allclose(model.project_input(u, np.ones(1), [lim], G), u, atol=1e-6)
        moved += u[0, 0] > 1e-3
        for _ in range(10):
            a = model.acceleration(u, chi, gamma, G, model.drift(v, G, drag)) - 0.5 * v / np.linalg.norm(v)
            v = v + 0.002 * a
            p = p + 0.002 * v
            speeds.append(np.linalg.norm(v))
    assert min(speeds) >= 11.0 + 1.0
    assert min(speeds) < 12.5 and moved  # the barrier acted: thrust against the nominal's brake


def test_culled_rows_hold():
    """No culled row is violated by the QP's answer: every barrier of every pair and obstacle, whether or not it
    was in the QP, holds over the window (its rows, or its culling certificate)."""
    rng = np.random.default_rng(7)
    total = culled = 0
    for _ in range(20):
        n, m = 12, 6
        centers = rng.uniform(-60, 60, size=(m, 3))
        radii = rng.uniform(2, 8, size=m)
        filt = make(centers, radii, [model.InputLimits()] * n)
        position = rng.uniform(-70, 70, size=(n, 3))
        clear = (np.linalg.norm(position[:, None] - centers[None], axis=2) > radii + 1.5).all(axis=1)
        position = position[clear][:8]
        n = len(position)
        filt = make(centers, radii, [model.InputLimits()] * n)
        velocity = rng.normal(scale=6.0, size=(n, 3))
        chi, gamma, rot = frame(velocity)
        drift = model.drift(velocity, G)
        nominal = rng.normal(scale=1.0, size=(n, 3)) + [0, 0, 1]
        box = (np.full((n, 3), -1.0), np.full((n, 3), 1.0))
        res = filt.filter(position, velocity, nominal, rot, drift, box, np.zeros(n), 0.02)
        if res.status not in ("solved", "widened"):
            continue
        margins = filt.verify(position, velocity, res.input, rot, drift, box, 0.02)
        assert margins.min() >= -1e-5
        total += n * m + n * (n - 1) // 2
        culled += n * m + n * (n - 1) // 2 - (res.rows - 0) // 2
    assert culled > total // 2  # most rows were culled, so the check is about culled rows


def test_infeasible_steps_are_reported_with_their_cause():
    """A fixed-wing flying straight at an obstacle it cannot turn away from in time: the QP is infeasible, the
    step is relaxed, and the cause names the vehicle and the obstacle."""
    lim = model.InputLimits(thrust_max_n=0.7 * G, reverse_thrust=False, bank_max_rad=np.radians(30),
                            load_factor_min=0.0, load_factor_max=1.5, stall_speed_mps=11.0)
    filt = make(np.array([[12.0, 0.0, 0.0]]), np.array([4.0]), [lim], stall=11.0)
    v = np.array([[18.0, 0.0, 0.0]])
    chi, gamma, rot = frame(v)
    drift = model.drift(v, G)
    res = filt.filter(np.zeros((1, 3)), v, np.array([[0.5, 0.0, 1.0]]), rot, drift,
                      (np.zeros((1, 3)), np.zeros((1, 3))), np.zeros(1), 0.02)
    assert res.status == "relaxed" and res.causes == ["obstacle V0-O0"] and res.max_slack > 0


def test_far_from_everything_the_nominal_passes_unchanged():
    """Where no barrier is near, the filter returns the nominal input itself (flyable)."""
    rng = np.random.default_rng(3)
    filt = make(np.array([[500.0, 500.0, 0.0]]), np.array([5.0]), [model.InputLimits()] * 3)
    position = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0], [0.0, 30.0, 0.0]])
    velocity = np.array([[5.0, 1.0, 0.0]] * 3)
    chi, gamma, rot = frame(velocity)
    nominal = rng.normal(scale=0.5, size=(3, 3)) + [0, 0, 1]
    res = filt.filter(position, velocity, nominal, rot, model.drift(velocity, G),
                      (np.full((3, 3), -1.0), np.full((3, 3), 1.0)), np.zeros(3), 0.02)
    assert res.status == "solved" and res.rows == 0
    np.testing.assert_allclose(res.input, nominal, atol=1e-5)


@pytest.mark.parametrize("apart_m, at_sample, status", [(100.0, True, "solved"), (3.2, True, "widened"),
                                                        (3.2, False, "relaxed")])
def test_a_nominal_beyond_the_ideal_bound_is_filtered_not_dropped(apart_m, at_sample, status):
    """An idealised vehicle at rest whose nominal asks for more than ``ideal_input_bound_g`` (a start far from
    its slot): the filter's boxes are centred on the nearest input within the bound, so the step is solved, or
    kept on the window rows where a pair is near its barrier, never a fallback with no barrier claim; the
    answer keeps the bound.  Where the command may take effect later than the state given, the vehicle may be
    past v_floor by then and its axes those of its velocity: the bound on that jump leaves the pair no input,
    and the step is relaxed and says so."""
    filt = make(np.zeros((0, 3)), np.zeros(0), [model.InputLimits()] * 2)
    position = np.array([[0.0, 0.0, 0.0], [apart_m, 0.0, 0.0]])
    velocity = np.zeros((2, 3))
    chi, gamma, rot = frame(velocity)
    nominal = np.array([[16.3, 0.0, 2.3], [-11.3, 0.0, 2.3]])  # towards each other
    res = filt.filter(position, velocity, nominal, rot, model.drift(velocity, G),
                      (np.full((2, 3), -1.0), np.full((2, 3), 1.0)), np.full(2, 5.2), 0.02, at_sample=at_sample)
    assert res.status == status, (res.status, res.causes)
    assert np.abs(res.input).max() <= RobustConfig().ideal_input_bound_g + 1e-6


def test_box_growth_is_ordered():
    """The input box opens in widening steps, and the last step is the vehicle's whole input set."""
    growth = robust_module.BOX_GROWTH
    assert np.all(np.diff(growth[np.isfinite(growth)]) > 0) and np.isinf(growth[-1])



def speed_invariant_over_holds(untightened=False, cases=60, rate_hz=10.0, substeps=40):
    """Random banked, climbing and diving states of a limited aircraft near its speed floor (V_min 12), each
    with a nominal that brakes, and a constant true disturbance at a corner of its box: the filter decides u,
    the truth flies it held for the period.  Returns the smallest ``psi_v = h_v' + a_v h_v`` (h_v = V^2 -
    V_min^2) over every instant of every hold, with the true acceleration, over the feasible steps."""
    rng = np.random.default_rng(3)
    lim = model.InputLimits(thrust_max_n=0.7 * G, reverse_thrust=False, bank_max_rad=np.radians(45),
                            load_factor_min=0.0, load_factor_max=3.0, stall_speed_mps=11.0)
    drag, config = 0.0038, RobustConfig()
    filt = RobustBarrierFilter(np.zeros((0, 3)), np.zeros(0), config, model.FleetLimits.of([lim]), np.ones(1),
                               np.full(1, 11.0), G, 1.0, drag, ["V0"], [])
    if untightened:  # the rows at the samples only: no bound on how far V' moves within the hold
        original = filt._speed_rows
        filt._speed_rows = lambda velocity, drift, box, a_bound, d_abs, rate_bound, jump, horizon: original(
            velocity, drift, box, 0.0 * a_bound, 0.0 * d_abs, 0.0 * rate_bound, 0.0 * jump, horizon)
    period, worst, solved = 1.0 / rate_hz, np.inf, 0
    h = period / substeps
    for _ in range(cases):
        speed, gamma, heading = rng.uniform(12.3, 14.0), rng.uniform(-0.3, 0.3), rng.uniform(-np.pi, np.pi)
        v = speed * np.array([[np.cos(gamma) * np.cos(heading), np.cos(gamma) * np.sin(heading), np.sin(gamma)]])
        d = rng.choice([-1.5, 1.5], size=3)
        box = (np.full((1, 3), -1.5), np.full((1, 3), 1.5))
        chi, gam, rot = frame(v)
        drift = model.drift(v, G, drag)
        nominal = np.array([[-1.0, rng.uniform(-1.5, 1.5), rng.uniform(0.5, 2.5)]])
        res = filt.filter(np.zeros((1, 3)), v, nominal, rot, drift, box, np.zeros(1), period)
        if res.status not in ("solved", "widened"):
            continue
        solved += 1
        u = res.input

        def accel(vel, chi=chi, gam=gam, u=u, d=d):
            _, c, g = model.flight_path(vel, chi, gam, 1.0)
            return model.acceleration(u, c, g, G, model.drift(vel, G, drag)) + d

        for _ in range(substeps + 1):
            a = accel(v)
            worst = min(worst, float(2 * v[0] @ a[0] + config.speed_gain * (v[0] @ v[0] - 12.0**2)))
            k1 = a
            k2 = accel(v + 0.5 * h * k1)
            k3 = accel(v + 0.5 * h * k2)
            k4 = accel(v + h * k3)
            v = v + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert solved >= cases // 2
    return worst


def test_speed_barrier_invariant_holds_over_each_hold():
    """The speed rows keep ``h_v' + a_v h_v >= 0`` at every instant a 10 Hz command is held, not only at the
    sample: their tightening bounds how far V' moves within the hold (the drag, the flight-path angle's turn
    and the disturbance's direction; the lift turns the velocity, never its length)."""
    assert speed_invariant_over_holds() >= -1e-6


def test_speed_rows_without_their_tightening_break_the_invariant():
    """Negative control: the same holds with the speed rows kept at the samples only leave the invariant."""
    assert speed_invariant_over_holds(untightened=True) < -1.0


def test_a_nominal_just_below_zero_lift_gets_the_sector_of_its_flyable_input():
    """An aircraft that may push over (load factor down to -1) whose nominal asks for a hard turn with a lift a
    hair below zero: its nearest flyable input is at the upper sector's bank limit, and the QP's input rows are
    that sector's, so the first try solves it there.  Rows of the lower sector (the nominal's own sign) have no
    point in the box around that input: alone, the filter then answered from a wider box, pushed over, far from
    the nominal; in a fleet with barrier rows every try failed, the relaxed one too, and it fell back to an input
    with no barrier claim."""
    lim = model.InputLimits(thrust_max_n=0.7 * G, reverse_thrust=False, bank_max_rad=np.radians(45),
                            load_factor_min=-1.0, load_factor_max=3.0, stall_speed_mps=11.0)
    filt = RobustBarrierFilter(np.zeros((0, 3)), np.zeros(0), RobustConfig(), model.FleetLimits.of([lim]),
                               np.ones(1), np.full(1, 11.0), G, 1.0, 0.0038, ["V0"], [])
    p, v = np.zeros((1, 3)), np.array([[20.0, 0.0, 0.0]])
    chi, gamma, rot = frame(v)
    nominal = np.array([[3.90, 4.74, -0.0074]])
    res = filt.filter(p, v, nominal, rot, model.drift(v, G, 0.0038), (np.full((1, 3), -0.5), np.full((1, 3), 0.5)),
                      np.zeros(1), 0.02)
    assert res.status == "solved", (res.status, res.causes)
    np.testing.assert_allclose(model.project_input(res.input, np.ones(1), [lim], G), res.input, atol=1e-6)
    flyable = model.project_input(nominal, np.ones(1), [lim], G)
    assert res.input[0, 2] > 0 and np.abs(res.input - flyable).max() <= RobustConfig().nominal_box_g + 1e-9


def _reach(start, half, apart=(True, False, False)):
    """A reach of ``start +- half`` per axis, its rows the box itself."""
    start = np.atleast_2d(np.asarray(start, float))
    n = len(start)
    return model.Reach(start - half, start + half, np.broadcast_to(np.eye(3), (n, 3, 3)).copy(), start - half,
                       start + half, np.broadcast_to(np.asarray(apart, bool), (n, 3)).copy())


def _at_obstacle(gap):
    """One vehicle at 10 m/s along x, ``gap`` m short of the barrier of OBSTACLE (radius + margin, on its axis)."""
    centre = np.array([[30.0, 0.0, 0.0]])
    position = centre - [[RADIUS[0] + 1.0 + gap, 0.0, 0.0]]
    velocity = np.array([[10.0, 0.0, 0.0]])
    _, _, rot = frame(velocity)
    return centre, position, velocity, rot, model.drift(velocity, G)


def test_with_the_lag_the_answer_stays_within_the_reach():
    """(R9): far from the obstacle the nominal passes as it is; a nominal beyond the reach is brought into it."""
    filt = make(np.zeros((0, 3)), np.zeros(0), [model.InputLimits()])
    _, position, velocity, rot, drift = _at_obstacle(50.0)
    start = np.array([[0.0, 0.0, 1.0]])
    lag = (_reach(start, 0.2), start)
    near = filt.filter(position, velocity, start + 0.1, rot, drift, BOX, np.zeros(1), 0.02, lag=lag)
    np.testing.assert_allclose(near.input, start + 0.1, atol=1e-6)
    far = filt.filter(position, velocity, start + [[3.0, -2.0, 1.0]], rot, drift, BOX, np.zeros(1), 0.02, lag=lag)
    assert far.status == "solved" and np.all(np.abs(far.input - start) <= 0.2 + 1e-6), far.input
    np.testing.assert_allclose(far.lag_start, start)


def test_with_the_lag_a_ramp_that_starts_past_a_barrier_is_reported():
    """(R8): the rows at the window's start do not depend on the answer.  6 m short of the barrier at 10 m/s, a
    filter that takes its answer as applied brakes at 8 g and keeps it; one whose autopilot starts the window at
    3 g of thrust towards the obstacle, reaching 0.5 g per period, has the step reported with the cause 'lag'."""
    centre, position, velocity, rot, drift = _at_obstacle(6.0)
    braking, pushing = np.array([[-8.0, 0.0, 1.0]]), np.array([[3.0, 0.0, 1.0]])
    held = make(centre, RADIUS, [model.InputLimits()]).filter(position, velocity, braking, rot, drift, BOX,
                                                           np.zeros(1), 0.02)
    assert held.status == "solved" and held.causes == []
    lagged = make(centre, RADIUS, [model.InputLimits()]).filter(position, velocity, braking, rot, drift, BOX,
                                                             np.zeros(1), 0.02, lag=(_reach(pushing, 0.5), pushing))
    assert lagged.status == "relaxed" and "lag obstacle V0-O0" in lagged.causes, (lagged.status, lagged.causes)
    assert np.all(np.abs(lagged.input - pushing) <= 0.5 + 1e-6)  # no further than the autopilot reaches


def test_the_lag_tightens_the_rows():
    """(R8) asks more of the answer than the held rows: the mix and the thrust axis's own pace.  The same step
    with a reach of growing size leaves a smaller margin at the nominal, and none at a wide enough reach."""
    centre, position, velocity, rot, drift = _at_obstacle(6.0)
    nominal = np.array([[0.0, 0.0, 1.0]])
    margins = []
    for half in (0.0, 0.1, 0.3):
        filt = make(centre, RADIUS, [model.InputLimits()])
        res = filt.filter(position, velocity, nominal, rot, drift, BOX, np.zeros(1), 0.02,
                          lag=(_reach(nominal, half), nominal))
        margins.append(res.barrier_margin[0])
    assert margins[0] > margins[1] > margins[2], margins
