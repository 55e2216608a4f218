"""The runner's transport interface: read states, send commands, engage, advance.

MAVLink in lockstep over in-memory pipes (the embedded emulator) and in real
time over UDP, TCP or serial both sit behind this interface
(:class:`gcs.link.transport.MavlinkTransport`), so the control loop is
written once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..control.model import Allocation


@dataclass
class Telemetry:
    """Vehicle states at one instant, in the ENU control frame and SI units."""

    time: float
    """Seconds since the start of the run."""
    position: np.ndarray
    """(N, 3), m."""
    velocity: np.ndarray
    """(N, 3), m/s."""
    disturbance: np.ndarray | None = None
    """True disturbance (N, 3), m/s^2, where the vehicle reports it (emulators); for evaluation only."""
    sample_time: np.ndarray | None = None
    """(N,) mission time at which each vehicle sampled its state, s; None: every state is from ``time``.
    Under link faults a state can be older than the control instant ``time``: its age is
    ``time - sample_time``."""
    lost: np.ndarray | None = None
    """(N,) bool: the link lost the vehicle (no heartbeat for 3 s); None: none lost."""

    @property
    def age(self) -> np.ndarray:
        """(N,) how old each state is at the control instant, s."""
        if self.sample_time is None:
            return np.zeros(len(self.position))
        return self.time - self.sample_time


class Transport(Protocol):
    """What the runner needs of a link to the vehicles."""

    last_delay: tuple[float, float] | None
    """Bounds on how long after its sample the last command takes effect, s; None: at once (lockstep)."""
    events: list[tuple[float, str]]
    """What the transport saw happen (vehicles lost, warnings), with mission time."""

    def read_states(self) -> Telemetry: ...

    def send_commands(self, command: Allocation, chi: np.ndarray, gamma: np.ndarray,
                      disturbance: np.ndarray | None = None) -> Allocation:
        """Send (T, L, mu) and the commanded direction; return the input as the vehicle will apply it.

        ``disturbance``: the controller's estimate of d (N, 3), which the px4 profile's prediction of the
        applied input uses; the ideal profile ignores it."""
        ...

    def engage(self) -> bool:
        """Once, after the first commands: put the vehicles under the ground station's control.

        Returns whether time passed meanwhile (real time), so the loop must start again from fresh states.
        """
        ...

    def advance(self, dt: float) -> None:
        """Lockstep: step the plant by dt; real time: wait for the vehicles' next samples."""
        ...

    def summary(self) -> dict | None:
        """How the flight went over the link (mode, connections, set-point delays), or None."""
        ...

    def close(self) -> None:
        """Send the vehicles to HOLD if they were engaged, and close the link."""
        ...
