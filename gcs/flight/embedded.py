"""The embedded emulator for the default lockstep run.

This is the one module of ``gcs`` that imports ``plant_sim`` (docs/development.md, "The import rules").
It starts the mission's emulated vehicles in this process and connects each
to the ground station's link by an in-memory byte pipe.  The bytes are the
MAVLink packets that would cross UDP; the plant advances exactly one control
period per tick, so the run is deterministic and much faster than real time.
For ``gcs bench`` and the tests it also gives the plant driven directly,
without the wire (the baseline of the wire's cost), and a vehicle's
set-point parser on its own.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from mission import Mission, MissionError
from plant_sim.aircraft import AircraftModel, Px4Fleet
from plant_sim.attitude import decode_px4_set_point, decode_set_points
from plant_sim.dynamics import FixedWingFleet, SineInput
from plant_sim.emulator import Emulator, airframe
from plant_sim.px4 import flyable_set_points
from plant_sim.scenario import PLANTS, fleet_from_mission

from ..control.model import Allocation
from ..link import setpoint
from ..link.network import PipeConnection, Tlog
from ..link.transport import MavlinkTransport, SimClock
from ..link.vehicles import Link
from .transport import Telemetry

DEFAULT_PLANT = "point-mass"
"""The embedded emulator's dynamics unless ``--plant`` says otherwise; :data:`PLANTS` are the choices."""
__all__ = ["DEFAULT_PLANT", "PLANTS", "BatchTransport", "check_plant", "emulator_and_dynamics", "lockstep_pair",
           "lockstep_transport"]


def check_plant(mission: Mission, file: str, plant: str) -> None:
    """MissionError naming the file and the keys for a mission that the plant cannot fly (the JSBSim Aerosonde)."""
    if plant == "jsbsim":
        from plant_sim.jsbsim.plant import mission_problems
        problems = mission_problems(mission, file)
        if problems:
            raise MissionError(problems)


def lockstep_transport(mission: Mission, tlog_path: Path | None = None,
                       signing_key: bytes | None = None, plant: str = DEFAULT_PLANT) -> MavlinkTransport:
    """The embedded emulator behind byte pipes, one per vehicle; ``tlog_path`` logs every packet.

    The mission's ``link_faults`` act on every packet once the flight starts.  With ``signing_key``
    (32 bytes) both ends sign every packet and refuse what is not signed with it.  ``plant`` is the
    emulator's dynamics (:data:`PLANTS`).
    """
    return lockstep_pair(mission, tlog_path, signing_key, plant)[0]


def lockstep_pair(mission: Mission, tlog_path: Path | None = None, signing_key: bytes | None = None,
                  plant: str = DEFAULT_PLANT) -> tuple[MavlinkTransport, Emulator]:
    """:func:`lockstep_transport` and the emulator behind it (for ``gcs bench`` to time its parts)."""
    emulator = Emulator(mission, signing_key=signing_key, plant=plant)
    clock = SimClock()
    start = time.time()
    tlog = Tlog(tlog_path, clock=lambda: start + clock()) if tlog_path is not None else None
    # looked up on each call, so that gcs bench can time the emulator's methods
    def receive_all(items):  # the fleet's set-points of a tick in one call (Link.send_rows)
        emulator.receive_all(items)
    def outgoing_all(indices):  # every pipe's packets of a poll in one call (Link.poll)
        return emulator.outgoing_all(indices)
    pipes = [PipeConnection(f"pipe:{sysid}", lambda data, i=i: emulator.receive(i, data), partial(emulator.outgoing, i),
                            tlog, write_many=receive_all, key=i, read_many=outgoing_all)
             for i, sysid in enumerate(emulator.sysids)]
    for pipe, sysid in zip(pipes, emulator.sysids):
        pipe.vehicle = sysid
        if signing_key is not None:
            pipe.sign(signing_key)
    link = Link(pipes, [(v.id, v.label) for v in mission.vehicles], clock=clock, sleep=lambda s: None)
    emulator.advance(0.0)  # what is due at t = 0: heartbeats and the first telemetry
    transport = MavlinkTransport(mission, link, step_plant=lambda dt: emulator.advance(dt), sim_clock=clock, tlog=tlog)
    transport.substep_positions = _tracer(emulator.fleet)
    return transport, emulator


