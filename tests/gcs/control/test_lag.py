"""The autopilot lag the ground station knows (gcs.control.lag), and the model-error bound the IDO and the robust
filter add for what its prediction leaves (observer.ido.model_error_mps2)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.control.ido import design_ido
from gcs.control.lag import AttitudeLag, LagModel
from gcs.flight import assemble
from mission import load_mission
from tests.gcs.control.test_ido import Q_VALID, W_STAR, A, B, C, observer_of, run_observer, simulate

PERIOD = 0.02
MISSIONS = Path(__file__).resolve().parents[3] / "mission"


def lag(n=2, tau=0.4, rate=1.0):
    one = np.ones(n)
    aircraft = {"roll_time_constant_s": tau * one, "pitch_time_constant_s": tau * one,
                "motor_time_constant_s": 0.1 * one, "roll_rate_max_radps": rate * one,
                "pitch_rate_max_up_radps": rate * one, "pitch_rate_max_down_radps": rate * one,
                "roll_limit_rad": 0.8 * one, "pitch_limit_max_rad": 0.5 * one, "pitch_limit_min_rad": -0.5 * one}
    out = AttitudeLag(LagModel.of(aircraft), PERIOD)
    out.reset(np.zeros((n, 3)))
    return out


def test_the_lead_reaches_a_small_change_in_one_period():
    """Within the rate limits the lead set-point brings the first-order response exactly to the wanted value."""
    g = lag()
    wanted = np.array([[0.01, -0.005, 0.05], [0.0, 0.01, 0.0]])
    s = g.lead(wanted)
    np.testing.assert_allclose(s[0, 0], 0.01 / (1 - math.exp(-PERIOD / 0.4)))
    np.testing.assert_allclose(g.advance(s), wanted, atol=1e-15)


def test_the_lead_stays_within_the_rate_band_and_the_limits():
    """A large change: the set-point is x0 + r_max tau (the rate limit never acts), and never beyond the limits."""
    g = lag(rate=1.0)
    s = g.lead(np.array([[0.5, -0.5, 1.0], [-2.0, 2.0, -1.0]]))
    np.testing.assert_allclose(s[0, :2], [0.4, -0.4])
    np.testing.assert_allclose(s[1, :2], [-0.4, 0.4])
    np.testing.assert_allclose(s[:, 2], [1.0, 0.0])  # the throttle within [0, 1]
    g.reset(np.array([[0.7, 0.3, 0.5], [0.0, 0.0, 0.5]]))
    assert g.lead(np.array([[0.9, 0.4, 0.5], [0.0, 0.0, 0.5]]))[0, 0] == pytest.approx(0.8)  # FW_R_LIM


def test_the_mean_and_the_residual_bound_the_response_over_the_period():
    g = lag()
    g.reset(np.array([[0.0, 0.1, 0.2], [0.3, -0.1, 0.9]]))
    s = g.lead(np.array([[0.01, 0.11, 0.3], [0.29, -0.12, 0.8]]))
    r = np.linspace(0.0, PERIOD, 401)[:, None, None]
    tau = g.model.time_constant_s
    path = s + (g.state - s) * np.exp(-r / tau)
    np.testing.assert_allclose(g.mean(s), np.trapezoid(path, dx=PERIOD / 400, axis=0) / PERIOD, rtol=1e-6, atol=1e-12)
    assert np.all(np.abs(path - g.mean(s)) <= g.residual_bound(s) + 1e-15)


def test_the_reach_is_where_every_lead_can_end_the_period():
    """(P6): the ends of the reach are the period's ends under the extreme leads, and any lead ends within it,
    from inside the limits and from a state at them."""
    rng = np.random.default_rng(3)
    g = lag(n=3)
    for x0 in (np.array([[0.1, -0.2, 0.4], [0.79, 0.49, 0.0], [-0.3, -0.5, 1.0]]),
               rng.uniform([-0.8, -0.5, 0.0], [0.8, 0.5, 1.0], (3, 3))):
        g.reset(x0)
        lower, upper = g.reach()
        ends = []
        for wanted in [np.full((3, 3), -9.0), np.full((3, 3), 9.0), *rng.uniform(-2, 2, (200, 3, 3))]:
            g.reset(x0)
            ends.append(g.advance(g.lead(wanted)).copy())
        ends = np.array(ends)
        np.testing.assert_allclose(ends[0], lower, atol=1e-15)
        np.testing.assert_allclose(ends[1], upper, atol=1e-15)
        assert np.all(ends >= lower - 1e-15) and np.all(ends <= upper + 1e-15)
        assert np.all(lower <= x0 + 1e-15) and np.all(x0 <= upper + 1e-15)


@pytest.fixture(scope="module")
def design():
    return design_ido(A, B, C, Q_VALID, [W_STAR])


def test_the_stated_model_error_keeps_the_interval(design):
    """The plant's acceleration is the known one plus an unmodelled 0.3 m/s^2 on each axis, under bang-bang w (the
    disturbance at its interval's edges): with the stated model error 0.35 the interval holds every sample; told
    nothing, it misses."""
    delta, v, a = simulate(range(4), duration=4.0, bang_bang=True)
    error = 0.3 * np.array([1.0, -1.0, 1.0])
    v = v + error * (np.arange(len(v)) * 1e-3)[:, None, None]  # v' = a + d + error
    told = observer_of(design)
    told.model_error = np.full(3, 0.35)
    out = run_observer(told, delta, v, a, 20)
    assert np.all((out["lo"] <= out["d"]) & (out["d"] <= out["hi"]))
    out = run_observer(observer_of(design), delta, v, a, 20)
    assert not np.all((out["lo"] <= out["d"]) & (out["d"] <= out["hi"]))


def test_the_lossy_link_update_widens_by_the_model_error_too(design):
    """update_hull (the lossy link's step) widens the interval by Phi |W^-1 Q| e as update does."""
    plain, told = observer_of(design), observer_of(design)
    told.model_error = np.array([0.1, 0.2, 0.3])
    for obs in (plain, told):
        obs.reset(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
    lo, hi = np.zeros((1, plain.psi_hi.shape[1])), np.zeros((1, plain.psi_hi.shape[1]))
    for obs in (plain, told):
        obs.update_hull(np.array([0]), np.array([0.05]), lo, hi)
    _, phi, *_ = next(iter(plain._step.groups(np.array([0.05]))))[1]
    extra = (told._abs_ta @ told.model_error) @ phi.T
    np.testing.assert_allclose(told.psi_hi - plain.psi_hi, extra[None], atol=1e-12)
    np.testing.assert_allclose(plain.psi_lo - told.psi_lo, extra[None], atol=1e-12)
    assert np.all(extra > 0)


def test_the_robust_filter_counts_the_model_error_as_disturbance():
    """A stated model error e: the robust rows' disturbance box is the IDO's interval widened by e on each axis, and
    the rate bound grows by 4 |e| / T; with e = 0 both are the IDO's own."""
    m = load_mission(MISSIONS / "cruise.yaml")
    e = np.array([0.05, 0.02, 0.1])
    boxes = []
    for error in (np.zeros(3), e):
        ctl = assemble.controller(m, assemble.Configuration("robust", "ido"))
        ctl.ido.model_error = error
        velocity = np.array([v.velocity_mps for v in m.vehicles], dtype=float)
        ctl.reset(0.0, velocity, (np.asarray(m.disturbance.initial_state_bound.lower),
                                  np.asarray(m.disturbance.initial_state_bound.upper)))
        bounds = ctl.ido.disturbance_bounds(velocity)
        boxes.append(ctl._disturbance_box(velocity, bounds, None))
    (lo0, hi0), rate0 = boxes[0]
    (lo1, hi1), rate1 = boxes[1]
    np.testing.assert_allclose(lo1, lo0 - e)
    np.testing.assert_allclose(hi1, hi0 + e)
    np.testing.assert_allclose(rate1, rate0 + 4.0 * np.linalg.norm(e) * m.run.control_rate_hz)
