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
import threadpoolctl
from pymavlink.dialects.v20 import common as mavlink

from mission import Mission

from ..control.model import Allocation
from ..flight.transport import Telemetry
from . import setpoint
from .enums import MAIN_AUTO, MAIN_OFFBOARD, SUB_LOITER
from .errors import LinkError
from .faults import LinkFaultModel
from .network import Tlog, UrlConnection
from .vehicles import Link, samples

CONNECT_TIMEOUT_S = 10.0
LATENCY_MARGIN_S = 0.005
"""Real time: what the uplink may add to a set-point's delay beyond what the ground station sees."""
STALE_WAIT_S = 0.5
"""Real time: how long a step waits for the first vehicle's next sample before it goes on without."""
STRAGGLER_WAIT_PERIODS = 0.5
"""Real time: once one vehicle's next sample is in, how long (in control periods) a step waits for the rest."""
REENGAGE_INTERVAL_S = 0.5
"""How often a vehicle that is back but not flying OFFBOARD is asked to switch again."""
MODE_SETTLE_S = 1.5
"""After the accepted switch to OFFBOARD, a heartbeat saying otherwise may have left before it (they come at
1 Hz): it is not taken as the vehicle falling out of OFFBOARD until this long after."""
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

    Notes
    -----
    The mission's ``link_faults`` are injected on every connection once the flight starts.
    """

    def __init__(self, mission: Mission, link: Link, step_plant: Callable[[float], None] | None = None,
                 sim_clock: SimClock | None = None, tlog: Tlog | None = None,
                 connect_timeout_s: float = CONNECT_TIMEOUT_S):
        self.mission, self.link, self.tlog = mission, link, tlog
        self.realtime = step_plant is None
        self._step_plant, self._sim = step_plant, sim_clock
        self.period = 1.0 / mission.run.control_rate_hz
        self.scales = setpoint.setpoint_scales(mission)
        self.px4 = setpoint.Px4Encoder(self.scales, self.period, mission.safety.robust.autopilot_lag) \
            if mission.px4_profile else None
        """The px4 profile's encoder, which knows the autopilot's lag; None for the ideal profile."""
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
        self.ticks: list[tuple[int, float, bool]] = []
        """Real time, per tick: (index of the sample, latency in s, on time); see :meth:`_time_tick`."""
        spec = mission.link_faults
        self.faults = [LinkFaultModel(spec, mission.run.seed, link.clock) for _ in link.connections] \
            if spec.active else []
        for conn, model in zip(link.connections, self.faults):
            conn.faults = model
        self._reengage_at: dict[int, float] = {}
        self.held: set[int] = set()
        """Vehicles the operator sent to HOLD during the flight (:meth:`hold_vehicle`): never re-engaged."""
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
        """The freshest state of every vehicle, in the ENU control frame, with its sample time.

        Lockstep: the state of this tick, exactly (under injected faults: the
        freshest that has arrived).  Real time: waits (at most STALE_WAIT_S,
        or 10 periods) until a vehicle has sent a position newer than the
        last one used, then half a period more for the others, with their
        DIST truth where they send it, and stamps the states with the
        vehicles' own clock, on which they sample at the control rate.  The
        loop is thus paced by the vehicles' telemetry.  ``lost`` marks the
        vehicles out of the ground station's control: no heartbeat for 3 s,
        or (once engaged) not flying OFFBOARD armed.
        """
        vs = [self.link.vehicles[s] for s in self.sysids]
        if self.realtime:
            t = self._await_fresh(vs)
        else:
            self.link.poll()
            t = self._ticks * self.period
            due = self._ticks * round(1e6 * self.period) // 1000  # the emulator's clock is whole microseconds
            if not self.faults and any(v.state_boot_ms != due for v in vs):  # faults: the freshest
                stale = [v.name for v in vs if v.state_boot_ms != due]
                raise LinkError(f"lockstep: no position of time {due} ms from {', '.join(stale)}")
        us, position, velocity, truth = samples(vs)
        if self.realtime:
            origin = self._origin_us or {}
            sample_time = np.array([(u - origin.get(v.sysid, u)) * 1e-6 for v, u in zip(vs, us)])
        else:
            sample_time = np.array(us) * 1e-6
        position, velocity = np.array(position), np.array(velocity)
        dist = None if truth is None else np.array(truth)
        self._speed = np.linalg.norm(velocity, axis=1)
        settled = self.engaged and self.link.clock() - self._engaged_at > MODE_SETTLE_S
        lost = np.array([v.lost or (settled and not (v.armed and v.mode == "OFFBOARD")) for v in vs])
        if self.engaged:
            self._reengage([v for v, out in zip(vs, lost) if out and not v.lost])
        return Telemetry(time=t, position=position, velocity=velocity, disturbance=dist,
                         sample_time=np.minimum(sample_time, t), lost=lost if lost.any() else None)

    def _reengage(self, back) -> None:
        """Ask each vehicle that is heard again, but not flying OFFBOARD armed, to switch back (no wait).

        The set-points have streamed to it all along, so PX4 accepts OFFBOARD at once.
        """
        now = self.link.clock()
        for v in back:
            if v.sysid in self.held or now < self._reengage_at.get(v.sysid, -np.inf):
                continue
            self._reengage_at[v.sysid] = now + REENGAGE_INTERVAL_S
            command = (mavlink.MAV_CMD_DO_SET_MODE, [CUSTOM_MODE, MAIN_OFFBOARD, 0]) if v.armed else \
                (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1])
            self.link.send_command(v.sysid, *command)
            self.link.event(f"{v.name} (sysid {v.sysid}) is in {v.mode}{'' if v.armed else ', disarmed'}: "
                            f"asking it to {'switch to OFFBOARD' if v.armed else 'arm'} again")

    def _await_fresh(self, vs) -> float:
        if not self.engaged:
            self.link.poll()
            return self.now()
        used = self._used_ms

        def fresh(v):
            return v.state_boot_ms != used[v.sysid] and v.sample_complete()
        heard = [v for v in vs if not v.lost]
        if self.link.wait(lambda: any(fresh(v) for v in heard), min(STALE_WAIT_S, 10 * self.period)):
            self.link.wait(lambda: all(fresh(v) for v in heard), STRAGGLER_WAIT_PERIODS * self.period)
        new = [v for v in vs if fresh(v)]
        self._used_ms = {v.sysid: v.state_boot_ms for v in vs}
        if self._origin_us is None:  # the first states after arming are mission time 0
            self._origin_us = {v.sysid: v.sample_us() for v in vs}
            self._origin = self.link.clock()
            for model in self.faults:
                model.start(self._origin)
            return 0.0
        if not new:  # nothing new for a long while: the vehicles' time now, extrapolated from their last states
            now = self.link.clock()
            return float(np.median([(v.sample_us() - self._origin_us[v.sysid]) * 1e-6 + now - v.state_at
                                    for v in vs]))
        return float(np.median([(v.sample_us() - self._origin_us[v.sysid]) * 1e-6 for v in new]))

    def send_commands(self, command: Allocation, chi: np.ndarray, gamma: np.ndarray,
                      disturbance: np.ndarray | None = None) -> Allocation:
        if self.px4 is not None:
            self._last, applied = self.px4.send(command, chi, gamma, self._speed, disturbance)
        else:
            self._last = setpoint.encode(command, chi, gamma, self._speed, self.scales)
            applied = setpoint.held(self._last, self._speed, self.scales)
        before = self.link.clock()
        self._send_last()
        if self.realtime and self.engaged:
            sent = self.link.clock()
            self.last_delay = self._delay_since_samples(before, sent)
            if self.last_delay is not None:
                self._delays.append(self.last_delay[0])
            self._time_tick(sent)
        if self.faults and self.engaged:
            self.last_delay = self._with_faults(self.last_delay if self.realtime and self.last_delay else (0.0, 0.0))
        return applied

    def _with_faults(self, delay: tuple[float, float]) -> tuple[float, float]:
        """Delay bounds widened by the injected latency; a packet held back waits for its successor."""
        lo, hi = self.faults[0].latency_s
        extra = self.period + hi if self.faults[0].spec.reorder else 0.0
        return delay[0] + lo, delay[1] + hi + extra

    def _delay_since_samples(self, sent_from: float, sent_to: float) -> tuple[float, float] | None:
        """Bounds on how long after their samples the set-points just sent take effect, s.

        A vehicle's sample time on this clock is its own time plus an offset,
        estimated as the least arrival lag seen recently (the lag of the
        fastest packet); the uplink adds at most LATENCY_MARGIN_S.
        """
        vehicles = self.link.vehicles
        sampled = [v.sample_us() * 1e-6 + v.least_lag for v in map(vehicles.__getitem__, self.sysids)
                   if v.lags and not v.lost]
        # min over the vehicles of sent_from - sampled, max of sent_to - sampled + margin: subtraction is monotonic
        # in rounding too, so these are those of the latest and the earliest sample, exactly
        return (max(0.0, sent_from - max(sampled)), sent_to - min(sampled) + LATENCY_MARGIN_S) if sampled else None

    def _time_tick(self, sent: float) -> None:
        """Record the tick just sent in :attr:`ticks`.

        Tick latency: from the arrival (as this process reads it) of the last
        message of the samples the tick used to its last set-point leaving.
        On time: that set-point left before the vehicles' next sample is due,
        on this clock (a vehicle's sample time plus its least arrival lag,
        plus one control period; the earliest over the vehicles).
        """
        origin = self._origin_us or {}
        due, since, last = [], [], []
        for v in map(self.link.vehicles.__getitem__, self.sysids):
            if v.lost or not v.lags or v.sample_at is None or v.sysid not in origin:
                continue
            us = v.sample_us()
            due.append(us * 1e-6 + v.least_lag)
            since.append((us - origin[v.sysid]) * 1e-6)
            last.append(v.sample_at)
        if not due:
            return
        due_next = min(due) + self.period
        index = round(float(np.median(since)) / self.period)
        self.ticks.append((index, sent - max(last), sent <= due_next))

    def _send_last(self) -> None:
        ms = int(1e3 * (self.link.clock() - self._origin)) if self.realtime else round(1e3 * self._ticks * self.period)
        sp, sysids = self._last, self.sysids
        self.link.send_rows(sysids, setpoint.PACKER, setpoint.columns(sp, sysids, ms),
                            lambda i: setpoint.message(sp, i, sysids[i], ms))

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
        self._engaged_at = self.link.clock()
        for sysid in self.sysids:  # accepted: so they fly, before their next heartbeat says so
            self.link.vehicles[sysid].mode, self.link.vehicles[sysid].armed = "OFFBOARD", True
        if not self.realtime:
            for model in self.faults:
                model.start(self._origin)
        else:
            self._ticks = 0
            self._used_ms = {s: self.link.vehicles[s].state_boot_ms for s in self.sysids}  # from before arming
        return self.realtime

    def advance(self, dt: float) -> None:
        self._ticks += 1
        if self.realtime:  # read_states() then waits for the vehicles' next samples
            self._wait_until(self._origin + (self._ticks - 0.25) * self.period)
            return
        end = self._origin + self._ticks * self.period
        for _ in range(10_000):  # deliver each delayed packet at its own time within the period
            pending = [(d, conn) for d, conn in zip((m.next_due() for m in self.faults), self.link.connections)
                       if d is not None]
            due = min((d for d, _ in pending), default=None)
            if due is None or due >= end:
                break
            step = max(0.0, due - self._sim.t)
            self._step_plant(step)
            self._sim.t += round(step * 1e6) * 1e-6
            now = max(due, self._sim.t)
            for d, conn in pending:  # a connection with nothing due by now has nothing to release
                if d <= now:
                    conn.release_faults(now)
        self._step_plant(max(0.0, end - self._sim.t))
        self._sim.t = end
        self.link.service()

    def _pass_time(self, seconds: float) -> None:
        """Lockstep: a wait lets the emulated vehicles fly on (whole microseconds, at least one)."""
        step = max(1, round(seconds * 1e6)) * 1e-6
        self._step_plant(step)
        self._sim.t += step

    def _wait_until(self, deadline: float) -> None:
        """Service the link until the wall clock reaches ``deadline``."""
        for _ in range(10_000):
            self.link.service()
            left = deadline - self.link.clock()
            if left <= 0:
                return
            self.link.sleep(left)

    def timing(self, digits: int | None = None) -> dict:
        """Real time: set-point delay and tick latency (:func:`percentiles_ms`, None without any), how many
        samples the vehicles took while the loop flew, and the fraction of them answered on time (0 without)."""
        out = {"setpoint_delay_ms": percentiles_ms(self._delays, digits), "tick_latency_ms": None, "samples": 0,
               "ticks_on_time": 0.0}
        if self.ticks:
            index, latency, on_time = (np.array(x) for x in zip(*self.ticks))
            samples = int(index.max() - index.min() + 1)
            fraction = float(on_time.sum() / samples)
            out.update(tick_latency_ms=percentiles_ms(latency, digits), samples=samples,
                       ticks_on_time=fraction if digits is None else round(fraction, digits + 2))
        return out

    def summary(self) -> dict:
        """How the flight went over the link, for metrics.json and the report."""
        timing = self.timing(digits=3)
        return {
            "mode": "real time" if self.realtime else "lockstep",
            "connections": [c.name for c in self.link.connections],
            "packets_logged": self.tlog.packets if self.tlog is not None else None,
            "setpoint_delay_ms": timing["setpoint_delay_ms"],
            **({k: timing[k] for k in ("tick_latency_ms", "ticks_on_time")} if self.ticks else {}),
            "vehicles_lost": sorted(v.name for v in self.link.vehicles.values() if v.lost),
            "signed": all(c.signing is not None for c in self.link.connections),
            "rejected_packets": self.link.rejected_packets(),
            "states_ignored": {v.name: v.ignored_states for v in self.link.vehicles.values() if v.ignored_states},
            "faults": self._fault_summary(),
        }

    def _fault_summary(self) -> dict | None:
        if not self.faults:
            return None
        doc = self.faults[0].summary()
        total = sum((m.counts for m in self.faults[1:]), self.faults[0].counts.copy())
        doc["packets"] = dict(sorted(total.items()))
        return doc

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

    def hold_vehicle(self, sysid: int) -> None:
        """Send one vehicle to HOLD, as :meth:`hold` does, and leave it there (it is out of the flight)."""
        self.held.add(sysid)
        try:
            self.link.require(sysid, mavlink.MAV_CMD_DO_SET_MODE, [CUSTOM_MODE, MAIN_AUTO, SUB_LOITER], "HOLD")
        except LinkError as exc:
            self.link.event(str(exc))

    def close(self) -> None:
        """HOLD for every vehicle that flew, then close the connections."""
        try:
            if self.engaged and not self.realtime and self.faults:
                self.link.sleep = self._pass_time  # the commands and ACKs cross the faulty link: time must pass
            if self.engaged:
                problems = self.hold()
                for text in problems or ["vehicles sent to HOLD"]:
                    self.link.event(text)
        finally:
            self.link.close()
            if self.tlog is not None:
                self.tlog.close()


def percentiles_ms(seconds, digits: int | None = None) -> dict | None:
    """p50, p99 and max of durations given in seconds, in ms (rounded to ``digits``); None for none."""
    ms = np.asarray(seconds, dtype=float) * 1e3
    if not ms.size:
        return None
    values = (float(np.percentile(ms, 50)), float(np.percentile(ms, 99)), float(ms.max()))
    return dict(zip(("p50", "p99", "max"), values if digits is None else (round(v, digits) for v in values)))


def single_threaded_blas() -> None:
    """Limit numpy's and scipy's BLAS to one thread, for the rest of the process.

    The controller's matrices are small (N x 3); OpenBLAS's worker threads gain nothing on them, but
    spin after each call and took two thirds of the ground station's CPU at 50 vehicles (34 ms per
    20 ms tick against 10 ms single-threaded), starving the real-time loop and the vehicles.
    """
    import scipy.linalg  # noqa: F401  (loads scipy's own OpenBLAS, so that the limit reaches it too)
    threadpoolctl.threadpool_limits(1, user_api="blas")


def connect(mission: Mission, urls: list[str], tlog_path=None, on_event: Callable[[str], None] | None = None,
            connect_timeout_s: float = CONNECT_TIMEOUT_S, signing_key: bytes | None = None) -> MavlinkTransport:
    """A real-time transport to external vehicles over the given connection URLs.

    With ``signing_key`` (32 bytes) every connection signs what it sends, with link id = its index, and
    refuses every packet not signed with the key.
    """
    single_threaded_blas()
    tlog = Tlog(tlog_path) if tlog_path is not None else None
    conns = []
    try:
        conns = [UrlConnection(url, tlog) for url in urls]
        if signing_key is not None:
            for link_id, conn in enumerate(conns):
                conn.sign(signing_key, min(link_id, 255))
        link = Link(conns, [(v.id, v.label) for v in mission.vehicles], on_event=on_event)
        return MavlinkTransport(mission, link, tlog=tlog, connect_timeout_s=connect_timeout_s)
    except BaseException:
        for c in conns:
            c.close()
        if tlog is not None:
            tlog.close()
        raise
