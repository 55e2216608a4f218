"""The vehicles on the ground station's connections: heartbeats, modes, commands and state.

:class:`Link` routes every received message by system id to a
:class:`VehicleStatus`, turns telemetry into state in the ENU control frame
(SI units), sends the ground station's own HEARTBEAT (type GCS) at 1 Hz,
marks a vehicle lost after 3 s without a heartbeat, and sends commands that
wait for their COMMAND_ACK, retry and time out.

Time comes from an injected clock, so a lockstep run keeps its simulated
time; every wait is bounded in count as well as in time.
"""

from __future__ import annotations

import math
import select
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from operator import attrgetter, itemgetter

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

import mavwire

from . import frames
from .enums import AUTOPILOT_COMPONENT_ID, RESULT_NAMES, px4_mode_name
from .errors import LinkError
from .network import Connection

TRUTH_WINDOW = 64
"""DIST samples kept per vehicle to pair with a state that arrives after them (reordering, latency)."""
REBOOT_BACKWARDS_MS = 10_000
"""A state this much older than the newest is a rebooted vehicle, not a late packet."""
LAG_WINDOW = 250
"""Samples over which a vehicle's clock offset is taken as its least arrival lag (5 s at 50 Hz)."""
_ENU_SIGNS = np.array([1.0, 1.0, -1.0, 1.0, 1.0, -1.0])
"""NED (north, east, down) -> ENU, after the swap of the first two: the sign of each component."""
_DIST = np.frombuffer(b"DIST\x00", dtype=np.uint8)
HEARTBEAT_LOST_S = 3.0
"""A vehicle without a heartbeat for this long is lost (MAVSDK and QGroundControl use 3 s too)."""
POLL_INTERVAL_S = 0.005
WAKES_PER_POLL_INTERVAL = 20
"""A wait wakes for every packet; it gives up after this many wakes per poll interval of its timeout
(the bound that ends a wait whose clock does not move, as in lockstep)."""


@dataclass
class VehicleStatus:
    """What the ground station knows of one vehicle."""

    sysid: int
    name: str
    connection: Connection | None = None
    """Where its heartbeat came from; set-points and commands go there."""
    heartbeat_at: float | None = None
    """Link time of the last heartbeat, s."""
    mode: str = "UNKNOWN"
    armed: bool = False
    lost: bool = False
    position: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    """ENU, m, from LOCAL_POSITION_NED."""
    velocity: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    """ENU, m/s."""
    state_boot_ms: int | None = None
    """The vehicle's time_boot_ms of that state."""
    state_at: float | None = None
    """Link time when that state arrived, s."""
    sample_at: float | None = None
    """Link time when the last message of that state's sample (its position or its DIST) arrived, s."""
    disturbance: np.ndarray | None = None
    """ENU, m/s^2, the true disturbance from DEBUG_VECT 'DIST' (emulators only)."""
    disturbance_us: int | None = None
    """The vehicle's time of that disturbance, us."""
    acks: dict[int, int] = field(default_factory=dict)
    """Command id -> the last MAV_RESULT received."""
    messages: list[str] = field(default_factory=list)
    """STATUSTEXTs received."""
    lags: deque = field(default_factory=lambda: deque(maxlen=LAG_WINDOW))
    """Recent arrival lags of complete samples (link time - the vehicle's sample time), s (:meth:`add_lag`)."""
    least_lag: float = math.inf
    """``min(lags)``, kept up to date by :meth:`add_lag` (read twice a tick for every vehicle)."""
    lag_minima: deque = field(default_factory=deque, repr=False)
    """(count, lag) of the lags in :attr:`lags` that no later one undercuts, oldest first: the first is the least."""
    lag_count: int = 0
    """Lags appended so far."""
    truth: dict[int, tuple[int, np.ndarray]] = field(default_factory=dict)
    """Recent DIST samples by their time in ms: (us, ENU disturbance)."""
    truth_newest: int = 0
    """The latest time in :attr:`truth`, ms."""
    truth_in_order: bool = True
    """Every sample in :attr:`truth` came after the ones before it in time: the first key is the oldest."""
    ignored_states: int = 0
    """Positions dropped as older than, or the same as, the newest (late, reordered or duplicated packets)."""
    resync: bool = False
    """Accept the next position whatever its time (after the vehicle was lost)."""

    def add_lag(self, lag: float) -> None:
        """Append to :attr:`lags` and keep :attr:`least_lag`: the window's minimum from :attr:`lag_minima`, which
        holds, oldest first, each lag that no later one is at or below (so its first is the least)."""
        self.lags.append(lag)
        minima, count = self.lag_minima, self.lag_count
        while minima and minima[-1][1] >= lag:
            minima.pop()
        minima.append((count, lag))
        if minima[0][0] <= count - self.lags.maxlen:  # the oldest has left the window
            minima.popleft()
        self.lag_count = count + 1
        self.least_lag = minima[0][1]

    def sample_complete(self) -> bool:
        """Whether the truth (DIST), where the vehicle sends it, for the state's instant has arrived."""
        return self.disturbance_us is None or self.state_boot_ms in self.truth

    def sample_us(self) -> int:
        """The vehicle's time of its state, us: DIST's microseconds where they match, else time_boot_ms."""
        hit = self.truth.get(self.state_boot_ms)
        return hit[0] if hit is not None else 1000 * self.state_boot_ms

    def state_truth(self) -> np.ndarray | None:
        """The true disturbance at the state's instant (NaN if its DIST is missing), or None without DIST."""
        if self.disturbance_us is None:
            return None
        hit = self.truth.get(self.state_boot_ms)
        return hit[1] if hit is not None else np.full(3, np.nan)