def emulator_and_dynamics(mission: Mission, sysids: list[int] | None = None) -> tuple[Emulator, FixedWingFleet]:
    """The mission's emulated vehicles with no link (their packets taken with ``outgoing``, fed with
    ``receive``), and a fleet of the same dynamics alone, apart from them: what ``gcs bench``'s emulator part
    times, and its baseline.  ``sysids``: the vehicles' system ids (default the mission's)."""
    return Emulator(mission, sysids=sysids), fleet_from_mission(mission)


def noisy(mission: Mission) -> bool:
    """The emulator adds noise to the mission's telemetry (``run.telemetry_noise``)."""
    noise = mission.run.telemetry_noise
    return any(noise.position_m) or any(noise.velocity_mps)


def _tracer(fleet) -> Callable[[], tuple[np.ndarray, np.ndarray]]:
    """``drain()``: the plant's true positions at every integration substep since the last call, as
    (times (S,), positions (S, N, 3)); what the flight's smallest barrier value is measured on."""
    fleet.trace = [(fleet.time, fleet.position.copy())]

    def drain():
        taken, fleet.trace[:] = list(fleet.trace), []
        if not taken:
            return np.zeros(0), np.zeros((0, fleet.size, 3))
        return np.array([t for t, _ in taken]), np.stack([p for _, p in taken])
    return drain


def set_point_receiver(mission: Mission) -> Callable[[int, bytes], None]:
    """``receive(index, packet)``: an emulated vehicle's parser and set-point decoder, for ``gcs bench``."""
    return Emulator(mission).receive


class DirectTransport:
    """The plant without the wire: the emulated fleet driven directly, in lockstep.

    Not a way to fly (every flight goes over MAVLink): the oracle the MAVLink
    lockstep run is checked against (tests/test_wire_equivalence.py), and the
    baseline its cost is measured against (``gcs bench``).  Commands cross as
    float32, as MAVLink carries them.
    """

    last_delay = None
    events: list = []

    def __init__(self, mission: Mission):
        self.fleet = fleet_from_mission(mission)
        self.substep = mission.run.plant_substep_s
        self.substep_positions = _tracer(self.fleet)
        self.px4 = setpoint.Px4Encoder(setpoint.Px4Scales.of(mission), 1.0 / mission.run.control_rate_hz,
                                       mission.safety.robust.autopilot_lag) if mission.px4_profile else None

    def read_states(self) -> Telemetry:
        f = self.fleet
        return Telemetry(time=f.time, position=f.position.copy(), velocity=f.velocity.copy(),
                         disturbance=f.disturbance())

    def send_commands(self, command: Allocation, chi: np.ndarray, gamma: np.ndarray,
                      disturbance: np.ndarray | None = None) -> Allocation:
        if self.px4 is not None:  # the px4 profile: the attitude and throttle, as float32 and decoded as PX4 does
            sp, applied = self.px4.send(command, chi, gamma, np.linalg.norm(self.fleet.velocity, axis=1),
                                        disturbance)
            self.fleet.set_attitude_setpoint(*setpoint.roll_pitch(sp.quaternion), sp.thrust.astype(float))
            return applied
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


class _GroupInput:
    """The true disturbance inputs w(t) of a batch of flights, one row per vehicle: (N, q)."""

    def __init__(self, inputs: list, counts: list[int]):
        self.inputs, self.counts = inputs, counts
        self.index = np.repeat(np.arange(len(inputs)), counts)
        self.sine = all(isinstance(w, SineInput) for w in inputs) and len({w.rate for w in inputs}) == 1 \
            and len({len(w.amplitude) for w in inputs}) == 1
        if self.sine:
            self.rate = inputs[0].rate
            self.amplitude = np.stack([w.amplitude for w in inputs])[self.index]
            self.phase = np.array([w.phase for w in inputs])[self.index][:, None]

    def __call__(self, t: float) -> np.ndarray:
        if self.sine:  # as SineInput: amplitude sin(rate t + phase), each flight's own
            return self.amplitude * np.sin(self.rate * t + self.phase)
        return np.concatenate([np.broadcast_to(np.atleast_2d(w(t)), (c, np.size(np.atleast_2d(w(t))[0])))
                               for w, c in zip(self.inputs, self.counts)])


