"""Synthetic fleets for the benchmarks: N followers in a grid, M random obstacles, a sparse tree graph."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

import mission as mission_package
from mission import Mission

from ..flight import assemble

PAPER = Path(mission_package.__file__).resolve().parent / "paper.yaml"
"""The paper mission, whose dynamics, gains and limits every synthetic fleet borrows."""


def shifted_polynomial(coefficients: list[list[float]], start_s: float) -> list[list[float]]:
    """Per axis, the coefficients of ``t -> l(t + start_s)`` for ``l(t) = sum_k c_k t^k``."""
    out = []
    for axis in coefficients:
        out.append([float(sum(c * math.comb(k, j) * start_s ** (k - j) for k, c in enumerate(axis) if k >= j))
                    for j in range(len(axis))])
    return out


def obstacles_ahead(positions: np.ndarray, velocity: np.ndarray, m: int, ahead_s: tuple[float, float],
                    rng: np.random.Generator) -> list[dict]:
    """M obstacles on the vehicles' paths: each where a random vehicle will be ``ahead_s`` (a range, s) from now
    at ``velocity``, 2 m jitter per axis, its barrier at least 3 m clear of every vehicle now."""
    obstacles = []
    for _ in range(1000 * max(m, 1)):  # rejection sampling; bounded
        if len(obstacles) == m:
            break
        radius = float(rng.uniform(2, 6))
        center = positions[rng.integers(len(positions))] + velocity * rng.uniform(*ahead_s) + rng.normal(0, 2.0, 3)
        if np.linalg.norm(positions - center, axis=1).min() > radius + 4.0:
            obstacles.append({"center_m": [float(c) for c in center], "radius_m": radius})
    return obstacles


def fleet_data(n: int, m: int, seed: int = 0, start_s: float = 0.0,
               ahead_s: tuple[float, float] | None = None) -> dict:
    """The mission document (as YAML would load it) of :func:`fleet_mission`."""
    base = yaml.safe_load(PAPER.read_text())
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(n))
    coefficients = shifted_polynomial(base["leader"]["reference"]["coefficients"], start_s)
    start = [axis[0] for axis in coefficients]
    speed = [axis[1] for axis in coefficients]
    vehicles = []
    for k in range(n):
        offset = [0.0, 8.0 * (k % side - side / 2), 8.0 * (k // side - side / 2)]
        vehicle = {"id": k + 1, "name": f"UAV{k + 1}", "offset_m": offset,
                   "position_m": [start[0] + offset[0] - 1.0, start[1] + offset[1] + 0.5,
                                  start[2] + offset[2] - 0.5]}
        if start_s:
            vehicle["velocity_mps"] = speed
        vehicles.append(vehicle)
    edges = [[(k - 1) // 2 + 1, k + 1] for k in range(1, n)]
    span = 8.0 * side
    obstacles = [] if ahead_s is None else obstacles_ahead(
        np.array([v["position_m"] for v in vehicles]), np.array(speed), m, ahead_s, rng)
    for _ in range(1000 * max(m, 1) if ahead_s is None else 0):  # rejection sampling; bounded
        if len(obstacles) == m:
            break
        s = rng.uniform(0.3, 1.0)
        center = [100 * s + rng.uniform(-span, span) for _ in range(3)]
        if min(math.dist(center, v["position_m"]) for v in vehicles) > 15:
            obstacles.append({"center_m": center, "radius_m": float(rng.uniform(2, 6))})
    base["leader"]["reference"]["coefficients"] = coefficients
    base.update(vehicles=vehicles, obstacles=obstacles,
                formation={**base["formation"], "edges": edges, "pinned": [1]})
    base["name"] = f"fleet-{n}x{m}" + (f"-from-{start_s:g}s" if start_s else "")
    return base


def fleet_mission(n: int, m: int, seed: int = 0, start_s: float = 0.0,
                  ahead_s: tuple[float, float] | None = None) -> Mission:
    """The paper mission's dynamics and gains with N followers and M obstacles.

    Followers sit on a square grid 8 m apart in the y-z plane behind the
    leader; follower k listens to follower (k - 1) // 2 (a binary tree rooted
    at the pinned follower 1), so every follower has at most 3 neighbours.
    Obstacles are scattered along the leader's diagonal path, clear of the
    start.  ``start_s``: the mission begins that far into the paper's
    reference (the leader's polynomial shifted in time), the followers near
    their slots there at the leader's velocity, so that a flight starts under
    way.  ``ahead_s``: the obstacles are on the vehicles' paths instead,
    this many seconds ahead (:func:`obstacles_ahead`).
    """
    return Mission.model_validate(fleet_data(n, m, seed, start_s, ahead_s))


def scatter_state(mission: Mission, t: float, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Positions near the slots at time t (1 m jitter) and the leader's velocity (0.5 m/s jitter)."""
    ref = assemble.reference(mission)(t)
    rng = np.random.default_rng(seed)
    offsets = np.array([v.offset_m for v in mission.vehicles])
    pos = ref.position + offsets + rng.normal(0, 1.0, offsets.shape)
    vel = ref.velocity + rng.normal(0, 0.5, offsets.shape)
    return pos, vel
