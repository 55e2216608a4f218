"""Sampling: per-flight seeding, distributions by inverse CDF, the Wilson interval, and the falsifier."""

import math

import numpy as np
import pytest
from scipy.stats import qmc

from gcs.campaign.report import failure_statement, wilson
from gcs.campaign.sampling import RandomPoints, SobolPoints, flight_seed, value
from mission.campaign import Choice, Normal, Uniform


def test_a_flight_draws_from_its_own_stream_whatever_the_order():
    gen = RandomPoints(seed=5, dimensions=3)
    later_first = [gen.point(i) for i in (7, 2, 0)]
    np.testing.assert_array_equal(RandomPoints(5, 3).point(2), later_first[1])
    assert not np.allclose(gen.point(0), gen.point(1))
    assert flight_seed(5, 3) == flight_seed(5, 3) != flight_seed(5, 4) != flight_seed(6, 3)


def test_sobol_flight_i_is_point_i_of_the_seeded_sequence_and_more_flights_keep_the_first():
    gen = SobolPoints(seed=3, dimensions=2)
    first = gen.point(5).copy()
    gen.point(200)  # a longer campaign (--flights, --resume) extends the sequence
    np.testing.assert_array_equal(gen.point(5), first)
    np.testing.assert_array_equal(first, qmc.Sobol(2, scramble=True, seed=3).random(16)[5])


def test_distributions_map_the_unit_interval_by_their_inverse_cdf():
    assert value(Uniform(kind="uniform", low=-2, high=6), 0.25) == pytest.approx(0.0)
    normal = Normal(kind="normal", mean=1.0, std=2.0)
    assert value(normal, 0.5) == pytest.approx(1.0)
    assert value(normal, 0.841344746) == pytest.approx(3.0, abs=1e-6)
    clipped = Normal(kind="normal", mean=0.0, std=1.0, clip=[-0.5, 0.5])
    assert value(clipped, 0.999) == 0.5 and value(clipped, 0.0) == -0.5
    choice = Choice(kind="choice", values=[10, 20, 30])
    assert [value(choice, u) for u in (0.0, 0.34, 0.99, 1.0)] == [10, 20, 30, 30]


def test_wilson_interval_matches_the_textbook_values():
    np.testing.assert_allclose(wilson(5, 10), (0.2366, 0.7634), atol=1e-4)
    np.testing.assert_allclose(wilson(0, 10), (0.0, 0.2775), atol=1e-4)
    assert math.isnan(wilson(0, 0)[0])


def test_zero_failures_are_reported_as_an_upper_bound_not_as_safe():
    text = failure_statement(0, 50)
    assert "at most 7.13%" in text and "does not show the scheme is safe" in text
    assert failure_statement(2, 50).startswith("2 of 50 flights failed: 4.00%, 95 % Wilson interval 1.10% to")


def test_a_flight_fails_for_a_collision_an_unrelaxed_barrier_crossing_or_a_stall():
    from gcs.campaign.flight import HEADLINE, failed, failure_reasons
    ok = {k: 0.0 for k in HEADLINE} | {"min_barrier_m": 0.5, "relaxed_steps": math.nan}
    assert not failed(ok)
    assert failure_reasons(ok | {"collisions": 3.0}) == ["collision"]
    assert failure_reasons(ok | {"samples_below_stall": 1.0}) == ["below stall"]
    assert failure_reasons(ok | {"min_barrier_m": -0.1}) == ["barrier crossed"]
    assert not failed(ok | {"min_barrier_m": -0.1, "relaxed_steps": 4.0})  # the QP said it could not hold
    assert not failed(ok | {"min_barrier_m": -0.1, "qp_infeasible_steps": 4.0})  # ... where relaxed_steps is absent
    assert not failed(ok | {"min_barrier_m": math.nan})  # not reported: no claim either way
