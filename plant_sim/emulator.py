"""All of a mission's vehicles: the vectorised dynamics plus one PX4-flavoured MAVLink endpoint each.

The emulator is transport-agnostic: bytes go in with :meth:`Emulator.receive`
and packets come out of :meth:`Emulator.outgoing`.  The ground station's
lockstep run drives it through in-memory pipes; :mod:`plant_sim.udp` drives
it in real time over UDP.  Its clock is an integer count of microseconds, so
that streams with an interval that divides the step come exactly once per step.

Each :meth:`Emulator.advance` applies the held commands of every armed
vehicle in one vectorised call (OFFBOARD: its last set-point; HOLD: the
loiter law of :mod:`plant_sim.loiter`), integrates the armed vehicles, runs
the offboard-loss failsafe and emits the telemetry that became due.  The
endpoints' modes and set-points are mirrored in arrays after each input, and
the streams' due times are one (vehicles x streams) array, so a step costs a
few whole-fleet numpy operations and touches only the vehicles that lose
their set-points or have a message due; each stream is packed for all its
due vehicles at once (:class:`mavwire.RowPacker`), and the position,
attitude and HUD streams of many vehicles are built in numpy too
(:class:`plant_sim.telemetry.FleetEncoder`, the same bits as each
vehicle's own encoder).  Disarmed
vehicles are frozen where they are, exosystem included; the dynamics' own
clock, which drives the disturbance input w(t), runs only while at least one
vehicle is armed.

Telemetry noise (``run.telemetry_noise``): the position and velocity that
are sent carry bounded noise, uniform in [-e, e] on each ENU axis, drawn
anew for each message instant from a generator seeded by ``run.seed`` and
the instant (so a lockstep run is deterministic).  The plant's own state,
and the true disturbance it sends as DEBUG_VECT DIST, are never touched.
"""

from __future__ import annotations

import math

import numpy as np

import mavwire
from mission import Mission

from . import px4
from .aircraft import Px4Fleet
from .attitude import Airframe, AttitudeSetPoint
from .loiter import LoiterGuidance
from .px4 import COMPONENT_ID, HOLD, OFFBOARD, Px4Vehicle
from .scenario import fleet_from_mission
from .telemetry import FLEET_STREAMS, STREAM_CLASSES, STREAMS, FleetEncoder, FleetSchedule, Home, VehicleState

_NEVER = np.iinfo(np.int64).min // 2
"""The set-point time of a vehicle that has had none (older than any timeout)."""
_PACKERS = {name: mavwire.RowPacker(cls) for name, cls in STREAM_CLASSES.items()}
_VECTOR = [STREAMS.index("LOCAL_POSITION_NED"), STREAMS.index("DEBUG_VECT")]
"""The streams at the control rate, built from the fleet's arrays in numpy (columns of the schedule)."""
_NOT_VECTOR = [k for k in range(len(STREAMS)) if k not in _VECTOR]
_FLEET = np.isin(STREAMS, FLEET_STREAMS)
"""The streams built for many vehicles at once in numpy (:class:`plant_sim.telemetry.FleetEncoder`) from
:data:`mavwire.NUMPY_ROWS` due vehicles on; below that, each vehicle's encoder builds its own."""
_HEARTBEAT = STREAMS.index("HEARTBEAT")


def _flies_attitude(fleet) -> bool:
    """Whether the fleet flies attitude set-points (the px4 profile: Px4Fleet or the JSBSim plant)."""
    return isinstance(fleet, Px4Fleet) or getattr(fleet, "flies_attitude", False)


def airframe(mission: Mission, index: int) -> Airframe:
    """What vehicle ``index`` of the mission needs to decode its set-points."""
    v = mission.vehicles[index]
    return Airframe(mass_kg=mission.mass(v), gravity_mps2=mission.gravity_mps2,
                    v_floor_mps=mission.vehicle_defaults.v_floor_mps, thrust_scale_n=mission.thrust_scale(v),
                    reverse_thrust=mission.limits_si(v)["reverse_thrust"], px4_profile=mission.px4_profile)


