"""The runner's transport over MAVLink, in lockstep or in real time.

Lockstep: the peer is the embedded emulator behind in-memory byte pipes;
``advance`` steps it by exactly one control period and the simulated clock
with it.  Real time: the peers are external vehicles (``plant-sim``, PX4
SITL, aircraft); ``advance`` waits for the next period while it services the
link.  Everything else, and every byte on the wire, is the same.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from mission import Mission

from ..control.model import Allocation
from ..transport import Telemetry
from . import setpoint
from .enums import MAIN_AUTO, MAIN_OFFBOARD, SUB_LOITER
from .errors import LinkError
from .network import Tlog, UrlConnection
from .vehicles import Link

CONNECT_TIMEOUT_S = 10.0
LATENCY_MARGIN_S = 0.005
"""Real time: what the uplink may add to a set-point's delay beyond what the ground station sees."""
STALE_WAIT_S = 0.5
"""Real time: how long a step waits for every vehicle's next sample before it goes on without."""
PRESTREAM_S = 1.0
"""Set-points stream this long before the switch to OFFBOARD (PX4 refuses OFFBOARD without a stream)."""
MSG_LOCAL_POSITION_NED = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_DEBUG_VECT = mavlink.MAVLINK_MSG_ID_DEBUG_VECT
CUSTOM_MODE = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class SimClock:
    """Simulated seconds, moved on by the lockstep transport only."""

    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class MavlinkTransport:
    """Fly a mission's vehicles through a :class:`Link`.

    Parameters
    ----------
    tlog : Tlog, optional
        The log the connections write to; closed with the transport.
    step_plant : callable, optional
        Lockstep only: advance the emulated vehicles by ``dt`` seconds.
        Without it the transport runs in real time.
    connect_timeout_s : float
        How long to wait for every vehicle's heartbeat and position.
    """

    def __init__(self, mission: Mission, link: Link, step_plant: Callable[[float], None] | None = None,
                 sim_clock: SimClock | None = None, tlog: Tlog | None = None,
                 connect_timeout_s: float = CONNECT_TIMEOUT_S):
        self.mission, self.link, self.tlog = mission, link, tlog
        self.realtime = step_plant is None
        self._step_plant, self._sim = step_plant, sim_clock
        self.period = 1.0 / mission.run.control_rate_hz
        self.scales = setpoint.SetpointScales.of(mission)
        self.sysids = list(link.order)
        self._origin = link.clock()
        self._ticks = 0
        self._speed = np.zeros(len(self.sysids))
        self._last: setpoint.Setpoints | None = None
        self._used_ms: dict[int, int | None] = {}  # real time: the time_boot_ms of the states in use
        self._origin_us: dict[int, int] | None = None  # real time: each vehicle's sample time (us) at mission time 0
        self.engaged = False
        self.last_delay: tuple[float, float] | None = None
        """How long after its sample the last command takes effect, bounds in s; None in lockstep (at once)."""
        self._delays: list[float] = []
        link.wait_for_vehicles(connect_timeout_s)
        interval_us = round(1e6 * self.period)
        link.require(self.sysids, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [MSG_LOCAL_POSITION_NED, interval_us],
                     "LOCAL_POSITION_NED at the control rate")
        link.command_all(self.sysids, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [MSG_DEBUG_VECT, interval_us])  # emulators

    @property
    def events(self) -> list[tuple[float, str]]:
        """What the link reported, with mission time."""
        return [(t - self._origin, text) for t, text in self.link.events]

    def now(self) -> float:
        """Mission time on the ground station's clock, s."""
        return self.link.clock() - self._origin

    def read_states(self) -> Telemetry:
        """The newest state of every vehicle, in the ENU control frame.

        Lockstep: the state of this tick, exactly.  Real time: waits (at most
        STALE_WAIT_S, or 10 periods) until every heard vehicle has sent a
        position newer than the last one used, with its DIST truth where it
        sends one, and stamps the states with the vehicles' own clock, on
        which they sample at the control rate.  The loop is thus paced by the
        vehicles' telemetry.
        """
        vs = [self.link.vehicles[s] for s in self.sysids]
        if self.realtime:
            t = self._await_fresh(vs)
        else:
            self.link.poll()
            t = self._ticks * self.period
            due = self._ticks * round(1e6 * self.period) // 1000  # the emulator's clock is whole microseconds
            stale = [v.name for v in vs if v.state_boot_ms != due]
            if stale:
                raise LinkError(f"lockstep: no position of time {due} ms from {', '.join(stale)}")
        position = np.array([v.position for v in vs])
        velocity = np.array([v.velocity for v in vs])
        dist = None if any(v.disturbance is None for v in vs) else np.array([v.disturbance for v in vs])
        self._speed = np.linalg.norm(velocity, axis=1)
        return Telemetry(time=t, position=position, velocity=velocity, disturbance=dist)

    def _await_fresh(self, vs) -> float:
        if not self.engaged:
            self.link.poll()
            return self.now()
        used = self._used_ms

        def fresh(v):
            return v.state_boot_ms != used[v.sysid] and v.sample_complete()
        self.link.wait(lambda: all(fresh(v) for v in vs if not v.lost), min(STALE_WAIT_S, 10 * self.period))
        new = [v for v in vs if fresh(v)]
        self._used_ms = {v.sysid: v.state_boot_ms for v in vs}
        if self._origin_us is None:  # the first states after arming are mission time 0
            self._origin_us = {v.sysid: v.sample_us() for v in vs}
            self._origin = self.link.clock()
            return 0.0
        if not new:  # nothing new for a long while: the vehicles' time now, extrapolated from their last states
            now = self.link.clock()
            return float(np.median([(v.sample_us() - self._origin_us[v.sysid]) * 1e-6 + now - v.state_at
                                    for v in vs]))
        return float(np.median([(v.sample_us() - self._origin_us[v.sysid]) * 1e-6 for v in new]))

    def send_commands(self, command: Allocation, chi: np.ndarray, gamma: np.ndarray) -> Allocation:
        self._last = setpoint.encode(command, chi, gamma, self._speed, self.scales)
        before = self.link.clock()
        self._send_last()
        if self.realtime and self.engaged:
            self.last_delay = self._delay_since_samples(before, self.link.clock())
            if self.last_delay is not None:
                self._delays.append(self.last_delay[0])
        return setpoint.held(self._last, self._speed, self.scales)

    def _delay_since_samples(self, sent_from: float, sent_to: float) -> tuple[float, float] | None:
        """Bounds on how long after their samples the set-points just sent take effect, s.

        A vehicle's sample time on this clock is its own time plus an offset,
        estimated as the least arrival lag seen recently (the lag of the
        fastest packet); the uplink adds at most LATENCY_MARGIN_S.
        """
        lo, hi = [], []
        for sysid in self.sysids:
            v = self.link.vehicles[sysid]
            if not v.lags or v.lost:
                continue
            sampled = v.sample_us() * 1e-6 + min(v.lags)
            lo.append(sent_from - sampled)
            hi.append(sent_to - sampled + LATENCY_MARGIN_S)
        return (max(0.0, min(lo)), max(hi)) if lo else None

    def _send_last(self) -> None:
        ms = int(1e3 * (self.link.clock() - self._origin)) if self.realtime else round(1e3 * self._ticks * self.period)
        for i, sysid in enumerate(self.sysids):
            self.link.send(sysid, setpoint.message(self._last, i, sysid, ms))

    def engage(self) -> bool:
        """After the first set-points: stream them (real time), switch every vehicle to OFFBOARD, arm it.

        Returns True in real time: the vehicles flew on meanwhile, and mission time starts again at 0.
        """
        if self.realtime:
            for k in range(1, round(PRESTREAM_S / self.period) + 1):
                self._wait_until(self._origin + k * self.period)
                self._send_last()
        self.link.require(self.sysids, mavlink.MAV_CMD_DO_SET_MODE, [CUSTOM_MODE, MAIN_OFFBOARD, 0], "OFFBOARD")
        self.link.require(self.sysids, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1], "arming")  # together: one start
        self.engaged = True
        if self.realtime:
            self._ticks = 0
            self._used_ms = {s: self.link.vehicles[s].state_boot_ms for s in self.sysids}  # from before arming
        return self.realtime

    def advance(self, dt: float) -> None:
        self._ticks += 1
        if self.realtime:  # read_states() then waits for the vehicles' next samples
            self._wait_until(self._origin + (self._ticks - 0.25) * self.period)
            return
        self._step_plant(dt)
        self._sim.t = self._origin + self._ticks * self.period
        self.link.service()

    def _wait_until(self, deadline: float) -> None:
        """Service the link until the wall clock reaches ``deadline``."""
        for _ in range(10_000):
            self.link.service()
            left = deadline - self.link.clock()
            if left <= 0:
                return
            self.link.sleep(left)

    def summary(self) -> dict:
        """How the flight went over the link, for metrics.json and the report."""
        delays = np.array(self._delays) * 1e3
        return {
            "mode": "real time" if self.realtime else "lockstep",
            "connections": [c.name for c in self.link.connections],
            "packets_logged": self.tlog.packets if self.tlog is not None else None,
            "setpoint_delay_ms": {"p50": round(float(np.percentile(delays, 50)), 3),
                                  "p99": round(float(np.percentile(delays, 99)), 3),
                                  "max": round(float(delays.max()), 3)} if len(delays) else None,
            "vehicles_lost": sorted(v.name for v in self.link.vehicles.values() if v.lost),
        }

    def hold(self) -> list[str]:
        """Switch every vehicle that is still heard to HOLD; return the problems (never raises)."""
        problems = []
        for sysid in self.sysids:
            v = self.link.vehicles[sysid]
            if v.lost or v.heartbeat_at is None:
                problems.append(f"{v.name} (sysid {sysid}) is lost: it could not be sent to HOLD")
                continue
            try:
                self.link.require(sysid, mavlink.MAV_CMD_DO_SET_MODE, [CUSTOM_MODE, MAIN_AUTO, SUB_LOITER], "HOLD")
            except LinkError as exc:
                problems.append(str(exc))
        return problems

    def close(self) -> None:
        """HOLD for every vehicle that flew, then close the connections."""
        try:
            if self.engaged:
                problems = self.hold()
                for text in problems or ["vehicles sent to HOLD"]:
                    self.link.event(text)
        finally:
            self.link.close()
            if self.tlog is not None:
                self.tlog.close()


def connect(mission: Mission, urls: list[str], tlog_path=None, on_event: Callable[[str], None] | None = None,
            connect_timeout_s: float = CONNECT_TIMEOUT_S) -> MavlinkTransport:
    """A real-time transport to external vehicles over the given connection URLs."""
    tlog = Tlog(tlog_path) if tlog_path is not None else None
    conns = []
    try:
        conns = [UrlConnection(url, tlog) for url in urls]
        link = Link(conns, [(v.id, v.label) for v in mission.vehicles], on_event=on_event)
        return MavlinkTransport(mission, link, tlog=tlog, connect_timeout_s=connect_timeout_s)
    except BaseException:
        for c in conns:
            c.close()
        if tlog is not None:
            tlog.close()
        raise