def samples(vehicles: Sequence[VehicleStatus]) -> tuple[list[int], list, list, list | None]:
    """Each vehicle's :meth:`~VehicleStatus.sample_us`, position, velocity and :meth:`~VehicleStatus.state_truth`,
    in one pass (the truth None if some vehicle sends no DIST)."""
    us, position, velocity, truth = [], [], [], []
    complete = True
    for v in vehicles:
        hit = v.truth.get(v.state_boot_ms)
        position.append(v.position)
        velocity.append(v.velocity)
        us.append(hit[0] if hit is not None else 1000 * v.state_boot_ms)
        if v.disturbance_us is None:
            complete = False
        elif complete:
            truth.append(hit[1] if hit is not None else np.full(3, np.nan))
    return us, position, velocity, truth if complete else None


_FAULTS = attrgetter("faults")
_KIND = itemgetter(1)
"""An event's message id (:attr:`mavwire.Batch.events`)."""
_LOCAL_POSITION_NED, _DEBUG_VECT = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_DEBUG_VECT
_HEARTBEAT = (mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3)
"""The ground station's HEARTBEAT: type GCS, no autopilot, active, MAVLink version 3."""
_HEARTBEAT_PACKER = mavwire.RowPacker(mavlink.MAVLink_heartbeat_message)
_HEARTBEAT_COLUMNS = mavwire.wire_values(mavlink.MAVLink_heartbeat_message, _HEARTBEAT)


def _faulty(conns: Sequence[Connection]) -> bool:
    """Whether injected faults act on any of ``conns`` now (``Connection.faulty``; each fault model asked once)."""
    models = set(map(_FAULTS, conns))
    models.discard(None)
    return any(model.active for model in models)


def _text(field) -> str:
    """A MAVLink char[] field as str, without its padding (pymavlink gives str or bytes)."""
    if isinstance(field, str):
        return field.rstrip("\x00")
    return bytes(field).rstrip(b"\x00").decode(errors="replace")


