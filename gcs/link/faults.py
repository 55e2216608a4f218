"""Injected link faults: loss (random and in bursts), latency and jitter, duplication, reordering, outages.

A :class:`LinkFaultModel` sits on the ground station's side of every
connection (:class:`~gcs.link.network.Connection`), so the same faults reach
the lockstep pipes and real UDP links.  Each vehicle has its own channel per
direction (uplink: ground station to vehicle; downlink: vehicle to ground
station), with its own random stream drawn from the seed, the vehicle's
system id and the direction: a run is reproducible by seed, and one
vehicle's traffic does not change another's faults.

Per packet, in this order: a timed outage of its vehicle and direction drops
it; in a burst (Gilbert model: a burst begins with ``burst_probability`` per
packet and ends after each lost packet with probability ``1/burst_length``)
it is lost; it is lost at random with ``loss``; otherwise it is delivered
``latency_ms`` plus a uniform ``[0, jitter_ms]`` later, so packets may
overtake each other; with ``duplicate`` it is delivered a second time (its
own jitter); with ``reorder`` it is held back until the next packet on its
channel has been delivered.

Faults apply from :meth:`LinkFaultModel.start` (the start of the flight,
mission time 0) on; outage times are mission times.
"""

from __future__ import annotations

import heapq
import itertools
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mission.load import format_loc
from mission.schema import LinkFaults

UPLINK, DOWNLINK = "uplink", "downlink"
HOLD_BACK_LIMIT_S = 1.0
"""A packet held back for reordering goes anyway after this long without a successor."""


@dataclass
class _Channel:
    """One vehicle's traffic in one direction."""

    rng: np.random.Generator
    in_burst: bool = False
    held: tuple | None = None
    """The packet held back for reordering, (deadline, (direction, item)); there is at most one: it goes as soon
    as the next packet of its channel does."""


