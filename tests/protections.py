"""Switches that take one protection out of the ground station, for the negative controls.

Each fixture removes exactly one protection for the test that uses it, by a
test-only monkeypatch (no user-facing flag can do this).  A scene that still
passes with its protection removed does not exercise it; the flight tests in
``tests/test_protections_flights.py`` fly each scene both ways.  Each target
is one dotted name: if the safety filter's internals move, re-point it here.

The configuration ``robust`` (the default of ``gcs run``) flies the velocity
CBF-QP and then the robust barrier filter on the input; the ``without_robust_*``
fixtures remove the robust filter's rows only and leave the CBF's in place, so
a scene that fails under them is one where the robust filter's rows, not the
CBF's, keep the claim.
"""

from __future__ import annotations

import sys
from pkgutil import resolve_name

import numpy as np
import pytest

PAIR_ROWS = "gcs.control.cbf.CBFSafetyFilter._pair_rows"
"""``_pair_rows(position) -> (K, 2) int``: the vehicle pairs (i < j) that get a barrier row."""
OBSTACLE_ROWS = "gcs.control.cbf.CBFSafetyFilter._obstacle_rows"
"""``_obstacle_rows(position) -> (vehicles, obstacles)``: the (vehicle, obstacle) rows."""
UNTRUSTED = "gcs.control.controller.untrusted"
"""``untrusted(age, lost, policy) -> (N,) bool``: the vehicles the filter treats as moving obstacles."""
ROBUST_CANDIDATES = "gcs.control.robust.RobustBarrierFilter._candidates"
"""``_candidates(position, velocity, a_bound, horizon) -> (vehicles, obstacles, pairs)``: the robust filter's
(vehicle, obstacle) rows and its vehicle pairs (i < j), the only source of either."""
ROBUST_MOVING = "gcs.control.robust.RobustBarrierFilter._moving_candidates"
"""``_moving_candidates(position, moving, trusted) -> (vehicles, obstacles)``: the robust filter's (trusted
vehicle, untrusted vehicle) rows, the only source of them."""

_NONE = np.zeros(0, int)


def _robust_candidates(monkeypatch, keep):
    original = resolve_name(ROBUST_CANDIDATES)

    def patched(self, *args):
        return keep(*original(self, *args))
    monkeypatch.setattr(ROBUST_CANDIDATES, patched)


def _pair_rows_off(monkeypatch):
    monkeypatch.setattr(PAIR_ROWS, lambda self, position: np.zeros((0, 2), int))


def _obstacle_rows_off(monkeypatch):
    monkeypatch.setattr(OBSTACLE_ROWS, lambda self, position: (np.zeros(0, int), np.zeros(0, int)))


def _untrusted_rows_off(monkeypatch):
    monkeypatch.setattr(UNTRUSTED, lambda age, lost, policy: np.zeros(len(age), bool))


def _robust_pair_rows_off(monkeypatch):
    _robust_candidates(monkeypatch, lambda vehicles, obstacles, pairs: (vehicles, obstacles, np.zeros((0, 2), int)))


def _robust_obstacle_rows_off(monkeypatch):
    _robust_candidates(monkeypatch, lambda vehicles, obstacles, pairs: (_NONE, _NONE, pairs))


def _robust_untrusted_rows_off(monkeypatch):
    monkeypatch.setattr(ROBUST_MOVING, lambda self, position, moving, trusted: (_NONE, _NONE))


SWITCHES = {
    "without_pair_rows": _pair_rows_off,
    "without_obstacle_rows": _obstacle_rows_off,
    "without_untrusted_rows": _untrusted_rows_off,
    "without_robust_pair_rows": _robust_pair_rows_off,
    "without_robust_obstacle_rows": _robust_obstacle_rows_off,
    "without_robust_untrusted_rows": _robust_untrusted_rows_off,
}
"""Each fixture's switch by the fixture's name, to take several protections out at once (:func:`switch_off`)."""
OFF: frozenset[str] = frozenset()
"""The switches in effect (set and undone with them): what a cached flight depends on besides its scene."""


def switch_off(monkeypatch, *names: str) -> None:
    """Take out the protections of the fixtures ``names`` until ``monkeypatch`` is undone."""
    module = sys.modules[__name__]
    for name in names:
        SWITCHES[name](monkeypatch)
        monkeypatch.setattr(module, "OFF", module.OFF | {name})


@pytest.fixture
def without_pair_rows(monkeypatch):
    """Vehicle-pair barriers off: no pair of vehicles gets a row."""
    switch_off(monkeypatch, "without_pair_rows")


@pytest.fixture
def without_obstacle_rows(monkeypatch):
    """Obstacle barriers off: no (vehicle, obstacle) row."""
    switch_off(monkeypatch, "without_obstacle_rows")


@pytest.fixture
def without_untrusted_rows(monkeypatch):
    """The rows for untrusted vehicles off: every vehicle is trusted, however stale its state or lost its
    link, so a cut vehicle keeps ordinary pair rows at its last reported state and is never a moving
    obstacle.  (Patching ``gcs.control.controller.moving_obstacles`` to return ``MovingObstacles.none()``
    instead flies the cut-vehicle scene to the same 1.30 m.)"""
    switch_off(monkeypatch, "without_untrusted_rows")


@pytest.fixture
def without_robust_pair_rows(monkeypatch):
    """The robust filter's vehicle-pair barriers off (its obstacle rows and the CBF's pair rows stay)."""
    switch_off(monkeypatch, "without_robust_pair_rows")


@pytest.fixture
def without_robust_obstacle_rows(monkeypatch):
    """The robust filter's obstacle barriers off (its pair rows and the CBF's obstacle rows stay)."""
    switch_off(monkeypatch, "without_robust_obstacle_rows")


@pytest.fixture
def without_robust_untrusted_rows(monkeypatch):
    """The robust filter's rows for untrusted vehicles off: no (trusted vehicle, moving obstacle) row (the
    CBF's rows for untrusted vehicles, and the robust filter's other rows, stay)."""
    switch_off(monkeypatch, "without_robust_untrusted_rows")
