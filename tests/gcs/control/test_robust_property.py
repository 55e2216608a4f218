"""A property of the robust barrier filter over random scenes (hypothesis): random obstacle fields, start
points, goals, input limits and disturbance phases.

Wherever the QP was feasible the barriers hold: until the first step the filter reports as relaxed (or as a
fallback), no vehicle is inside an obstacle's barrier sphere (radius + margin) or closer to another than the
minimum separation + margin, at any substep of the true flight.  A step that is not feasible is reported by its
status and names what gave.

The truth is an independent RK4 integration of dv/dt = F + G(v) u + d(t) with u held over each period, and a
disturbance d(t) = A sin(w t + phi) per axis inside the box [-A, A] the filter is given, with |d'| <= A w.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.control import model
from gcs.control.robust import RobustBarrierFilter, RobustConfig

G = model.GRAVITY
MARGIN, SEPARATION = 1.0, 2.0
FEASIBLE = ("solved", "widened")
FIXED_WING = model.InputLimits(thrust_max_n=0.7 * G, reverse_thrust=False, bank_max_rad=np.radians(45),
                               load_factor_min=-1.0, load_factor_max=3.0, stall_speed_mps=11.0)


def frame(velocity):
    _, chi, gamma = model.flight_path(velocity, 0.0, 0.0, 1.0)
    return chi, gamma, model.wind_axes(chi, gamma)


def scene(seed, n, m, fixed_wing):
    """Vehicles that swap sides (their straight paths cross) through obstacles placed on those paths, a little
    off their lines; starts and goals outside every barrier."""
    rng = np.random.default_rng(seed)
    lateral = np.linspace(-12.0, 12.0, n) + rng.uniform(-2.0, 2.0, n) if n > 1 else rng.uniform(-5, 5, 1)
    starts = np.column_stack([rng.uniform(-3, 3, n), lateral, rng.uniform(-2, 2, n)])
    goals = np.column_stack([rng.uniform(100, 106, n), -lateral, rng.uniform(-2, 2, n)])
    radii = rng.uniform(3.0, 8.0, m)
    on = rng.integers(0, n, m)  # the path each obstacle sits on
    along = rng.uniform(0.25, 0.75, m)[:, None]
    centers = starts[on] + along * (goals[on] - starts[on]) + rng.uniform(-0.5, 0.5, (m, 3)) * radii[:, None]
    speed = 16.0 if fixed_wing else rng.uniform(8.0, 12.0)
    return centers, radii, starts, goals, speed


def clearances(p, centers, radii):
    """The smallest distance outside a barrier sphere, and outside a pair's separation sphere (inf alone)."""
    obstacle = (np.linalg.norm(p[:, None] - centers[None], axis=2) - radii - MARGIN).min() if len(centers) else np.inf
    if len(p) < 2:
        return obstacle, np.inf
    i, j = np.triu_indices(len(p), 1)
    return obstacle, (np.linalg.norm(p[i] - p[j], axis=1) - SEPARATION - MARGIN).min()


def fly(seed, n, m, fixed_wing, amplitude, omega, phase, rate_hz, substeps=20):
    """Until the goals are reached, or the first step that is not feasible."""
    centers, radii, p, goals, speed = scene(seed, n, m, fixed_wing)
    seconds = 100.0 / speed
    n = len(p)
    limits = [FIXED_WING if fixed_wing else model.InputLimits()] * n
    stall = 11.0 if fixed_wing else 0.0
    filt = RobustBarrierFilter(centers, radii, RobustConfig(margin_m=MARGIN, min_separation_m=SEPARATION),
                               model.FleetLimits.of(limits), np.ones(n), np.full(n, stall), G, 1.0, 0.0,
                               [f"V{i}" for i in range(n)], [f"O{j}" for j in range(len(radii))])
    direction = (goals - p) / np.linalg.norm(goals - p, axis=1, keepdims=True)
    v = speed * direction
    box = (np.full((n, 3), -amplitude), np.full((n, 3), amplitude))
    rate = np.full(n, amplitude * omega * np.sqrt(3.0))
    period, t = 1.0 / rate_hz, 0.0
    h = period / substeps
    statuses, causes, worst = [], [], (np.inf, np.inf)
    for _ in range(int(seconds * rate_hz)):
        chi, gamma, rot = frame(v)
        drift = model.drift(v, G)
        to = goals - p
        want = speed * to / np.linalg.norm(to, axis=1, keepdims=True)
        nominal = model.equivalent_input(1.5 * (want - v), chi, gamma, G, drift)
        res = filt.filter(p, v, nominal, rot, drift, box, rate, period)
        statuses.append(res.status)
        if res.status not in FEASIBLE:
            causes.append(res.causes)
            break  # the barrier's claim ends at the first step that was not feasible
        u = res.input

        def accel(vel, time, u=u, chi=chi, gamma=gamma):
            _, c, g = model.flight_path(vel, chi, gamma, 1.0)
            return model.acceleration(u, c, g, G, model.drift(vel, G)) + amplitude * np.sin(omega * time + phase)

        for _ in range(substeps):
            k1 = accel(v, t)
            k2 = accel(v + 0.5 * h * k1, t + 0.5 * h)
            k3 = accel(v + 0.5 * h * k2, t + 0.5 * h)
            k4 = accel(v + h * k3, t + h)
            p = p + h * (v + h / 6 * (k1 + k2 + k3))
            v = v + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
            worst = tuple(min(a, b) for a, b in zip(worst, clearances(p, centers, radii)))
    return statuses, causes, worst


@settings(max_examples=20, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 3), m=st.integers(1, 5), fixed_wing=st.booleans(),
       amplitude=st.floats(0.0, 1.5), omega=st.floats(0.2, 3.0), phase=st.floats(0.0, 2 * np.pi),
       rate_hz=st.sampled_from([10, 20, 50]))
def test_barriers_hold_wherever_the_qp_was_feasible(seed, n, m, fixed_wing, amplitude, omega, phase, rate_hz):
    statuses, causes, (obstacle, pair) = fly(seed, n, m, fixed_wing, amplitude, omega, phase, rate_hz)
    assert obstacle >= -1e-6 and pair >= -1e-6, (statuses[-3:], obstacle, pair)
    for named in causes:  # an infeasible step says what gave
        assert named and all(c.split()[0] in ("obstacle", "pair", "speed", "solver", "non-finite") for c in named)


def test_without_the_filter_the_scenes_cross(monkeypatch):
    """Negative control: the scenes are ones where the barriers must act; with the nominal passed through, the
    vehicles fly into the obstacles on their paths and into each other where the paths cross."""
    from gcs.control import robust

    monkeypatch.setattr(RobustBarrierFilter, "filter", lambda self, p, v, nominal, *a, **k: robust.RobustResult(
        np.asarray(nominal), "solved", 0))
    for seed, fixed_wing in ((0, False), (1, True), (2, False)):
        _, _, (obstacle, pair) = fly(seed, 3, 4, fixed_wing, 1.0, 1.0, 0.5, 20)
        assert obstacle < -1.0 and pair < 0.0