class LinkFaultModel:
    """Faults of one :class:`~mission.schema.LinkFaults` spec over every vehicle and direction.

    Parameters
    ----------
    spec : LinkFaults
    seed : int
        The run's seed where the spec gives none.
    clock : callable
        Link time, s: the simulated clock in lockstep, the monotonic clock in real time.
    """

    def __init__(self, spec: LinkFaults, seed: int, clock: Callable[[], float]):
        self.spec = spec
        self.seed = spec.seed if spec.seed is not None else seed
        self.clock = clock
        self.origin: float | None = None
        """Link time of mission time 0; None until the flight starts (no faults before)."""
        self._channels: dict[tuple[int, str], _Channel] = {}
        self._queue: list = []  # (deliver_at, seq, direction, item)
        self._seq = itertools.count()
        self.counts: Counter = Counter()
        """Per '<direction> <fate>': packets delivered, dropped (loss, burst, outage), duplicated, reordered."""

    @property
    def latency_s(self) -> tuple[float, float]:
        """Least and greatest delay added to a delivered packet, s."""
        lo = self.spec.latency_ms * 1e-3
        return lo, lo + self.spec.jitter_ms * 1e-3

    def start(self, origin: float) -> None:
        """The flight begins at link time ``origin``: faults apply from here on."""
        self.origin = origin

    @property
    def active(self) -> bool:
        return self.origin is not None

    def _channel(self, sysid: int, direction: str) -> _Channel:
        key = (sysid, direction)
        if key not in self._channels:
            stream = np.random.default_rng([self.seed, sysid, 0 if direction == UPLINK else 1])
            self._channels[key] = _Channel(stream)
        return self._channels[key]

    def _out(self, sysid: int, direction: str, mission_time: float) -> bool:
        for o in self.spec.outages:
            if (o.vehicle is None or o.vehicle == sysid) and o.direction in ("both", direction) \
                    and o.start_s <= mission_time < o.start_s + o.duration_s:
                return True
        return False

    def _lost(self, ch: _Channel) -> str | None:
        s = self.spec
        if ch.in_burst:
            ch.in_burst = ch.rng.random() >= 1.0 / s.burst_length
            return "burst"
        if s.burst_probability and ch.rng.random() < s.burst_probability:
            ch.in_burst = ch.rng.random() >= 1.0 / s.burst_length
            return "burst"
        if s.loss and ch.rng.random() < s.loss:
            return "loss"
        return None

    def _delay(self, ch: _Channel) -> float:
        lo, hi = self.latency_s
        return lo + (ch.rng.random() * (hi - lo) if hi > lo else 0.0)

    def push(self, sysid: int, direction: str, item) -> None:
        """A packet (bytes or a parsed message) of vehicle ``sysid`` enters its channel in ``direction``."""
        now = self.clock()
        ch = self._channel(sysid, direction)
        fate = "outage" if self._out(sysid, direction, now - self.origin) else self._lost(ch)
        if fate is not None:
            self.counts[f"{direction} dropped ({fate})"] += 1
            return
        at = now + self._delay(ch)
        if ch.held is not None:  # the packet held back goes right after this one
            self._schedule(at + 1e-6, *ch.held[1])
            ch.held = None
        if self.spec.reorder and ch.rng.random() < self.spec.reorder:
            self.counts[f"{direction} reordered"] += 1
            ch.held = (at + HOLD_BACK_LIMIT_S, (direction, item))
        else:
            self._schedule(at, direction, item)
        if self.spec.duplicate and ch.rng.random() < self.spec.duplicate:
            self.counts[f"{direction} duplicated"] += 1
            self._schedule(now + self._delay(ch), direction, item)

    def _schedule(self, at: float, direction: str, item) -> None:
        heapq.heappush(self._queue, (at, next(self._seq), direction, item))

    def due(self, now: float | None = None) -> list[tuple[str, object]]:
        """Pop every packet due by ``now`` (default: the clock): (direction, item), in delivery order."""
        now = self.clock() if now is None else now
        for ch in self._channels.values():  # held back too long without a successor: let it go
            if ch.held is not None and ch.held[0] <= now:
                self._schedule(ch.held[0], *ch.held[1])
                ch.held = None
        out = []
        for _ in range(len(self._queue)):
            if not self._queue or self._queue[0][0] > now:
                break
            _, _, direction, item = heapq.heappop(self._queue)
            self.counts[f"{direction} delivered"] += 1
            out.append((direction, item))
        return out

    def next_due(self) -> float | None:
        """Link time of the next delivery (or held-back release), or None."""
        times = [q[0] for q in self._queue[:1]] + [ch.held[0] for ch in self._channels.values() if ch.held is not None]
        return min(times) if times else None

    def summary(self) -> dict:
        """The spec and what it did, for metrics.json."""
        return {"seed": self.seed, "spec": self.spec.model_dump(exclude_defaults=True),
                "packets": dict(sorted(self.counts.items()))}


class FaultSpecError(ValueError):
    """A ``--link-faults`` or ``--outage`` argument that does not parse or validate."""


def from_cli(base: LinkFaults, faults: str | None, outages: list[str]) -> LinkFaults:
    """``base`` with the CLI's ``--link-faults KEY=VALUE,...`` and ``--outage VEHICLE:START:DURATION[:DIRECTION]``.

    Keys given replace the mission's; outages given replace the mission's outages.
    Raises FaultSpecError naming the argument and the key.
    """
    data = base.model_dump()
    for item in filter(None, (faults or "").split(",")):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or key not in LinkFaults.model_fields or key == "outages":
            keys = ", ".join(k for k in LinkFaults.model_fields if k != "outages")
            raise FaultSpecError(f"--link-faults {item!r}: expected KEY=VALUE with KEY one of {keys}")
        data[key] = value.strip()
    if outages:
        data["outages"] = [_outage(text) for text in outages]
    try:
        return LinkFaults.model_validate(data)
    except ValueError as exc:  # pydantic's ValidationError
        first = exc.errors()[0]
        where = format_loc(first["loc"])
        arg = "--outage" if where.startswith("outages") else "--link-faults"
        raise FaultSpecError(f"{arg}: {where}: {first['msg']}") from None


def _outage(text: str) -> dict:
    parts = text.split(":")
    if len(parts) not in (3, 4):
        raise FaultSpecError(f"--outage {text!r}: expected VEHICLE:START_S:DURATION_S[:both|uplink|downlink], "
                             "VEHICLE an id or 'all'")
    vehicle = None if parts[0] == "all" else parts[0]
    return {"vehicle": vehicle, "start_s": parts[1], "duration_s": parts[2],
            **({"direction": parts[3]} if len(parts) == 4 else {})}
