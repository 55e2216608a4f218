"""All of a mission's vehicles: the vectorised dynamics plus one PX4-flavoured MAVLink endpoint each.

The emulator is transport-agnostic: bytes go in with :meth:`Emulator.receive`
and packets come out of :meth:`Emulator.outgoing`.  The ground station's
lockstep run drives it through in-memory pipes; :mod:`plant_sim.udp` drives
it in real time over UDP.  Its clock is an integer count of microseconds, so
that streams with an interval that divides the step come exactly once per step.

Each :meth:`Emulator.advance` applies the held commands of every armed
vehicle in one vectorised call (OFFBOARD: its last set-point; HOLD: the
loiter law of :mod:`plant_sim.loiter`), integrates the armed vehicles, runs
the offboard-loss failsafe and emits the telemetry that became due.  Disarmed
vehicles are frozen where they are, exosystem included; the dynamics' own
clock, which drives the disturbance input w(t), runs only while at least one
vehicle is armed.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from mission import Mission

from .attitude import Airframe
from .loiter import LoiterGuidance
from .px4 import Px4Vehicle
from .scenario import fleet_from_mission
from .telemetry import Home, VehicleState


def airframe(mission: Mission, index: int) -> Airframe:
    """What vehicle ``index`` of the mission needs to decode its set-points."""
    v = mission.vehicles[index]
    return Airframe(mass_kg=mission.mass(v), gravity_mps2=mission.gravity_mps2,
                    v_floor_mps=mission.vehicle_defaults.v_floor_mps, thrust_scale_n=mission.thrust_scale(v),
                    reverse_thrust=mission.limits_si(v)["reverse_thrust"])


def system_ids(mission: Mission) -> list[int]:
    """MAVLink system id of each vehicle (its mission id); ValueError naming a vehicle outside 1..255."""
    for v in mission.vehicles:
        if not 1 <= v.id <= 255:
            raise ValueError(f"vehicle {v.label} has id {v.id}, but a MAVLink system id must be in 1..255")
    return [v.id for v in mission.vehicles]


class Emulator:
    """All of a mission's vehicles: vectorised dynamics + one PX4-flavoured MAVLink endpoint each.

    Parameters
    ----------
    mission : Mission
        The vehicles, their limits and initial states, home and the disturbance.
    rates_hz : dict, optional
        Telemetry rates by message name (Hz, 0 disables), over the defaults of
        :data:`plant_sim.telemetry.DEFAULT_RATES_HZ`.
    """

    def __init__(self, mission: Mission, rates_hz: dict[str, float] | None = None):
        self.mission = mission
        self.sysids: list[int] = system_ids(mission)
        self.time_us: int = 0
        """Emulator uptime, integer microseconds."""
        self.fleet = fleet_from_mission(mission)
        """The dynamics; read-only for users."""
        self.substep_s = mission.run.plant_substep_s
        d = mission.vehicle_defaults
        home = Home(mission.home.latitude_deg, mission.home.longitude_deg, mission.home.altitude_m)
        self.vehicles = [Px4Vehicle(sysid, airframe(mission, i), home, d.offboard_loss_timeout_s, rates_hz)
                         for i, sysid in enumerate(self.sysids)]
        self.thrust_scale = np.array([v.airframe.thrust_scale_n for v in self.vehicles])
        f = self.fleet
        self.loiter = LoiterGuidance(f.mass, f.drag, [lim.bank_max_rad for lim in f.limits], d.loiter_radius_m,
                                     d.cruise_speed_mps, f.g, f.v_floor)
        self._loitering = np.zeros(f.size, dtype=bool)

    # -- the API of the ground station's lockstep run ------------------------------------------
    def receive(self, index: int, data: bytes) -> None:
        """Bytes from a ground station to vehicle ``index``, handled now with the current state."""
        self.vehicles[index].receive(data, self.time_us, lambda: self._states([index])[0],
                                     lambda: self._speed(index))
        self._update_loiter([index])

    def advance(self, dt_s: float) -> None:
        """Run for ``dt_s`` seconds (rounded to whole us), then emit the telemetry due; 0 emits what is due now."""
        dt_us = round(dt_s * 1e6)
        if dt_us < 0:
            raise ValueError(f"cannot advance by a negative time, got {dt_s} s")
        if dt_us:
            self._integrate(dt_us * 1e-6)
            self.time_us += dt_us
        for vehicle in self.vehicles:
            vehicle.check_offboard_loss(self.time_us)
        self._update_loiter()
        states = cache(self._states)  # one snapshot of the fleet, taken when the first message is due
        for i, vehicle in enumerate(self.vehicles):
            vehicle.emit_due(self.time_us, lambda i=i: states()[i])

    def advance_until(self, time_us: int) -> None:
        """Advance to uptime ``time_us``, stopping at every telemetry due time on the way.

        The real-time server uses this, so that each sample is taken and
        stamped exactly when it is due, however late the process wakes up.
        """
        for _ in range(100_000):
            due = self.next_due_us()
            if due is None or due > time_us:
                break
            self.advance(max(0, due - self.time_us) * 1e-6)
        if time_us > self.time_us:
            self.advance((time_us - self.time_us) * 1e-6)

    def next_due_us(self) -> int | None:
        """Uptime at which the next telemetry message of any vehicle is due, us."""
        due = [d for d in (v.schedule.next_due_us() for v in self.vehicles) if d is not None]
        return min(due) if due else None

    def outgoing(self, index: int) -> list[bytes]:
        """Packets vehicle ``index`` sent since the last call, in order, one MAVLink packet each."""
        return self.vehicles[index].take_outgoing()

    def mode(self, index: int) -> str:
        """Flight mode name of vehicle ``index``, e.g. ``"OFFBOARD"`` or ``"HOLD"``."""
        return self.vehicles[index].mode

    def armed(self, index: int) -> bool:
        return self.vehicles[index].armed

    # -- inside ------------------------------------------------------------------------------
    def _masks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per vehicle: armed, flying its set-point (armed OFFBOARD), loitering (armed HOLD)."""
        armed = np.array([v.armed for v in self.vehicles])
        offboard = np.array([v.offboard and v.set_point is not None for v in self.vehicles]) & armed
        return armed, offboard, armed & np.array([v.hold for v in self.vehicles])

    def _update_loiter(self, indices=None) -> None:
        """Place the circle of each vehicle (of ``indices``, default all) that has just started to loiter."""
        started = np.zeros(self.fleet.size, dtype=bool)
        for i in range(self.fleet.size) if indices is None else indices:
            now = self.vehicles[i].armed and self.vehicles[i].hold
            started[i] = now and not self._loitering[i]
            self._loitering[i] = now
        if started.any():
            _, course, _ = self.fleet.flight_path()
            self.loiter.enter(started, self.fleet.position, course)

    def _apply_commands(self, offboard: np.ndarray, loitering: np.ndarray) -> None:
        """One vectorised set_command: set-points for OFFBOARD rows, the loiter law for HOLD rows."""
        commands = np.full((5, self.fleet.size), np.nan)  # NaN rows keep their held command
        for i in np.flatnonzero(offboard):
            sp = self.vehicles[i].set_point
            commands[:, i] = sp.thrust_n, sp.lift_n, sp.bank_rad, sp.course_rad, sp.flight_path_rad
        if loitering.any():
            speed, course, flight_path = self.fleet.flight_path()
            law = np.array(self.loiter.command(self.fleet.position, speed, course, flight_path))
            commands[:, loitering] = law[:, loitering]
        thrust, lift, bank, chi, gamma = commands
        self.fleet.set_command(thrust, lift, bank, chi=chi, gamma=gamma)

    def _integrate(self, dt_s: float) -> None:
        armed, offboard, loitering = self._masks()
        if not armed.any():
            return  # nothing moves, and the disturbance clock stands still
        self._apply_commands(offboard, loitering)
        f, frozen = self.fleet, ~armed
        if not frozen.any():
            f.advance(dt_s, self.substep_s)
            return
        kept = f.position[frozen], f.velocity[frozen], f.delta[frozen]
        f.advance(dt_s, self.substep_s)
        f.position[frozen], f.velocity[frozen], f.delta[frozen] = kept

    def _speed(self, index: int) -> float:
        """True speed now of vehicle ``index``, without the rest of its state."""
        return math.hypot(*self.fleet.velocity[index])

    def _states(self, indices=None) -> list[VehicleState]:
        """The telemetry state now of the vehicles ``indices`` (default: all).

        The fleet's arrays are computed once for all vehicles (as the
        vectorised dynamics give them) and handed out as plain floats.
        """
        f = self.fleet
        indices = range(f.size) if indices is None else indices
        speed, course, flight_path = (x.tolist() for x in f.flight_path())
        disturbance = f.disturbance().tolist()
        throttle = (f.thrust / self.thrust_scale).tolist()
        bank = f.bank.tolist()
        position, velocity = f.position.tolist(), f.velocity.tolist()
        return [VehicleState(time_us=self.time_us, position=tuple(position[i]), velocity=tuple(velocity[i]),
                             speed=speed[i], course=course[i], flight_path=flight_path[i],
                             bank=bank[i], throttle=throttle[i], disturbance=tuple(disturbance[i]),
                             armed=self.vehicles[i].armed) for i in indices]
