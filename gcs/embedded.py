"""The embedded emulator for the default lockstep run.

This is the one module of ``gcs`` that imports ``plant_sim`` (ARCHITECTURE.md).
It builds the emulated fleet from the mission and offers it through the
runner's transport interface, stepped in lockstep: the plant advances exactly
one control period per tick.
"""

from __future__ import annotations

import numpy as np

from mission import Mission
from plant_sim.scenario import fleet_from_mission

from .control.model import Allocation
from .transport import Telemetry


class LockstepTransport:
    """In-process transport to the embedded plant.

    Commands cross as float32, the precision MAVLink carries, so the
    observers see the input the vehicle really applies.
    """

    realtime = False

    def __init__(self, mission: Mission):
        self.fleet = fleet_from_mission(mission)
        self.substep = mission.run.plant_substep_s

    def read_states(self) -> Telemetry:
        f = self.fleet
        return Telemetry(time=f.time, position=f.position.copy(), velocity=f.velocity.copy(),
                         disturbance=f.disturbance(), saturated=f.saturated.copy())

    def send_commands(self, command: Allocation, chi: np.ndarray, gamma: np.ndarray) -> Allocation:
        wire = [np.asarray(x, dtype=np.float32).astype(float) for x in (command.thrust, command.lift, command.bank)]
        self.fleet.set_command(*wire, chi=np.float32(chi).astype(float), gamma=np.float32(gamma).astype(float))
        return Allocation(*wire)

    def advance(self, dt: float) -> None:
        self.fleet.advance(dt, self.substep)

    def close(self) -> None:
        pass
