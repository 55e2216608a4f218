"""The safety filter under stress: infeasible QPs, failing solvers, non-finite input.

The relaxed problem ``min 1/2 |s - s_d|^2 + sum_k w_k sigma_k^2, A s + sigma >= l, sigma >= 0`` is solved
here exactly: with ``sigma'_k = sqrt(2 w_k) sigma_k`` it is the nearest point of a polyhedron to
``(s_d, 0)``, which the KKT enumeration of test_cbf solves.
"""

import types

import numpy as np
import pytest

from gcs.control import cbf
from gcs.control.cbf import CBFConfig, CBFSafetyFilter
from tests.gcs.control.test_cbf import exact_qp

CONFIG = CBFConfig(class_k_gain=1.0, margin_m=1.0, min_separation_m=2.0, activation_range_m=50.0,
                   pair_activation_range_m=50.0)


def corridor():
    """Two vehicles 1 m apart on the x-axis between two walls (spheres) whose barriers they are inside.

    The walls push each vehicle towards the middle, the pair barrier pushes them apart: infeasible.
    """
    centers = np.array([[-4.0, 0, 0], [4.0, 0, 0]])
    radii = np.array([2.5, 2.5])
    position = np.array([[-0.5, 0, 0], [0.5, 0, 0]])
    nominal = np.array([[1.0, 0.5, 0.0], [-1.0, 0.0, 0.2]])
    return centers, radii, position, nominal


def slacks(rows, velocity):
    return np.maximum(rows.lower - rows.values(velocity), 0.0)


def test_infeasible_qp_is_relaxed_to_the_least_weighted_violation():
    centers, radii, position, nominal = corridor()
    safety = CBFSafetyFilter(centers, radii, CONFIG)
    res = safety.filter(position, nominal)
    assert res.status == "relaxed" and np.all(np.isfinite(res.velocity))
    rows = safety.constraints(position)
    a, k = rows.matrix().toarray(), rows.count
    scale = np.sqrt(2 * rows.slack_weight)
    # variables (s, sigma'), rows A s + sigma' / scale >= l and sigma' >= 0
    big = np.block([[a, np.diag(1.0 / scale)], [np.zeros((k, a.shape[1])), np.eye(k)]])
    pad = (-big.shape[1]) % 3  # exact_qp returns (., 3): free, unconstrained padding variables
    big = np.hstack([big, np.zeros((2 * k, pad))])
    lower = np.concatenate([rows.lower, np.zeros(k)])
    target = np.concatenate([nominal.ravel(), np.zeros(k + pad)])
    x, _ = exact_qp(big, lower, target)
    expected = x.ravel()[:a.shape[1]].reshape(-1, 3)
    np.testing.assert_allclose(res.velocity, expected, atol=1e-3)
    sigma = slacks(rows, res.velocity)
    np.testing.assert_allclose(res.max_slack, sigma.max(), rtol=1e-2)
    obstacle, pair = sigma[rows.is_obstacle], sigma[~rows.is_obstacle]
    assert pair.max() > 1.0  # both must give ...
    assert obstacle.max() < 0.02 * pair.max()  # ... and the obstacle rows give far less


def test_boxed_in_vehicle_gets_a_finite_least_violating_command():
    """A vehicle inside six barriers (one per axis direction): no velocity satisfies them all."""
    offsets = np.vstack([np.eye(3), -np.eye(3)]) * 2.0
    safety = CBFSafetyFilter(offsets, np.full(6, 1.5), CONFIG)
    res = safety.filter(np.zeros((1, 3)), np.array([[3.0, -1.0, 0.5]]))
    assert res.status == "relaxed"
    # by symmetry the opposite rows cancel: the least violation is to stand still
    np.testing.assert_allclose(res.velocity, 0.0, atol=1e-3)


class Raising:
    def setup(self, *args, **kwargs):
        raise ValueError("injected OSQP failure")


class Failing:
    """Sets up, then reports a solve with NaN in x, or a failed status."""

    status = 1

    def setup(self, p, q, a, lo, hi, **kwargs):
        self.n = len(q)

    def warm_start(self, **kwargs):
        pass

    def update(self, **kwargs):
        pass

    def solve(self, raise_error=False):
        x = np.full(self.n, np.nan) if self.status == 1 else np.zeros(self.n)
        return types.SimpleNamespace(x=x, info=types.SimpleNamespace(status_val=self.status, run_time=0.0))


@pytest.mark.parametrize("solver", ["raises", "nan", "infeasible"])
def test_solver_failure_falls_back_and_never_raises(monkeypatch, solver):
    centers, radii, position, nominal = corridor()
    safety = CBFSafetyFilter(centers, radii, CONFIG)
    first = safety.filter(position + [[-0.2, 0, 0], [0.2, 0, 0]], nominal)  # a feasible step first
    assert first.status in ("solved", "relaxed")
    fake = {"raises": Raising, "nan": Failing,
            "infeasible": type("Infeasible", (Failing,), {"status": -3})}[solver]
    monkeypatch.setattr(cbf.osqp, "OSQP", fake)
    safety._solver_key = None  # force a fresh setup through the patched class
    res = safety.filter(position, nominal)
    assert res.status == "fallback"
    np.testing.assert_array_equal(res.velocity, first.velocity)
    fresh = CBFSafetyFilter(centers, radii, CONFIG).filter(position, nominal)
    assert fresh.status == "fallback" and np.all(np.isfinite(fresh.velocity))


def test_non_finite_positions_and_nominals_are_quarantined():
    """A NaN position or nominal velocity: that vehicle keeps a finite velocity, the others are still filtered."""
    centers = np.array([[10.0, 0, 0]])
    safety = CBFSafetyFilter(centers, np.array([3.0]), CONFIG)
    position = np.array([[5.0, 0, 0], [np.nan, 0, 0], [0.0, 30.0, 0]])
    nominal = np.array([[10.0, 0, 0], [1.0, 1.0, 1.0], [0.0, np.inf, 0]])
    res = safety.filter(position, nominal)
    assert res.status == "fallback" and np.all(np.isfinite(res.velocity))
    np.testing.assert_array_equal(res.velocity[1:], 0.0)  # no safe velocity before: zero
    closing = CONFIG.class_k_gain * (5.0**2 - 4.0**2) / (2 * 5.0)
    np.testing.assert_allclose(res.velocity[0], [closing, 0, 0], atol=1e-5)  # the healthy one still avoids
    again = safety.filter(np.array([[5.0, 0, 0], [1.0, 0, 0], [0.0, 30.0, 0]]), np.full((3, 3), np.nan))
    assert again.status == "fallback"
    np.testing.assert_allclose(again.velocity, res.velocity)  # each keeps its last safe velocity