class BatchTransport:
    """Several flights' emulated fleets as one, in lockstep, with the wire's arithmetic and without its bytes.

    One :class:`plant_sim.dynamics.FixedWingFleet` (px4 profile: :class:`plant_sim.aircraft.Px4Fleet`) of
    every flight's vehicles, each with its own initial state, exosystem state and disturbance input; nothing in
    the point mass couples two vehicles, so each flight
    flies as its own fleet would.  What crosses between it and the ground station is what crosses the byte
    pipes of :func:`lockstep_transport` on the ideal profile, computed the same way for the whole batch at
    once: LOCAL_POSITION_NED and DIST as float32 (in NED, which is a swap and a sign), stamped with the
    emulator's whole microseconds; SET_ATTITUDE_TARGET encoded by :func:`gcs.link.setpoint.encode` at the
    telemetry's speed, decoded by :func:`plant_sim.attitude.decode_set_points` at the vehicle's true speed
    (``math.hypot``, as the emulator takes it) and held from the next integration on.  Telemetry noise is each
    flight's own: the emulator's draw for that flight's seed and the instant (:meth:`plant_sim.emulator.Emulator.
    sent_state`).  On the px4 profile the plant is :class:`plant_sim.aircraft.Px4Fleet` (the aircraft behind
    PX4's attitude loop), the set-points are the lead ones of :class:`gcs.link.setpoint.Px4Encoder`, and each is
    decoded as the emulator's PX4 decodes it (:func:`plant_sim.attitude.decode_px4_set_point`).  So a flight in
    a batch gets, step for step, the bits a lone flight gets over MAVLink (tests/test_campaign_batch.py).  One
    profile per batch, without link faults (:func:`gcs.flight.batch.batch_key`).
    """

    last_delay = None

    def __init__(self, missions: list[Mission]):
        if any(m.link_faults.active for m in missions) or len({m.px4_profile for m in missions}) > 1:
            raise ValueError("a batch flies one set-point profile, without link faults")
        fleets = [fleet_from_mission(m) for m in missions]
        counts = [f.size for f in fleets]
        first = fleets[0]
        self.px4 = None
        make = FixedWingFleet
        if missions[0].px4_profile:  # the aircraft behind PX4's attitude loop, and the encoder that leads it
            model = AircraftModel(**{k: np.concatenate([getattr(f.model, k) for f in fleets])
                                     for k in AircraftModel.__dataclass_fields__})
            make = partial(Px4Fleet, model)
            each = [setpoint.Px4Scales.of(m) for m in missions]
            scales = setpoint.Px4Scales(mass=np.concatenate([x.mass for x in each]),
                                        aircraft={k: np.concatenate([x.aircraft[k] for x in each]) for k in each[0].aircraft},
                                        drag_per_m=each[0].drag_per_m, v_floor=each[0].v_floor, g=each[0].g)
            self.px4 = setpoint.Px4Encoder(scales, 1.0 / missions[0].run.control_rate_hz,
                                           missions[0].safety.robust.autopilot_lag)
        fleet = make(
            mass=np.concatenate([f.mass for f in fleets]), limits=sum((f.limits for f in fleets), []),
            position=np.concatenate([f.position for f in fleets]), velocity=np.concatenate([f.velocity for f in fleets]),
            A=first.A, B=first.B, C=first.C, delta0=np.concatenate([f.delta for f in fleets]),
            disturbance_input=_GroupInput([f.w for f in fleets], counts), g=first.g, v_floor=first.v_floor,
            drag_per_m=np.concatenate([f.drag for f in fleets]))
        fleet.command_chi = np.concatenate([f.command_chi for f in fleets])
        fleet.command_gamma = np.concatenate([f.command_gamma for f in fleets])
        fleet._hold()
        self.fleet = fleet
        self.events: list = []
        self.substep = missions[0].run.plant_substep_s
        self.substep_positions = _tracer(fleet)
        self.period = 1.0 / missions[0].run.control_rate_hz
        self.scales = setpoint.SetpointScales(
            mass=np.concatenate([setpoint.SetpointScales.of(m).mass for m in missions]),
            thrust_scale=np.concatenate([setpoint.SetpointScales.of(m).thrust_scale for m in missions]),
            reverse_thrust=np.concatenate([setpoint.SetpointScales.of(m).reverse_thrust for m in missions]),
            v_floor=missions[0].vehicle_defaults.v_floor_mps, g=missions[0].gravity_mps2)
        frames = [airframe(m, i) for m in missions for i in range(len(m.vehicles))]
        self._decoding = tuple(np.array(x) for x in zip(*[(a.mass_kg, a.gravity_mps2, a.v_floor_mps, a.thrust_scale_n,
                                                            a.reverse_thrust) for a in frames]))
        self._ticks, self._time_us, self._armed = 0, 0, False
        self._noise = [(m.run.seed, len(m.vehicles), np.array([m.run.telemetry_noise.position_m,
                                                               m.run.telemetry_noise.velocity_mps], dtype=float))
                       for m in missions] if any(noisy(m) for m in missions) else None
        self._speed = None
        self._set_point = np.full((fleet.size, 5), np.nan)  # thrust, lift, bank, course, flight path (px4: roll,
        # pitch, throttle): held from the next integration on

    def read_states(self) -> Telemetry:
        f = self.fleet
        f32 = np.float32
        position, velocity = f.position, f.velocity
        if self._noise is not None:  # each flight's draw, as its emulator makes it (Emulator.sent_state)
            draw = np.concatenate([np.random.default_rng([seed, 0x7E1E, self._time_us]).uniform(-1.0, 1.0, (2, n, 3))
                                   * bound[:, None, :] for seed, n, bound in self._noise], axis=1)
            position, velocity = position + draw[0], velocity + draw[1]
        position, velocity = position.astype(f32).astype(float), velocity.astype(f32).astype(float)
        self._speed = np.linalg.norm(velocity, axis=1)
        t = self._ticks * self.period
        sample = np.minimum(np.full(f.size, self._time_us * 1e-6), t)
        return Telemetry(time=t, position=position, velocity=velocity,
                         disturbance=f.disturbance().astype(f32).astype(float), sample_time=sample)

    def send_commands(self, command: Allocation, chi: np.ndarray, gamma: np.ndarray,
                      disturbance: np.ndarray | None = None) -> Allocation:
        if self.px4 is not None:
            return self._send_px4(command, chi, gamma, disturbance)
        sp = setpoint.encode(command, chi, gamma, self._speed, self.scales)
        applied = setpoint.held(sp, self._speed, self.scales)
        q, rate, thrust = (x.astype(float) for x in (sp.quaternion, sp.body_pitch_rate, sp.thrust))
        # as Px4Vehicle._set_attitude_target, for every vehicle at once: decode_set_points and flyable_set_points
        # are decode_set_point and Px4Vehicle._flyable in the same operations (tests/plant_sim/test_attitude.py)
        speed = np.array([math.hypot(*v) for v in self.fleet.velocity.tolist()])  # the emulator's _speeds
        ok, *decoded = decode_set_points(q, rate, thrust, sp.type_mask, speed, *self._decoding)
        ok &= flyable_set_points(q, rate)
        self._set_point[ok] = np.stack(decoded, axis=1)[ok]
        return applied

    def _send_px4(self, command: Allocation, chi, gamma, disturbance) -> Allocation:
        """The px4 profile: the lead set-points of the encoder, decoded row by row as the emulator's PX4 does
        (:func:`plant_sim.attitude.decode_px4_set_point`, Px4Vehicle._set_attitude_target)."""
        sp, applied = self.px4.send(command, chi, gamma, self._speed, disturbance)
        ok = flyable_set_points(sp.quaternion.astype(float), np.zeros(len(sp.thrust)))
        mask = np.broadcast_to(sp.type_mask, sp.thrust.shape)
        for i, (q, thrust) in enumerate(zip(sp.quaternion.tolist(), sp.thrust.tolist())):
            decoded, _ = decode_px4_set_point(q, thrust, int(mask[i]))
            if decoded is not None and ok[i]:
                self._set_point[i, :3] = (decoded.roll_rad, decoded.pitch_rad, decoded.throttle)
        return applied

    def engage(self) -> bool:
        self._armed = True
        return False

    def advance(self, dt: float) -> None:
        self._ticks += 1
        dt_us = round(dt * 1e6)
        if self._armed:
            if self.px4 is not None:
                self.fleet.set_attitude_setpoint(*self._set_point[:, :3].T)
            else:
                thrust, lift, bank, chi, gamma = self._set_point.T
                self.fleet.set_command(thrust, lift, bank, chi=chi, gamma=gamma)
            self.fleet.advance(dt_us * 1e-6, self.substep)
        self._time_us += dt_us

    def summary(self) -> None:
        return None

    def close(self) -> None:
        pass


