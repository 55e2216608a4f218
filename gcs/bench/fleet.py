"""Synthetic fleets for the benchmarks: N followers in a grid, M random obstacles, a sparse tree graph."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

import mission as mission_package
from mission import Mission

from .. import assemble

PAPER = Path(mission_package.__file__).resolve().parent / "paper.yaml"
"""The paper mission, whose dynamics, gains and limits every synthetic fleet borrows."""


def fleet_data(n: int, m: int, seed: int = 0) -> dict:
    """The mission document (as YAML would load it) of :func:`fleet_mission`."""
    base = yaml.safe_load(PAPER.read_text())
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(n))
    vehicles = []
    for k in range(n):
        offset = [0.0, 8.0 * (k % side - side / 2), 8.0 * (k // side - side / 2)]
        vehicles.append({"id": k + 1, "name": f"UAV{k + 1}", "offset_m": offset,
                         "position_m": [offset[0] - 1.0, offset[1] + 0.5, offset[2] - 0.5]})
    edges = [[(k - 1) // 2 + 1, k + 1] for k in range(1, n)]
    span = 8.0 * side
    obstacles = []
    for _ in range(1000 * max(m, 1)):  # rejection sampling; bounded
        if len(obstacles) == m:
            break
        s = rng.uniform(0.3, 1.0)
        center = [100 * s + rng.uniform(-span, span) for _ in range(3)]
        if min(math.dist(center, v["position_m"]) for v in vehicles) > 15:
            obstacles.append({"center_m": center, "radius_m": float(rng.uniform(2, 6))})
    base.update(vehicles=vehicles, obstacles=obstacles,
                formation={**base["formation"], "edges": edges, "pinned": [1]})
    base["name"] = f"fleet-{n}x{m}"
    return base


def fleet_mission(n: int, m: int, seed: int = 0) -> Mission:
    """The paper mission's dynamics and gains with N followers and M obstacles.

    Followers sit on a square grid 8 m apart in the y-z plane behind the
    leader; follower k listens to follower (k - 1) // 2 (a binary tree rooted
    at the pinned follower 1), so every follower has at most 3 neighbours.
    Obstacles are scattered along the leader's diagonal path, clear of the
    start.
    """
    return Mission.model_validate(fleet_data(n, m, seed))


def scatter_state(mission: Mission, t: float, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Positions near the slots at time t (1 m jitter) and the leader's velocity (0.5 m/s jitter)."""
    ref = assemble.reference(mission)(t)
    rng = np.random.default_rng(seed)
    offsets = np.array([v.offset_m for v in mission.vehicles])
    pos = ref.position + offsets + rng.normal(0, 1.0, offsets.shape)
    vel = ref.velocity + rng.normal(0, 0.5, offsets.shape)
    return pos, vel
