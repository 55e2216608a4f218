"""A small fake transport for the control side under link faults: the plant math behind a scripted bad link.

No MAVLink: the runner's Transport interface over ``plant_sim.dynamics`` (tests
may use the plant), with what the link's fault model promises the control
side (gcs/flight/transport.py):

- telemetry sampled every control period, delivered ``latency_s`` plus a
  uniform jitter later, each sample lost with probability ``loss``; the
  Telemetry carries each vehicle's freshest delivered sample and its
  ``sample_time``;
- set-points delivered ``uplink_latency_s`` plus jitter later, lost with
  probability ``loss``, applied in the order they arrive (so jitter reorders
  them); ``last_delay`` is (latency, latency + jitter);
- an outage cuts a vehicle's link both ways; without set-points for
  ``offboard_loss_timeout_s`` the vehicle flies a HOLD command the ground
  station does not know; ``lost`` is True while the vehicle has not been heard
  for 3 s or is not back under the ground station's set-points.
"""

from __future__ import annotations

import numpy as np

from gcs.control.model import Allocation
from gcs.flight.transport import Telemetry
from plant_sim.scenario import fleet_from_mission

LOST_AFTER_S = 3.0


class FaultyPlant:
    def __init__(self, mission, latency_s=0.0, uplink_latency_s=0.0, jitter_s=0.0, loss=0.0, outages=(),
                 seed=0, report_lost=True):
        self.fleet = fleet_from_mission(mission)
        self.n = self.fleet.size
        self.period = 1.0 / mission.run.control_rate_hz
        self.substep = mission.run.plant_substep_s
        self.timeout = mission.vehicle_defaults.offboard_loss_timeout_s
        self.latency, self.uplink, self.jitter, self.loss = latency_s, uplink_latency_s, jitter_s, loss
        self.outages = list(outages)  # (vehicle index, start, end)
        self.rng = np.random.default_rng(seed)
        self.report_lost = report_lost
        self.t = 0.0
        self.samples = []  # (time, position, velocity, disturbance, arrival per vehicle)
        self._sample()
        self.queue: list[tuple[float, int, tuple]] = []
        self.last_set = np.zeros(self.n)
        self.in_hold = np.zeros(self.n, bool)
        self.last_delay = (uplink_latency_s, uplink_latency_s + jitter_s) if (uplink_latency_s or jitter_s) else None
        self.events: list[tuple[float, str]] = []
        self.sent = self.dropped = 0

    def cut(self, j: int, t: float) -> bool:
        return any(v == j and a <= t < b for v, a, b in self.outages)

    def _sample(self):
        arrival = self.t + self.latency + self.rng.uniform(0.0, self.jitter, self.n)
        dropped = self.rng.random(self.n) < self.loss
        dropped |= np.array([self.cut(j, self.t) for j in range(self.n)])
        arrival[dropped] = np.inf
        if not self.samples:
            arrival[:] = 0.0  # the ground station has the initial states
        f = self.fleet
        self.samples.append((self.t, f.position.copy(), f.velocity.copy(), f.disturbance().copy(), arrival))

    def read_states(self) -> Telemetry:
        pos, vel, dist = np.zeros((self.n, 3)), np.zeros((self.n, 3)), np.zeros((self.n, 3))
        when, heard = np.zeros(self.n), np.zeros(self.n)
        for j in range(self.n):
            for s in reversed(self.samples):  # the freshest sample that has arrived
                if s[4][j] <= self.t + 1e-9:
                    when[j], pos[j], vel[j], dist[j], heard[j] = s[0], s[1][j], s[2][j], s[3][j], s[4][j]
                    break
        lost = (self.t - heard >= LOST_AFTER_S) | self.in_hold
        return Telemetry(time=self.t, position=pos, velocity=vel, disturbance=dist, sample_time=when,
                         lost=lost if self.report_lost else None)

    def send_commands(self, command: Allocation, chi, gamma, disturbance=None) -> Allocation:
        applied = Allocation(*(np.float32(x).astype(float) for x in (command.thrust, command.lift, command.bank)))
        if self.sent == 0:  # the first set-points stream before the vehicles engage: they have them
            for j in range(self.n):
                self._apply(j, (applied.thrust[j], applied.lift[j], applied.bank[j], chi[j], gamma[j]))
        for j in range(self.n):
            self.sent += 1
            if self.cut(j, self.t) or self.rng.random() < self.loss:
                self.dropped += 1
                continue
            at = self.t + self.uplink + self.rng.uniform(0.0, self.jitter)
            self.queue.append((at, j, (applied.thrust[j], applied.lift[j], applied.bank[j], chi[j], gamma[j])))
        self.queue.sort(key=lambda e: e[0])
        return applied

    def _apply(self, j: int, cmd: tuple) -> None:
        full = [np.full(self.n, np.nan) for _ in range(5)]
        for k, x in enumerate(cmd):
            full[k][j] = x
        self.fleet.set_command(*full)

    def _hold_if_silent(self) -> None:
        f = self.fleet
        for j in np.flatnonzero(~self.in_hold & (self.t - self.last_set > self.timeout)):
            m = f.mass[j] * f.g  # a loiter the ground station does not know: some thrust, 1.2 g, banked
            self._apply(j, (0.3 * m, 1.2 * m, 0.4, f.command_chi[j], f.command_gamma[j]))
            self.in_hold[j] = True
            self.events.append((self.t, f"vehicle {j} in HOLD"))

    def advance(self, dt: float) -> None:
        end = self.t + dt
        while self.queue and self.queue[0][0] < end:
            at, j, cmd = self.queue.pop(0)
            if at > self.t:
                self.fleet.advance(at - self.t, self.substep)
                self.t = at
            self._apply(j, cmd)
            self.last_set[j], self.in_hold[j] = at, False
        self.fleet.advance(end - self.t, self.substep)
        self.t = end
        self._hold_if_silent()
        self._sample()

    def engage(self) -> bool:
        return False

    def summary(self):
        return None

    def close(self) -> None:
        pass
