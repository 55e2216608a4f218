"""What the control loop publishes for the page, and how a flight hands it over without waiting.

The loop calls a :class:`FlightView` after every tick (the runner's ``sink``).
At most every :data:`PUBLISH_INTERVAL_S` of wall time it takes the ticks
since the last publication, builds a :class:`Snapshot` of plain numbers and
swaps it into the :class:`Publisher` with one reference assignment.  The
server's thread reads the newest snapshot whenever it likes; nothing the
loop does waits for it, for a browser or for a socket.  Operator commands
(HOLD) go the other way through a queue that the loop drains, without
waiting, on its next tick.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mission import Mission

from ..flight import assemble

PUBLISH_INTERVAL_S = 0.05
"""The page's update period at most (20 Hz), in wall time."""
STALE_LINK_S = 1.0
"""A vehicle whose newest position is older than this is shown stale (positions come at the control rate)."""
EVENTS_KEPT = 200
"""Event lines the page is sent (the newest)."""
RELAXED, FALLBACK = 2, 3
"""runner.QP_STATUS codes of a relaxed and a fallback step of the paper's filter."""
GUARD_GAVE_WAY = (3, 4)
"""runner.GUARD_STATUS codes of a relaxed and a fallback step of the robust filter."""


class HoldAll(KeyboardInterrupt):
    """The operator's "HOLD all": ends the flight as Ctrl-C does, so the vehicles get the same HOLD commands."""


def scene(mission: Mission, run: str, control: bool, kind: str = "live") -> dict:
    """What does not change during a flight: obstacles with their barriers, vehicles, the leader's path."""
    margin = mission.safety.margin_m
    ref = assemble.reference(mission)
    times = np.linspace(0.0, mission.run.duration_s, 60)
    path = [[round(float(x), 2) for x in ref(t).position] for t in times]
    return {
        "kind": kind, "run": run, "mission": mission.name, "control": control,
        "duration_s": mission.run.duration_s, "margin_m": margin,
        "min_separation_m": mission.safety.min_separation_m,
        "obstacles": [{"name": getattr(o, "name", None) or f"O{j + 1}", "center": list(map(float, o.center_m)),
                       "radius": float(o.radius_m), "barrier": float(o.radius_m) + margin}
                      for j, o in enumerate(mission.obstacles)],
        "vehicles": [{"id": v.id, "name": v.label, "offset": list(map(float, v.offset_m))} for v in mission.vehicles],
        "leader_path": path,
    }



def relaxed_by_vehicle(names: list[str], gave_way: np.ndarray, causes: list[tuple[int, list[str]]]) -> np.ndarray:
    """Steps on which the safety filter gave way, per vehicle, (N,) from the ticks' ``gave_way`` (K,) bool.

    A step of the robust filter counts for each vehicle that its causes name (``obstacle UAV1-Obstacle5``,
    ``pair UAV1-UAV2``, ``speed UAV3``: :meth:`gcs.control.robust.RobustBarrierFilter.filter`); a step that
    names none, as the paper's CBF-QP (one problem for the whole formation) never does, counts for every vehicle.
    """
    out = np.zeros(len(names), int)
    named = dict(causes)
    for k in np.flatnonzero(gave_way):
        rows = [c.split(" ", 1)[-1] for c in named.get(int(k), [])]
        hit = [i for i, n in enumerate(names)
               if any(r == n or r.startswith(n + "-") or r.endswith("-" + n) for r in rows)]
        out[hit if hit else slice(None)] += 1
    return out

@dataclass
class Snapshot:
    """One publication: the flight's state at a tick, as plain numbers the server turns into JSON."""

    seq: int
    state: dict
    events: list[str] = field(default_factory=list)
    events_total: int = 0
    """Event lines published so far (the page asks for the list only when this changes)."""


class Publisher:
    """The newest snapshot, shared between the loop (writer) and the server (reader).

    Publishing is a reference swap; reading returns whatever was swapped in
    last.  Neither side takes a lock the other holds for longer than that.
    """

    def __init__(self, scene_doc: dict):
        self.scene = scene_doc
        self.latest: Snapshot | None = None
        self.commands: queue.SimpleQueue = queue.SimpleQueue()
        self.clients = 0
        """Pages connected now (the server counts them)."""
        self.closing = False
        """Set when the server stops: its WebSockets end."""
        self._seq = 0
        self._events: deque[str] = deque(maxlen=EVENTS_KEPT)
        self._events_total = 0
        self._lock = threading.Lock()

    def publish(self, state: dict, new_events: list[str] = (), replace: bool = False) -> None:
        """Swap in a new snapshot (called by one thread only); ``replace``: the events are the whole list."""
        if replace:
            changed = list(new_events) != list(self._events)
            self._events = deque(new_events, maxlen=EVENTS_KEPT)
            self._events_total += changed
            new_events = list(new_events) if changed else []
        else:
            self._events.extend(new_events)
            self._events_total += len(new_events)
        self._seq += 1
        events = list(self._events) if new_events or self.latest is None else self.latest.events
        self.latest = Snapshot(self._seq, state, events, self._events_total)

    def connected(self, delta: int) -> None:
        with self._lock:
            self.clients += delta