class Link:
    """All vehicles of a mission over one or more connections.

    Parameters
    ----------
    connections : sequence of Connection
    vehicles : sequence of (sysid, name)
    clock : callable
        Seconds; ``time.monotonic`` for real time, the simulated time in lockstep.
    sleep : callable, optional
        How a wait passes up to the given seconds: by default it blocks in
        ``select`` on the connections, waking as soon as a packet arrives; a
        no-op in lockstep, where the peer answers at once.
    on_event : callable, optional
        Called with each event line (vehicle lost, regained, warnings).
    """

    def __init__(self, connections: Sequence[Connection], vehicles: Sequence[tuple[int, str]],
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] | None = None,
                 on_event: Callable[[str], None] | None = None):
        for sysid, name in vehicles:
            if not 1 <= sysid <= 255:
                raise LinkError(f"{name}: MAVLink system ids are 1..255, not {sysid}")
        self.connections = list(connections)
        self.vehicles = {sysid: VehicleStatus(sysid, name) for sysid, name in vehicles}
        self.order = [sysid for sysid, _ in vehicles]
        self.clock, self.sleep = clock, sleep or self._block
        self.on_event = on_event
        self.events: list[tuple[float, str]] = []
        self.rejected: Counter = Counter()
        """Telemetry refused by content: ``non_finite`` (a NaN or inf position, velocity or DIST; the
        previous state stands, and an unknown state stays NaN)."""
        self._next_heartbeat = -np.inf
        self._oldest_heartbeat = math.inf
        """At most the earliest heartbeat time of the vehicles not lost (a newer heartbeat leaves it low until
        :meth:`service` next looks at every vehicle): while no vehicle's heartbeat is older than the loss timeout,
        none is."""
        self._fds = [c.fileno() for c in self.connections]
        """Each connection's descriptor (None: nothing to wait on), fixed once it is open."""
        self._poll_set = select.poll()
        """One poll set over the descriptors, for every wait and every zero-timeout readiness check."""
        for fd in self._fds:
            if fd is not None:
                self._poll_set.register(fd, select.POLLIN)
        self._pollable = any(fd is not None for fd in self._fds)
        """Some connection has a descriptor: readiness is one zero-timeout poll."""
        self._waitable = bool(self._fds) and None not in self._fds
        """Every connection has one: a wait can block in poll, woken by the first packet."""
        self._handlers = {
            "HEARTBEAT": self._on_heartbeat, "LOCAL_POSITION_NED": self._on_local_position,
            "DEBUG_VECT": self._on_debug_vect, "COMMAND_ACK": self._on_ack, "STATUSTEXT": self._on_statustext,
        }
        self._handled_ids = {getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in self._handlers}
        self._columns = {mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position_columns,
                         mavlink.MAVLINK_MSG_ID_DEBUG_VECT: self._debug_vect_columns}
        """Telemetry taken from a fleet parse's columns: message id -> (sysid per row, handler, its arguments per row)."""

    def _block(self, seconds: float) -> None:
        """Wait up to ``seconds`` for a packet on any connection."""
        if self._waitable:
            self._poll_set.poll(1e3 * max(0.0, seconds))
        else:
            time.sleep(max(0.0, seconds))

    def _ready(self) -> list[Connection]:
        """The connections worth reading: a socket with data (one zero-timeout poll, not a read per socket),
        and every connection without a descriptor or whose fault model may have packets due."""
        ready = {fd for fd, _ in self._poll_set.poll(0)} if self._pollable else set()
        return [c for c, fd in zip(self.connections, self._fds)
                if fd is None or fd in ready or (c.faults is not None and c.faults.active)]

    # -- receiving ---------------------------------------------------------------------
    def poll(self) -> None:
        """Take everything waiting on every connection, in order.

        The connections without injected faults are read together and parsed
        fleet-wide (:func:`mavwire.parse_fleet`): each message type's frames
        from all of them decoded at once, the telemetry taken from the
        columns (:meth:`_fleet`); a connection under faults hands its
        messages through its fault model (``Connection.receive``).
        """
        ready = self._ready()
        if not _faulty(ready):
            self._fleet(ready)
            return
        run: list[Connection] = []
        for conn in ready:
            if conn.faulty:
                self._fleet(run)
                run = []
                for msg in conn.receive():
                    self._dispatch(msg, conn)
            else:
                run.append(conn)
        self._fleet(run)

    def _dispatch(self, msg, conn: Connection) -> None:
        vehicle = self.vehicles.get(msg.get_srcSystem())
        handler = self._handlers.get(msg.get_type())
        if vehicle is not None and handler is not None:
            handler(vehicle, msg, conn)

    def _fleet(self, conns: list[Connection]) -> None:
        """Read and handle the connections ``conns`` together; what each receives is logged as
        ``Connection.receive`` logs it."""
        read_many = conns[0].read_many if conns else None
        if read_many is not None and all(c.read_many is read_many for c in conns):  # pipes that share a reader
            waiting = read_many([c.key for c in conns])
        else:
            waiting = [conn.read_chunks() for conn in conns]
        arrived = [(conn, got) for conn, got in zip(conns, waiting) if got]
        if not arrived:
            return
        chunks = [(conn._parser, data) for conn, got in arrived for data in got]
        owner = [conn for conn, got in arrived for _ in got]
        batch = mavwire.parse_fleet(chunks, lambda c, data: owner[c].parse_rest(data))
        plans: dict[int, tuple | bool] = {}
        """Message id -> its telemetry columns (:attr:`_columns`), True for a message read whole (HEARTBEAT,
        COMMAND_ACK, ...), False for one nobody handles."""
        for kind, rows in batch.rows.items():
            prepare = self._columns.get(kind)
            plans[kind] = prepare(rows) if prepare is not None else kind in self._handled_ids
        logged = any(conn.tlog is not None for conn in conns)
        if not logged and self._samples(batch, plans):
            return
        vehicles, rows_of = self.vehicles, batch.rows
        for c, kind, x in batch.events:
            if kind < 0:
                conn = owner[c]
                if conn.tlog is not None:
                    conn.tlog.write(x.get_msgbuf())
                self._dispatch(x, conn)
                continue
            if logged and owner[c].tlog is not None:
                owner[c].tlog.write(rows_of[kind].frames[x])
            plan = plans[kind]
            if plan is True:
                self._dispatch(rows_of[kind].message(x), owner[c])
            elif plan is not False:
                sysids, handler, arguments = plan
                vehicle = vehicles.get(sysids[x])
                if vehicle is not None:
                    handler(vehicle, *arguments[x])

    def _samples(self, batch: mavwire.Batch, plans: dict) -> bool:
        """Handle the usual batch, each vehicle's sample (a LOCAL_POSITION_NED and right after it its DEBUG_VECT,
        in chunks of their own, as the emulator's pipes carry them, or in one, as a UDP datagram does) and
        telemetry nobody reads, pair by pair instead of event by event; False (nothing done) for any other batch.

        The pairs are taken in the event loop's order.  A pair that is the
        vehicle's next sample in every respect (finite, named DIST, of the
        position's instant, newer than the state and every DIST held, the
        vehicle neither resyncing nor new to DIST) is stored here as
        :meth:`_local_position` and :meth:`_debug_vect` store it, reading the
        clock as often and in the same order; any other goes to them.
        """
        rows = batch.rows
        lpn, dv = rows.get(_LOCAL_POSITION_NED), rows.get(_DEBUG_VECT)
        if lpn is None or dv is None or len(lpn) != len(dv) or True in plans.values():
            return False  # a message read whole (HEARTBEAT, COMMAND_ACK, ...)
        if len(batch.events) != sum(map(len, rows.values())):
            return False  # pymavlink's messages among them
        systems = lpn.system.tolist()
        if systems != dv.system.tolist():
            return False
        kinds = np.fromiter(map(_KIND, batch.events), dtype=np.int64, count=len(batch.events))
        order = np.empty(2 * len(lpn), dtype=np.int64)
        order[0::2], order[1::2] = np.flatnonzero(kinds == _LOCAL_POSITION_NED), np.flatnonzero(kinds == _DEBUG_VECT)
        if not (np.diff(order) > 0).all():
            return False  # not each vehicle's position and then its DIST, one pair after the other
        _, on_position, positions = plans[_LOCAL_POSITION_NED]
        _, on_dist, dists = plans[_DEBUG_VECT]
        vehicles, clock = self.vehicles, self.clock
        for sysid, position, dist in zip(systems, positions, dists):
            v = vehicles.get(sysid)
            if v is None:
                continue
            t, finite, xyz, uvw = position
            named, us, fine, d = dist
            newest, truth = v.state_boot_ms, v.truth
            if not (finite and named and fine and us // 1000 == t and newest is not None and t > newest
                    and not v.resync and truth and t > v.truth_newest and v.disturbance_us is not None):
                on_position(v, *position)
                on_dist(v, *dist)
                continue
            # The usual next sample, in order: what the two handlers do with it, their tests taken above.
            v.position, v.velocity = xyz, uvw
            v.state_boot_ms, v.state_at = t, clock()
            v.disturbance, v.disturbance_us = d, us
            v.truth_newest = t
            truth[t] = (us, d)
            if len(truth) > TRUTH_WINDOW:
                del truth[next(iter(truth)) if v.truth_in_order else min(truth)]
            v.add_lag(v.state_at - us * 1e-6)
            v.sample_at = clock()
        return True

    def _local_position_columns(self, rows: mavwire.Rows) -> tuple:
        f = rows.fields
        ned = np.column_stack([f[k] for k in ("x", "y", "z", "vx", "vy", "vz")]).astype(float)
        enu = ned[:, [1, 0, 2, 4, 3, 5]] * _ENU_SIGNS
        return rows.system.tolist(), self._local_position, list(zip(
            f["time_boot_ms"].tolist(), np.isfinite(ned).all(axis=1).tolist(), enu[:, :3], enu[:, 3:]))

    def _debug_vect_columns(self, rows: mavwire.Rows) -> tuple:
        f = rows.fields
        name = np.ascontiguousarray(f["name"]).view(np.uint8).reshape(len(rows), -1)
        dist = (name[:, :5] == _DIST).all(axis=1)  # the text up to its first NUL is "DIST", as pymavlink reads it
        ned = np.column_stack([f["x"], f["y"], f["z"]]).astype(float)
        return rows.system.tolist(), self._debug_vect, list(zip(
            dist.tolist(), f["time_usec"].tolist(), np.isfinite(ned).all(axis=1).tolist(), ned[:, [1, 0, 2]] * _ENU_SIGNS[:3]))

    def _on_heartbeat(self, v: VehicleStatus, msg, conn: Connection) -> None:
        if msg.get_srcComponent() != AUTOPILOT_COMPONENT_ID or msg.type == mavlink.MAV_TYPE_GCS:
            return
        v.connection = conn
        if conn.vehicle == 0 and not conn.shared:
            conn.vehicle = v.sysid
        elif conn.vehicle != v.sysid:  # several vehicles on it: broadcasts take no one vehicle's channel
            conn.vehicle, conn.shared = 0, True
        v.heartbeat_at = self.clock()
        if v.heartbeat_at < self._oldest_heartbeat:
            self._oldest_heartbeat = v.heartbeat_at
        px4 = msg.autopilot == mavlink.MAV_AUTOPILOT_PX4
        v.mode = px4_mode_name(msg.custom_mode) if px4 else f"mode {msg.custom_mode}"
        v.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if v.lost:
            v.lost = False
            v.resync = True
            self.event(f"{v.name} (sysid {v.sysid}) is back: heartbeat received")

    def _on_local_position(self, v: VehicleStatus, msg, conn) -> None:
        self._local_position(v, msg.time_boot_ms, all(map(math.isfinite, (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))),
                             frames.enu_of_ned(msg.x, msg.y, msg.z), frames.enu_of_ned(msg.vx, msg.vy, msg.vz))

    def _local_position(self, v: VehicleStatus, time_boot_ms: int, finite: bool, position: np.ndarray,
                        velocity: np.ndarray) -> None:
        """LOCAL_POSITION_NED, its position and velocity in ENU."""
        if not finite:
            self.rejected["non_finite"] += 1
            return
        newest = v.state_boot_ms
        if newest is not None and not v.resync and newest - REBOOT_BACKWARDS_MS < time_boot_ms <= newest:
            v.ignored_states += 1  # the freshest state stands
            return
        v.resync = False
        v.position, v.velocity = position, velocity
        v.state_boot_ms, v.state_at = time_boot_ms, self.clock()
        if v.disturbance_us is None:  # a vehicle without the DIST stream: the sample is complete
            v.sample_at = v.state_at
            v.add_lag(v.state_at - v.sample_us() * 1e-6)
        elif time_boot_ms in v.truth:  # its DIST came first (v.sample_complete())
            v.sample_at = v.state_at

    def _on_debug_vect(self, v: VehicleStatus, msg, conn) -> None:
        self._debug_vect(v, _text(msg.name) == "DIST", msg.time_usec, all(map(math.isfinite, (msg.x, msg.y, msg.z))),
                         frames.enu_of_ned(msg.x, msg.y, msg.z))

    def _debug_vect(self, v: VehicleStatus, dist: bool, time_usec: int, finite: bool, disturbance: np.ndarray) -> None:
        """DEBUG_VECT: the true disturbance where it is named DIST, in ENU."""
        if not dist:
            return
        if not finite:
            self.rejected["non_finite"] += 1
            return
        v.disturbance = disturbance
        v.disturbance_us = time_usec
        ms = time_usec // 1000
        truth = v.truth
        if ms not in truth:
            if not truth:
                v.truth_newest = ms
            elif ms < v.truth_newest:
                v.truth_in_order = False
            else:
                v.truth_newest = ms
        truth[ms] = (time_usec, disturbance)
        if len(truth) > TRUTH_WINDOW:  # the oldest: while they came in order, the first key
            del truth[next(iter(truth)) if v.truth_in_order else min(truth)]
        if v.state_boot_ms == ms and v.state_at is not None:
            v.add_lag(v.state_at - time_usec * 1e-6)  # v.sample_us(): this DIST's microseconds
            v.sample_at = self.clock()

    def _on_ack(self, v: VehicleStatus, msg, conn) -> None:
        v.acks[msg.command] = msg.result

    def _on_statustext(self, v: VehicleStatus, msg, conn) -> None:
        text = _text(msg.text)
        v.messages.append(text)
        if msg.severity <= mavlink.MAV_SEVERITY_WARNING:
            self.event(f"{v.name} (sysid {v.sysid}) says: {text}")

    def event(self, text: str) -> None:
        """Record an event line with the link time, and pass it on."""
        self.events.append((self.clock(), text))
        if self.on_event is not None:
            self.on_event(text)

    # -- housekeeping --------------------------------------------------------------------
    def service(self) -> None:
        """Poll, send the ground station's heartbeat when due, and mark silent vehicles lost."""
        self.poll()
        now = self.clock()
        if now >= self._next_heartbeat:
            if not self._send_packed(self.connections, _HEARTBEAT_PACKER, _HEARTBEAT_COLUMNS):
                hb = mavlink.MAVLink_heartbeat_message(*_HEARTBEAT)
                for conn in self.connections:
                    conn.send(hb)
            self._next_heartbeat = now + 1.0
        if now - self._oldest_heartbeat <= HEARTBEAT_LOST_S:
            return  # nobody silent that long (subtraction is monotonic: the oldest heartbeat is the first to age)
        oldest = math.inf
        for v in self.vehicles.values():
            if not v.lost and v.heartbeat_at is not None:
                if now - v.heartbeat_at > HEARTBEAT_LOST_S:
                    v.lost = True
                    self.event(f"{v.name} (sysid {v.sysid}) lost: no heartbeat for {now - v.heartbeat_at:.1f} s")
                else:
                    oldest = min(oldest, v.heartbeat_at)
        self._oldest_heartbeat = oldest

    def send(self, sysid: int, msg) -> None:
        """To the vehicle's own connection, or to all while it has not been heard."""
        conn = self.vehicles[sysid].connection
        for c in ([conn] if conn is not None else self.connections):
            c.send(msg)

    def send_rows(self, sysids: Sequence[int], packer: mavwire.RowPacker, columns: Sequence,
                  message: Callable[[int], mavlink.MAVLink_message]) -> None:
        """One message of a type to each vehicle ``sysids[i]``, as :meth:`send` of ``message(i)`` would send
        them, packed for all at once from ``columns`` (:meth:`mavwire.RowPacker.pack`; ``columns`` as
        :func:`mavwire.wire_values` gives them).

        Every vehicle must have been heard, and its connection neither sign
        nor be under injected faults; otherwise each goes by :meth:`send`.
        Pipes that share a ``write_many`` take their packets in one call.
        """
        if not self._send_packed([self.vehicles[s].connection for s in sysids], packer, columns):
            for i, sysid in enumerate(sysids):
                self.send(sysid, message(i))

    def _send_packed(self, conns: list[Connection | None], packer: mavwire.RowPacker, columns: Sequence) -> bool:
        """One packet of ``packer``'s type from ``columns`` to each connection ``conns[i]`` (in order, as
        ``Connection.send`` would send it), all packed at once; False, and nothing sent, if some connection is
        None, signs, is under injected faults or does not speak MAVLink 2."""
        mavs = []
        for c in conns:  # c.faulty, c.sent and the rest written out: this runs for every vehicle every tick
            if c is None or c.signing is not None or (c.faults is not None and c.faults.active):
                return False
            mav = c.mav
            if mav.protocol_marker != mavwire.MAGIC_V2:
                return False
            mavs.append(mav)
        seq = []
        for mav in mavs:  # in order: vehicles that share a connection take its numbers one after the other
            q = mav.seq
            seq.append(q)
            mav.seq = (q + 1) % 256
        packets = packer.pack(seq, [m.srcSystem for m in mavs], [m.srcComponent for m in mavs], columns)
        together: dict = {}
        last, items = None, None
        for conn, mav, buf in zip(conns, mavs, packets):
            mav.total_packets_sent += 1  # Connection.sent
            mav.total_bytes_sent += len(buf)
            if conn.tlog is not None:
                conn.tlog.write(buf)
            write_many = conn.write_many
            if write_many is None:
                conn._write_packet(buf)
                continue
            if write_many is not last:
                last, items = write_many, together.setdefault(write_many, [])
            items.append((conn.key, buf))
        for write_many, items in together.items():
            write_many(items)
        return True

    def send_command(self, sysid: int, command: int, params: Sequence[float], confirmation: int = 0) -> None:
        """COMMAND_LONG to one autopilot without waiting: its ACK lands in ``acks`` when it comes."""
        p = list(params) + [0.0] * (7 - len(params))
        self.vehicles[sysid].acks.pop(command, None)
        self.send(sysid, mavlink.MAVLink_command_long_message(sysid, AUTOPILOT_COMPONENT_ID, command, confirmation,
                                                              *p))

    def wait(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        """Service the link until ``condition()`` holds or ``timeout_s`` passes; bounded in polls too."""
        deadline = self.clock() + timeout_s
        for _ in range(WAKES_PER_POLL_INTERVAL * max(1, int(timeout_s / POLL_INTERVAL_S)) + 1):
            self.service()
            if condition():
                return True
            if self.clock() >= deadline:
                break
            self.sleep(min(POLL_INTERVAL_S, deadline - self.clock()))
        return condition()

    def wait_for_vehicles(self, timeout_s: float) -> None:
        """Wait for a heartbeat and a position from every vehicle; LinkError names the missing ones."""
        def ready():
            return all(v.heartbeat_at is not None and v.state_at is not None for v in self.vehicles.values())
        if not self.wait(ready, timeout_s):
            missing = [f"{v.name} (sysid {v.sysid}: {'no heartbeat' if v.heartbeat_at is None else 'no position'})"
                       for v in self.vehicles.values() if v.heartbeat_at is None or v.state_at is None]
            raise LinkError(f"no answer within {timeout_s:g} s from {', '.join(missing)} on "
                            f"{', '.join(c.name for c in self.connections)}")

    # -- commands ------------------------------------------------------------------------
    def command(self, sysid: int, command: int, params: Sequence[float], timeout_s: float = 0.5,
                retries: int = 3) -> int:
        """COMMAND_LONG to one autopilot; wait for its ACK, retrying.  Returns the MAV_RESULT."""
        return self.command_all([sysid], command, params, timeout_s, retries)[sysid]

    def command_all(self, sysids: Sequence[int], command: int, params: Sequence[float], timeout_s: float = 0.5,
                    retries: int = 3) -> dict[int, int]:
        """The same COMMAND_LONG to several autopilots at once; wait for every ACK, retrying the silent.

        Returns the MAV_RESULT per system id.  Raises LinkError naming the
        first vehicle that sent no ACK after ``retries`` repeats.
        """
        results: dict[int, int] = {}
        pending = list(sysids)

        def answered(sysid):
            result = self.vehicles[sysid].acks.get(command, mavlink.MAV_RESULT_IN_PROGRESS)
            return result != mavlink.MAV_RESULT_IN_PROGRESS

        for attempt in range(retries + 1):
            for sysid in pending:
                self.send_command(sysid, command, params, confirmation=attempt)
            self.wait(lambda waiting=pending: all(answered(s) for s in waiting), timeout_s)
            results.update({s: self.vehicles[s].acks[command] for s in pending if answered(s)})
            pending = [s for s in pending if s not in results]
            if not pending:
                return results
        v = self.vehicles[pending[0]]
        name = mavlink.enums["MAV_CMD"][command].name if command in mavlink.enums["MAV_CMD"] else str(command)
        raise LinkError(f"{v.name} (sysid {v.sysid}) did not acknowledge {name} after {retries + 1} tries "
                        f"of {timeout_s:g} s")

    def require(self, sysids: int | Sequence[int], command: int, params: Sequence[float], what: str, **kw) -> None:
        """:meth:`command_all`, raising LinkError unless every vehicle accepts."""
        sysids = [sysids] if isinstance(sysids, int) else list(sysids)
        for sysid, result in self.command_all(sysids, command, params, **kw).items():
            if result != mavlink.MAV_RESULT_ACCEPTED:
                v = self.vehicles[sysid]
                raise LinkError(f"{v.name} (sysid {sysid}) refused {what}: {RESULT_NAMES.get(result, result)}")

    def rejected_packets(self) -> dict[str, int]:
        """What was refused on every connection and by content, by reason (empty: nothing)."""
        total = sum((c.rejected for c in self.connections), Counter(self.rejected))
        return dict(sorted(total.items()))

    def close(self) -> None:
        for conn in self.connections:
            conn.close()
