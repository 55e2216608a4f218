"""Short missions where one protection binds, flown in lockstep, and the true distances they keep.

Each scene is a few vehicles for a few seconds of the paper's idealised
vehicle (no input limits) unless it says otherwise.  :func:`fly_scene` flies
it through the embedded emulator over MAVLink, as ``gcs run`` does, and
measures on the emulator's own (true) positions after every plant step, not
on the telemetry the ground station sees: during an outage that telemetry is
stale, and the point is where the vehicles really were.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import yaml

from gcs.flight import assemble
from gcs.flight.embedded import lockstep_pair
from gcs.flight.runner import Record, fly
from mission import Mission
from tests.conftest import MISSIONS

_PAPER = yaml.safe_load((MISSIONS / "paper.yaml").read_text())


def scene(name: str, duration_s: float, vehicles: list[dict], reference: dict, **sections) -> Mission:
    """The paper mission's disturbance, observer and gains with these vehicles and reference, every vehicle
    pinned and linked to every other; ``sections`` update the paper's top-level sections (a dict merges one
    level deep, anything else replaces)."""
    data = copy.deepcopy(_PAPER)
    ids = [v["id"] for v in vehicles]
    data.update(name=name, description=f"protection scene: {name}", obstacles=[], vehicles=vehicles,
                leader={"reference": reference})
    data["run"]["duration_s"] = duration_s
    data["formation"].update(edges=[[a, b] for a in ids for b in ids if a != b], pinned=ids)
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return Mission.model_validate(data)


@dataclass
class Flown:
    """A scene's flight: the ground station's record and the true positions after every plant step."""

    mission: Mission
    record: Record
    time: np.ndarray
    """(K,) mission time of each plant step, s."""
    position: np.ndarray
    """(K, N, 3) the emulator's positions, m."""
    modes: list[list[str]]
    """(K, N) each vehicle's own flight mode."""

    def separation(self) -> np.ndarray:
        """(K,) the smallest distance between any two vehicles, m."""
        d = self.position[:, :, None, :] - self.position[:, None, :, :]
        dist = np.linalg.norm(d, axis=3)
        n = dist.shape[1]
        dist[:, np.arange(n), np.arange(n)] = np.inf
        return dist.min(axis=(1, 2))

    def clearance(self) -> np.ndarray:
        """(K,) the smallest distance from any vehicle to any obstacle's surface (negative: inside), m."""
        centres = np.array([o.center_m for o in self.mission.obstacles])
        radii = np.array([o.radius_m for o in self.mission.obstacles])
        d = np.linalg.norm(self.position[:, :, None, :] - centres[None, None], axis=3) - radii
        return d.min(axis=(1, 2))


def fly_scene(mission: Mission, safety: str = "cbf") -> Flown:
    transport, emulator = lockstep_pair(mission)
    times, positions, modes = [], [], []
    step = transport._step_plant

    def watched(dt):
        step(dt)
        times.append(emulator.time_us * 1e-6)
        positions.append(emulator.fleet.position.copy())
        modes.append([emulator.mode(i) for i in range(len(emulator.vehicles))])
    transport._step_plant = watched
    try:
        record = fly(mission, assemble.Configuration(safety, "ido"), transport)
    finally:
        transport.close()
    return Flown(mission, record, np.array(times), np.array(positions), modes)
