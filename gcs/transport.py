"""The runner's transport interface: read states, send commands, advance.

Lockstep (the embedded emulator), and later MAVLink over pipes, UDP or
serial, all sit behind this interface, so the control loop is written once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .control.model import Allocation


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
    saturated: np.ndarray | None = None
    """Whether the vehicle clipped its last command, (N,) bool, where reported."""


class Transport(Protocol):
    realtime: bool
    """False for lockstep: the loop calls advance(); True: time passes by itself."""

    def read_states(self) -> Telemetry: ...

    def send_commands(self, command: Allocation, chi: np.ndarray, gamma: np.ndarray) -> Allocation:
        """Send (T, L, mu) and the commanded direction; return the input as the vehicle will apply it."""
        ...

    def advance(self, dt: float) -> None: ...

    def close(self) -> None: ...
