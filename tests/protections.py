"""Switches that take one protection out of the ground station, for the negative controls.

Each fixture removes exactly one protection for the test that uses it, by a
test-only monkeypatch (no user-facing flag can do this).  A scene that still
passes with its protection removed does not exercise it; the flight tests in
``tests/test_protections_flights.py`` fly each scene both ways.  Each target
is one dotted name: if the safety filter's internals move, re-point it here.
"""

from __future__ import annotations

import numpy as np
import pytest

PAIR_ROWS = "gcs.control.cbf.CBFSafetyFilter._pair_rows"
"""``_pair_rows(position) -> (K, 2) int``: the vehicle pairs (i < j) that get a barrier row."""
OBSTACLE_ROWS = "gcs.control.cbf.CBFSafetyFilter._obstacle_rows"
"""``_obstacle_rows(position) -> (vehicles, obstacles)``: the (vehicle, obstacle) rows."""
UNTRUSTED = "gcs.control.controller.untrusted"
"""``untrusted(age, lost, policy) -> (N,) bool``: the vehicles the filter treats as moving obstacles."""


@pytest.fixture
def without_pair_rows(monkeypatch):
    """Vehicle-pair barriers off: no pair of vehicles gets a row."""
    monkeypatch.setattr(PAIR_ROWS, lambda self, position: np.zeros((0, 2), int))


@pytest.fixture
def without_obstacle_rows(monkeypatch):
    """Obstacle barriers off: no (vehicle, obstacle) row."""
    monkeypatch.setattr(OBSTACLE_ROWS, lambda self, position: (np.zeros(0, int), np.zeros(0, int)))


@pytest.fixture
def without_untrusted_rows(monkeypatch):
    """The rows for untrusted vehicles off: every vehicle is trusted, however stale its state or lost its
    link, so a cut vehicle keeps ordinary pair rows at its last reported state and is never a moving
    obstacle.  (Patching ``gcs.control.controller.moving_obstacles`` to return ``MovingObstacles.none()``
    instead flies the cut-vehicle scene to the same 1.28 m.)"""
    monkeypatch.setattr(UNTRUSTED, lambda age, lost, policy: np.zeros(len(age), bool))
