"""The Record's distance series: computed a chunk or a sample at a time, equal to the dense K x N x M forms."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.flight import runner
from gcs.flight.runner import nearest_neighbour_distance, surface_distances


def dense_surface(points, centers, radii):
    gap = np.linalg.norm(points[:, :, None, :] - centers[None, None], axis=3) - radii
    return gap.min(axis=2), gap.min(axis=0)


def dense_separation(points):
    sep = np.linalg.norm(points[:, :, None, :] - points[:, None, :, :], axis=3)
    n = sep.shape[1]
    sep[:, np.arange(n), np.arange(n)] = np.inf
    return sep.min(axis=2)


@pytest.mark.parametrize("chunk", [1, 7, 1 << 20])
def test_surface_distances_equal_the_dense_form_in_any_chunking(monkeypatch, chunk):
    rng = np.random.default_rng(3)
    points = rng.normal(0, 40, (57, 9, 3))
    centers, radii = rng.normal(0, 40, (5, 3)), rng.uniform(1, 20, 5)
    monkeypatch.setattr(runner, "CHUNK_DISTANCES", chunk)
    nearest, closest = surface_distances(points, centers, radii)
    want_nearest, want_closest = dense_surface(points, centers, radii)
    np.testing.assert_array_equal(nearest, want_nearest)
    np.testing.assert_array_equal(closest, want_closest)
    assert (nearest < 0).any()  # the data reaches inside a sphere, so the sign is exercised


def test_surface_distances_without_obstacles_are_infinite():
    nearest, closest = surface_distances(np.zeros((4, 3, 3)), np.zeros((0, 3)), np.zeros(0))
    assert nearest.shape == (4, 3) and closest.shape == (3, 0)
    assert np.isinf(nearest).all()


def test_nearest_neighbour_distance_equals_the_dense_form():
    rng = np.random.default_rng(4)
    points = rng.normal(0, 30, (40, 25, 3))
    points[5, 3] = points[5, 7]  # two vehicles at one point: distance 0 for both
    got = nearest_neighbour_distance(points)
    np.testing.assert_allclose(got, dense_separation(points), rtol=1e-12, atol=0)
    assert got[5, 3] == got[5, 7] == 0.0


def test_nearest_neighbour_distance_alone_is_infinite_and_nan_propagates_as_before():
    assert np.isinf(nearest_neighbour_distance(np.zeros((3, 1, 3)))).all()
    points = np.random.default_rng(5).normal(0, 10, (3, 4, 3))
    points[1, 2, 0] = np.nan
    got = nearest_neighbour_distance(points)
    want = dense_separation(points)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(got[np.isfinite(want)], want[np.isfinite(want)], rtol=1e-12)


@pytest.mark.parametrize("n", [2, 4, 16])
def test_nearest_neighbour_distance_of_a_few_vehicles_is_the_k_d_trees_to_the_bit(n):
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(n)
    for scale in (0.1, 10.0, 1000.0):
        points = rng.normal(0, scale, (500, n, 3)) + rng.normal(0, 100, 3)
        points[7, 1] = points[7, 0]  # two vehicles at one point
        tree = np.array([cKDTree(p).query(p, k=2)[0][:, 1] for p in points])
        np.testing.assert_array_equal(nearest_neighbour_distance(points), tree)