def _num(x, digits: int = 3):
    x = float(x)
    return round(x, digits) if math.isfinite(x) else None


class FlightView:
    """The runner's sink for the page: publishes snapshots, paces a lockstep flight, takes operator commands.

    Parameters
    ----------
    mission : Mission
    transport : MavlinkTransport
        The flight's link: modes, armed state and link ages are read from it, and HOLD goes through it.
    publisher : Publisher
    pace : float, optional
        Lockstep only: fly at this many times real time (1.0: real time); None: as fast as it goes.
    control : bool
        Whether operator commands are obeyed (``--ui-control``); the server refuses them otherwise.
    served : bool
        Whether a page is served (``--ui``); without, :meth:`account` is None (``--pace`` alone).
    """

    def __init__(self, mission: Mission, transport, publisher: Publisher, pace: float | None = None,
                 control: bool = False, clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep, served: bool = False):
        self.mission, self.transport, self.publisher = mission, transport, publisher
        self.pace, self.control, self.served = pace, control, served
        self._clock, self._sleep = clock, sleep
        self.centers = np.array([o.center_m for o in mission.obstacles]).reshape(-1, 3)
        self.barriers = np.array([o.radius_m for o in mission.obstacles]) + mission.safety.margin_m
        self.stall = np.array([mission.limits_si(v)["stall_speed_mps"] for v in mission.vehicles])
        self.names = [v.label for v in mission.vehicles]
        self.relaxed = np.zeros(len(self.names), int)
        self.controller = None
        self._seen = 0
        self._events_seen = {"link": 0, "ctrl": 0}
        self._modes: dict[int, tuple[str, bool]] = {}
        self._next_publish = -math.inf
        self._wall0: float | None = None
        self._resumed: float | None = None
        self.tick_s: list[tuple[float, bool, bool]] = []
        """Per tick: (wall seconds of the loop's own work, including this sink but not its pacing wait,
        whether a page was connected, whether the tick published a snapshot)."""

    def attach(self, controller) -> None:
        """The runner hands over the flight's controller (for its events: re-pinning, vehicles lost)."""
        self.controller = controller

    def __call__(self, ticks: int, flown) -> None:
        entered = self._clock()
        self._obey()
        published = entered >= self._next_publish or ticks == 1
        if published:
            self._next_publish = entered + PUBLISH_INTERVAL_S
            self._publish(ticks, flown)
        if self._resumed is not None:
            self.tick_s.append((self._clock() - self._resumed, self.publisher.clients > 0, published))
        self._wait_for_pace(ticks)
        self._resumed = self._clock()

    def _obey(self) -> None:
        """Carry out the operator's commands queued by the server (never waits for one)."""
        while True:
            try:
                what = self.publisher.commands.get_nowait()
            except queue.Empty:
                return
            if not self.control:
                continue
            link = self.transport.link
            if what == "all":
                link.event("operator: HOLD all from the page")
                raise HoldAll
            if what in link.vehicles:
                v = link.vehicles[what]
                link.event(f"operator: HOLD {v.name} (sysid {what}) from the page")
                self.transport.hold_vehicle(what)

    def _wait_for_pace(self, ticks: int) -> None:
        if not self.pace or self.transport.realtime:
            return
        now = self._clock()
        if self._wall0 is None:
            self._wall0 = now
        due = self._wall0 + (ticks - 1) / self.mission.run.control_rate_hz / self.pace
        if due > now:
            self._sleep(due - now)

    def _publish(self, ticks: int, flown) -> None:
        rec = flown(self._seen)
        self._seen = ticks
        status = rec.qp_status
        gave_way = (status == RELAXED) | (status == FALLBACK)
        guard = rec.guard_status if rec.guard_status is not None else np.zeros(len(status), int)
        gave_way |= np.isin(guard, GUARD_GAVE_WAY)
        self.relaxed += relaxed_by_vehicle(self.names, gave_way, rec.guard_causes)
        events = self._new_events(rec.time[-1], int(gave_way.sum()))
        self.publisher.publish(self._state(rec, -1), events)

    def _new_events(self, t: float, relaxed_now: int) -> list[str]:
        out = []
        link = self.transport.link
        fresh = link.events[self._events_seen["link"]:]
        self._events_seen["link"] += len(fresh)
        origin = link.clock() - self.transport.now()  # link time of mission time 0
        out += [f"t={max(0.0, at - origin):.2f}s: {text}" for at, text in fresh]
        if self.controller is not None:
            mine = self.controller.events[self._events_seen["ctrl"]:]
            self._events_seen["ctrl"] += len(mine)
            out += [f"t={at:.2f}s: {text}" for at, text in mine]
        for sysid, v in link.vehicles.items():
            now = (v.mode, v.armed)
            if sysid in self._modes and self._modes[sysid] != now:
                out.append(f"t={t:.2f}s: {v.name} mode {v.mode}{'' if v.armed else ', disarmed'}")
            self._modes[sysid] = now
        if relaxed_now:
            out.append(f"t={t:.2f}s: {relaxed_now} relaxed safety step{'s' if relaxed_now > 1 else ''}")
        return out

    def _state(self, rec, k: int) -> dict:
        link = self.transport.link
        now = link.clock()
        pos, vel = rec.position[k], rec.velocity[k]
        barrier = _barrier_gap(pos, self.centers, self.barriers)
        width = rec.ido_upper[k] - rec.ido_lower[k]
        rows = []
        for i, sysid in enumerate(self.transport.sysids):
            v = link.vehicles[sysid]
            age = now - v.state_at if v.state_at is not None else math.inf
            speed = float(np.linalg.norm(vel[i]))
            rows.append({
                "id": sysid, "name": v.name, "mode": v.mode, "armed": v.armed, "lost": bool(v.lost or rec.lost[k, i]),
                "link_age_s": _num(age, 2), "stale": bool(v.lost or age > STALE_LINK_S),
                "pos": [_num(x, 2) for x in pos[i]], "slot": [_num(x, 2) for x in rec.slot[k, i]],
                "heading": _num(math.atan2(vel[i, 0], vel[i, 1]), 4),  # from north towards east
                "speed": _num(speed, 2), "stalled": bool(speed < self.stall[i]),
                "bank_deg": _num(np.degrees(rec.bank[k, i]), 1), "load_factor": _num(rec.load_factor[k, i], 2),
                "barrier_m": _num(barrier[i], 2),
                "ido_width": _num(np.max(width[i]), 3) if np.isfinite(width[i]).all() else None,
                "relaxed": int(self.relaxed[i]),
            })
        return {"t": _num(rec.time[k], 2), "leader": [_num(x, 2) for x in rec.leader[k]], "vehicles": rows,
                "flying": True}

    def account(self) -> dict | None:
        """The page's part of the flight for ``metrics.json`` (the run's ``link.ui``); None when none was served.

        ``tick_work_ms``: the loop's own work per tick (as :attr:`tick_s`), ms, with a page connected
        (``page_open``) and without (``page_closed``): the ticks, and the median (p50), p99 and largest.
        """
        if not self.served:
            return None
        seconds = np.array([t[0] for t in self.tick_s], float)
        page_open = np.array([t[1] for t in self.tick_s], bool)
        work = {}
        for name, chosen in (("page_open", page_open), ("page_closed", ~page_open)):
            ms = 1e3 * seconds[chosen]
            p50, p99, top = np.percentile(ms, [50, 99, 100]) if ms.size else (math.nan,) * 3
            work[name] = {"ticks": int(ms.size), "p50": _num(p50, 4), "p99": _num(p99, 4), "max": _num(top, 4)}
        return {"pace": self.pace, "snapshots": int(sum(t[2] for t in self.tick_s)), "tick_work_ms": work}

    def finish(self) -> None:
        """The flight is over: the page says so."""
        if self.publisher.latest is not None:
            self.publisher.publish(dict(self.publisher.latest.state, flying=False), ["flight over"])


def _barrier_gap(position: np.ndarray, centers: np.ndarray, barriers: np.ndarray) -> np.ndarray:
    """Per vehicle, the distance to the nearest barrier sphere (radius r + safety margin), m; negative inside.

    Its sign is that of the obstacle barrier h = |p - c|^2 - (r + margin)^2 of the safety filter (gcs.control.cbf).
    """
    if not len(barriers):
        return np.full(len(position), np.inf)
    d = np.linalg.norm(position[:, None, :] - centers[None], axis=2) - barriers
    return d.min(axis=1)