def system_ids(mission: Mission) -> list[int]:
    """MAVLink system id of each vehicle (its mission id); ValueError naming a vehicle outside 1..255."""
    for v in mission.vehicles:
        if not 1 <= v.id <= 255:
            raise ValueError(f"vehicle {v.label} has id {v.id}, but a MAVLink system id must be in 1..255")
    return [v.id for v in mission.vehicles]


def _checked_ids(mission: Mission, sysids: list[int]) -> list[int]:
    if len(sysids) != len(mission.vehicles) or not all(1 <= s <= 255 for s in sysids):
        raise ValueError(f"sysids: need {len(mission.vehicles)} MAVLink system ids in 1..255, got {len(sysids)}")
    return list(sysids)


class Emulator:
    """All of a mission's vehicles: vectorised dynamics + one PX4-flavoured MAVLink endpoint each.

    Parameters
    ----------
    mission : Mission
        The vehicles, their limits and initial states, home and the disturbance.
    rates_hz : dict, optional
        Telemetry rates by message name (Hz, 0 disables), over the defaults of
        :data:`plant_sim.telemetry.DEFAULT_RATES_HZ`.
    signing_key : bytes, optional
        A 32-byte MAVLink 2 signing key: every vehicle signs what it sends and
        rejects what is not signed with it (:class:`plant_sim.px4.Px4Vehicle`).
    sysids : list of int, optional
        The MAVLink system id of each vehicle instead of its mission id: a
        fleet of more than 255 vehicles, each on a link of its own, must
        reuse ids (the emulator-step benchmark does).
    plant : str
        The dynamics (:data:`plant_sim.scenario.PLANTS`): ``"point-mass"`` (default) or ``"jsbsim"``,
        the 6-DOF Aerosonde of :mod:`plant_sim.jsbsim.plant` (px4 profile only).
    """

    def __init__(self, mission: Mission, rates_hz: dict[str, float] | None = None,
                 signing_key: bytes | None = None, sysids: list[int] | None = None, plant: str = "point-mass"):
        self.mission = mission
        self.sysids: list[int] = system_ids(mission) if sysids is None else _checked_ids(mission, sysids)
        self.time_us: int = 0
        """Emulator uptime, integer microseconds."""
        self.fleet = fleet_from_mission(mission, plant)
        """The dynamics; read-only for users."""
        self.substep_s = mission.run.plant_substep_s
        d = mission.vehicle_defaults
        home = Home(mission.home.latitude_deg, mission.home.longitude_deg, mission.home.altitude_m)
        n = len(self.sysids)
        self._home = home
        self.schedule = FleetSchedule(n, rates_hz)
        """Every vehicle's telemetry due times; row i is ``vehicles[i].schedule``."""
        self.vehicles = [Px4Vehicle(sysid, airframe(mission, i), home, d.offboard_loss_timeout_s, self.schedule.rows[i],
                                    signing_key) for i, sysid in enumerate(self.sysids)]
        self.thrust_scale = np.array([v.airframe.thrust_scale_n for v in self.vehicles])
        f = self.fleet
        self.loiter = LoiterGuidance(f.mass, f.drag, [lim.bank_max_rad for lim in f.limits], d.loiter_radius_m,
                                     d.cruise_speed_mps, f.g, f.v_floor)
        self._loitering = np.zeros(n, dtype=bool)
        # The endpoints' state as arrays, copied from a vehicle whenever it has handled input (_sync), so that
        # a step reads the fleet in a few vectorised operations and touches only the vehicles it must.
        self._sysid = np.array(self.sysids)
        self._armed = np.zeros(n, dtype=bool)
        self._offboard = np.zeros(n, dtype=bool)
        self._hold = np.zeros(n, dtype=bool)
        self._set_point = np.full((n, 5), np.nan)
        """Per vehicle its last set-point: thrust, lift, bank, course, flight path."""
        self._set_point_us = np.full(n, _NEVER, dtype=np.int64)
        self._loss_timeout_us = np.array([v.loss_timeout_us for v in self.vehicles], dtype=np.int64)
        self._constants = px4.FleetConstants(self.vehicles)
        """The vehicles' airframes as arrays, for the fleet path of :meth:`receive_all`."""
        self._unsigned = np.array([not v.mav.signing.sign_outgoing for v in self.vehicles])
        """Vehicles whose telemetry may be packed fleet-wide (a signing vehicle signs each packet itself)."""
        self._alone = np.repeat(~self._unsigned[:, None], len(STREAMS), axis=1)
        """(vehicles x STREAMS): sent one by one, by the vehicle itself: a signing vehicle's every message, and
        every HEARTBEAT.  The rest is packed for all its due vehicles at once."""
        self._alone[:, _HEARTBEAT] = True
        self._needs_state = self._alone.copy()
        """(vehicles x STREAMS): built from the vehicle's state (all but HEARTBEAT and the fleet-wide vectors)."""
        self._needs_state[:, _HEARTBEAT] = False
        self._needs_state[:, _NOT_VECTOR] |= ~self._alone[:, _NOT_VECTOR]
        self._commands_changed = True
        noise = mission.run.telemetry_noise
        self._noise = np.array([noise.position_m, noise.velocity_mps], dtype=float)
        """Bound on the noise of the position and velocity sent, per ENU axis: (2, 3)."""
        self._seed = mission.run.seed
        self._sent_at: tuple[int, np.ndarray, np.ndarray] | None = None
        for i in range(n):
            self._sync(i)

    # -- the API of the ground station's lockstep run ------------------------------------------
    def receive(self, index: int, data: bytes) -> bool:
        """Bytes from a ground station to vehicle ``index``, handled now with the current state.

        Returns whether they held a packet that passed every check (with a key: a signed one).
        """
        accepted = self.vehicles[index].receive(data, self.time_us, lambda: self._states([index])[0],
                                                lambda: math.hypot(*self.fleet.velocity[index]))
        self._sync(index)
        return accepted

    def receive_all(self, items: list[tuple[int, bytes]]) -> list[bool]:
        """:meth:`receive` of every (vehicle index, bytes) in order, parsed together (:func:`plant_sim.px4.receive_all`:
        the set-points of the whole fleet decoded at once); what each returns."""
        indices = [i for i, _ in items]
        vehicles = self.vehicles
        done = []

        def stored(datagrams: np.ndarray, values: np.ndarray) -> None:  # the usual tick: the flyable set-points
            rows = np.asarray(indices)[datagrams]
            self._set_point[rows], self._set_point_us[rows] = values, self.time_us
            done.append(datagrams)
        accepted = px4.receive_all([(vehicles[i], data) for i, data in items], self.time_us,
                                   lambda c: self._states([indices[c]])[0],
                                   lambda cs: self._speeds([indices[c] for c in cs]),
                                   lambda c: self._sync_modes(indices[c]), self._constants.rows(indices), stored)
        rest = indices
        if done:
            left = np.ones(len(items), dtype=bool)
            left[done[0]] = False
            rest = [indices[c] for c in np.flatnonzero(left).tolist()]
        self._sync_set_points(dict.fromkeys(rest))  # nothing reads them in between: the last ones
        return accepted

    def advance(self, dt_s: float) -> None:
        """Run for ``dt_s`` seconds (rounded to whole us), then emit the telemetry due; 0 emits what is due now."""
        dt_us = round(dt_s * 1e6)
        if dt_us < 0:
            raise ValueError(f"cannot advance by a negative time, got {dt_s} s")
        if dt_us:
            self._integrate(dt_us * 1e-6)
            self.time_us += dt_us
        self._check_offboard_loss()
        due = self.schedule.take_due(self.time_us)
        if due is not None:
            self._emit(due)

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
        return self.schedule.next_due_us()

    def outgoing(self, index: int) -> list[bytes]:
        """Packets vehicle ``index`` sent since the last call, in order, one MAVLink packet each."""
        return self.vehicles[index].take_outgoing()

    def outgoing_all(self, indices: list[int]) -> list[list[bytes]]:
        """:meth:`outgoing` of each vehicle ``indices[k]``, in one call."""
        vehicles = self.vehicles
        return [v.take_outgoing() if v._outbox else [] for v in map(vehicles.__getitem__, indices)]  # has_outgoing()

    def mode(self, index: int) -> str:
        """Flight mode name of vehicle ``index``, e.g. ``"OFFBOARD"`` or ``"HOLD"``."""
        return self.vehicles[index].mode

    def armed(self, index: int) -> bool:
        return self.vehicles[index].armed

    # -- inside ------------------------------------------------------------------------------
    def _sync(self, i: int) -> None:
        """Copy vehicle ``i``'s endpoint state (modes, set-point) into the arrays; start its loiter if it must."""
        self._sync_modes(i)
        self._sync_set_points([i])

    def _sync_modes(self, i: int) -> None:
        """Vehicle ``i``'s armed state and modes into the arrays; start its loiter if it must."""
        v = self.vehicles[i]
        mode = v.main_mode, v.sub_mode
        self._armed[i], self._offboard[i], self._hold[i] = v.armed, mode == OFFBOARD, mode == HOLD
        self._commands_changed = True
        loitering = v.armed and mode == HOLD
        if loitering and not self._loitering[i]:
            started = np.zeros(self.fleet.size, dtype=bool)
            started[i] = True
            _, course, _ = self.fleet.flight_path()
            self.loiter.enter(started, self.fleet.position, course)
        self._loitering[i] = loitering

    def _sync_set_points(self, indices) -> None:
        """The last set-points of the vehicles ``indices`` into the arrays, all at once."""
        rows, values, times = [], [], []
        for i in indices:
            v = self.vehicles[i]
            sp = v.set_point
            if sp is None:
                continue
            rows.append(i)
            times.append(v.set_point_us)
            if isinstance(sp, AttitudeSetPoint):  # the px4 profile: roll, pitch, throttle
                values.append((sp.roll_rad, sp.pitch_rad, sp.throttle, np.nan, np.nan))
            else:
                values.append((sp.thrust_n, sp.lift_n, sp.bank_rad, sp.course_rad, sp.flight_path_rad))
        if len(rows) == 1:
            self._set_point[rows[0]], self._set_point_us[rows[0]] = values[0], times[0]
        elif rows:
            self._set_point[rows] = values
            self._set_point_us[rows] = times
        self._commands_changed = True

    def _check_offboard_loss(self) -> None:
        """The offboard-loss failsafe of every vehicle at once; only those that lose their set-points are touched."""
        lost = self._offboard & (self.time_us - self._set_point_us > self._loss_timeout_us)
        for i in np.flatnonzero(lost).tolist():
            self.vehicles[i].check_offboard_loss(self.time_us)
            self._sync(i)

    def _masks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per vehicle: armed, flying its set-point (armed OFFBOARD), loitering (armed HOLD)."""
        armed = self._armed
        return armed, self._offboard & (self._set_point_us != _NEVER) & armed, armed & self._hold

    def _apply_commands(self, offboard: np.ndarray, loitering: np.ndarray) -> None:
        """One vectorised set_command: set-points for OFFBOARD rows, the loiter law for HOLD rows.

        Skipped when no vehicle has had input since the last one and none loiters: the held command stands.
        """
        if not (self._commands_changed or loitering.any()):
            return
        commands = np.where(offboard[:, None], self._set_point, np.nan).T  # NaN rows keep their held command
        if _flies_attitude(self.fleet):
            self._apply_attitudes(commands[:3], loitering)
            return
        if loitering.any():
            speed, course, flight_path = self.fleet.flight_path()
            law = np.array(self.loiter.command(self.fleet.position, speed, course, flight_path))
            commands[:, loitering] = law[:, loitering]
        thrust, lift, bank, chi, gamma = commands
        self.fleet.set_command(thrust, lift, bank, chi=chi, gamma=gamma)
        self._commands_changed = False

    def _apply_attitudes(self, attitude: np.ndarray, loitering: np.ndarray) -> None:
        """The px4 profile: OFFBOARD rows fly their (roll, pitch, throttle); HOLD rows the loiter law, which the
        vehicle turns into an attitude itself (as PX4's own guidance does)."""
        f = self.fleet
        if loitering.any():
            speed, course, flight_path = f.flight_path()
            law = self.loiter.command(f.position, speed, course, flight_path)
            own = np.array(f.attitude_of(*law[:3]))
            attitude[:, loitering] = own[:, loitering]
        f.set_attitude_setpoint(*attitude)
        self._commands_changed = False

    def _integrate(self, dt_s: float) -> None:
        armed, offboard, loitering = self._masks()
        if not armed.any():
            return  # nothing moves, and the disturbance clock stands still
        self._apply_commands(offboard, loitering)
        f, frozen = self.fleet, ~armed
        if getattr(f, "keeps_frozen", False):  # a 6-DOF state cannot be put back: it keeps the disarmed ones still
            f.advance(dt_s, self.substep_s, frozen=frozen)
            return
        if not frozen.any():
            f.advance(dt_s, self.substep_s)
            return
        kept = f.position[frozen], f.velocity[frozen], f.delta[frozen]
        f.advance(dt_s, self.substep_s)
        f.position[frozen], f.velocity[frozen], f.delta[frozen] = kept

    def sent_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The position and velocity that telemetry carries now, (N, 3) each: the plant's plus the bounded
        noise of ``run.telemetry_noise``, the same for every message of this instant."""
        f = self.fleet
        if not self._noise.any():
            return f.position, f.velocity
        if self._sent_at is None or self._sent_at[0] != self.time_us:
            rng = np.random.default_rng([self._seed, 0x7E1E, self.time_us])
            draw = rng.uniform(-1.0, 1.0, (2, f.size, 3)) * self._noise[:, None, :]
            self._sent_at = (self.time_us, f.position + draw[0], f.velocity + draw[1])
        return self._sent_at[1], self._sent_at[2]

    def _speeds(self, indices: list[int]) -> list[float]:
        """True speed now of the vehicles ``indices``, without the rest of their state (as :meth:`receive`
        takes one vehicle's)."""
        return [math.hypot(*v) for v in self.fleet.velocity[indices].tolist()]

    def _states(self, indices=None) -> list[VehicleState]:
        """The telemetry state now of the vehicles ``indices`` (default: all).

        The fleet's arrays are computed once for all vehicles (as the
        vectorised dynamics give them) and handed out as plain floats.
        """
        f = self.fleet
        rows = np.arange(f.size) if indices is None else np.asarray(indices, dtype=int)
        speed, course, flight_path = (x[rows].tolist() for x in f.flight_path())
        disturbance = f.disturbance()[rows].tolist()
        throttle = (f.throttle if _flies_attitude(f) else f.thrust / self.thrust_scale)[rows].tolist()
        bank = f.bank[rows].tolist()
        sent_position, sent_velocity = self.sent_state()
        position, velocity = sent_position[rows].tolist(), sent_velocity[rows].tolist()
        armed = [self.vehicles[i].armed for i in rows.tolist()]  # live: a command may have just changed it
        t = self.time_us
        rows_of = zip(position, velocity, speed, course, flight_path, bank, throttle, disturbance, armed)
        if _flies_attitude(f):  # the body's own attitude, at its angle of attack
            rows_of = (row + (body,) for row, body in zip(rows_of, zip(*(x[rows].tolist() for x in f.body_euler()))))
        return [VehicleState(t, *row) for row in rows_of]  # the vectors as lists of 3 floats

    # -- telemetry ---------------------------------------------------------------------------
    def _emit(self, due: np.ndarray) -> None:
        """Send what ``due`` (vehicles x STREAMS) marks, each vehicle's messages in STREAMS order.

        Each stream is packed for all its due vehicles at once (LOCAL_POSITION_NED
        and DEBUG_VECT, the streams at the control rate, straight from the
        fleet's arrays; GLOBAL_POSITION_INT, ATTITUDE, ATTITUDE_QUATERNION and
        VFR_HUD built in numpy from :data:`mavwire.NUMPY_ROWS` vehicles on); a
        vehicle that signs, and HEARTBEAT, go one by one.  The per-vehicle state
        is taken once, for the vehicles whose encoder needs it.
        """
        together = _FLEET & ((due & ~self._alone).sum(axis=0) >= mavwire.NUMPY_ROWS)  # streams built in numpy
        state_of = due & self._needs_state
        state_of[:, together] &= self._alone[:, together]
        rows = np.flatnonzero(state_of.any(axis=1))
        states = dict(zip(rows.tolist(), self._states(rows))) if len(rows) else {}
        arrays = encoder = None
        for k in np.flatnonzero(due.any(axis=0)).tolist():
            name, rows = STREAMS[k], np.flatnonzero(due[:, k])
            alone = self._alone[rows, k]
            batch = rows[~alone]
            if k in _VECTOR and len(batch):
                if arrays is None:
                    arrays = *self.sent_state(), self.fleet.disturbance()
                self._emit_vector(name, batch, *arrays)
            elif together[k]:
                encoder = encoder or self._fleet_encoder()
                self._emit_fleet(name, batch, encoder)
            elif len(batch):
                self._emit_rows(name, batch.tolist(), states)
            for i in rows[alone].tolist():
                self.vehicles[i].emit(name, states.get(i))

    def _emit_rows(self, name: str, rows: list[int], states: dict) -> None:
        """One stream for the vehicles ``rows``: each vehicle's own fields, packed together."""
        cls, vehicles = STREAM_CLASSES[name], [self.vehicles[i] for i in rows]
        values = [mavwire.wire_values(cls, v.encoder.fields(name, states[i])) for v, i in zip(vehicles, rows)]
        packets = _PACKERS[name].pack_rows([v.mav.seq for v in vehicles], [v.sysid for v in vehicles], COMPONENT_ID,
                                           values)
        Px4Vehicle.emit_all(vehicles, packets)

    def _fleet_encoder(self) -> FleetEncoder:
        """The fleet's telemetry state now, as :meth:`_states` takes it, for :class:`FleetEncoder`."""
        f = self.fleet
        speed, course, flight_path = f.flight_path()
        throttle = f.throttle if _flies_attitude(f) else f.thrust / self.thrust_scale
        body = np.column_stack(f.body_euler()) if _flies_attitude(f) else None
        return FleetEncoder(self._home, self.time_us, *self.sent_state(), speed, course, flight_path, f.bank,
                            throttle, body)

    def _emit_fleet(self, name: str, rows: np.ndarray, encoder: FleetEncoder) -> None:
        """One of :data:`plant_sim.telemetry.FLEET_STREAMS` for the vehicles ``rows``, built and packed for all
        at once: each vehicle's encoder's bytes."""
        vehicles = [self.vehicles[i] for i in rows.tolist()]
        fields = encoder.fields(name, rows, [v.encoder for v in vehicles])
        columns = mavwire.wire_values(STREAM_CLASSES[name], fields)
        packets = _PACKERS[name].pack([v.mav.seq for v in vehicles], self._sysid[rows], COMPONENT_ID, columns)
        Px4Vehicle.emit_all(vehicles, packets)

    def _emit_vector(self, name: str, rows: np.ndarray, position, velocity, disturbance) -> None:
        """A control-rate stream for the vehicles ``rows`` from the fleet's arrays; TelemetryEncoder's bytes."""
        vehicles = [self.vehicles[i] for i in rows.tolist()]
        seq, packer = [v.mav.seq for v in vehicles], _PACKERS[name]
        pos, vel, dist = position[rows], velocity[rows], disturbance[rows]
        if len(rows) < mavwire.NUMPY_ROWS:  # a few vehicles: plain floats, one struct call each
            values = [_vector_values(name, self.time_us, *vehicle)
                      for vehicle in zip(pos.tolist(), vel.tolist(), dist.tolist())]
            packets = packer.pack_rows(seq, [v.sysid for v in vehicles], COMPONENT_ID, values)
        else:  # columns of arrays
            columns = _vector_values(name, self.time_us, pos.T, vel.T, dist.T)
            packets = packer.pack(seq, self._sysid[rows], COMPONENT_ID, columns)
        Px4Vehicle.emit_all(vehicles, packets)


def _vector_values(name: str, time_us: int, position, velocity, disturbance) -> tuple:
    """The payload (wire order) of a control-rate stream from ENU position, velocity and disturbance: one
    vehicle's (3 floats each), or many vehicles' (3 arrays each, giving columns)."""
    if name == "LOCAL_POSITION_NED":
        (east, north, up), (ve, vn, vu) = position, velocity
        return time_us // 1000, north, east, -up, vn, ve, -vu
    east, north, up = disturbance  # DEBUG_VECT "DIST", the true disturbance in NED
    return time_us, north, east, -up, b"DIST"
