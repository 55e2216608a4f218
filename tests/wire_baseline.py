"""The plant without the wire: the emulated fleet driven directly, in lockstep.

Not a way to fly (every flight goes over MAVLink); the oracle the MAVLink
lockstep run is checked against, and the baseline its cost is measured
against (benchmarks/lockstep_speed.py).  Commands cross as float32, as
MAVLink carries them.
"""

from __future__ import annotations

import numpy as np

from gcs.control.model import Allocation
from gcs.transport import Telemetry
from mission import Mission
from plant_sim.scenario import fleet_from_mission


class DirectTransport:
    last_delay = None
    events: list = []

    def __init__(self, mission: Mission):
        self.fleet = fleet_from_mission(mission)
        self.substep = mission.run.plant_substep_s

    def read_states(self) -> Telemetry:
        f = self.fleet
        return Telemetry(time=f.time, position=f.position.copy(), velocity=f.velocity.copy(),
                         disturbance=f.disturbance())

    def send_commands(self, command: Allocation, chi: np.ndarray, gamma: np.ndarray) -> Allocation:
        wire = [np.asarray(x, dtype=np.float32).astype(float) for x in (command.thrust, command.lift, command.bank)]
        self.fleet.set_command(*wire, chi=np.float32(chi).astype(float), gamma=np.float32(gamma).astype(float))
        return Allocation(*wire)

    def engage(self) -> bool:
        return False

    def advance(self, dt: float) -> None:
        self.fleet.advance(dt, self.substep)

    def summary(self) -> None:
        return None

    def close(self) -> None:
        pass
