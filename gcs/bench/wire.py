"""Wire throughput: SET_ATTITUDE_TARGET set-points encoded and decoded per second.

Ours, encoding: :func:`gcs.link.setpoint.encode` for the fleet, then per
vehicle :func:`gcs.link.setpoint.message` and pymavlink's ``MAVLink.send``
(pack, sequence number, write), as the ground station sends each tick.
Ours, decoding: an emulated vehicle's ``receive`` (pymavlink's parser, the
dispatch and :func:`plant_sim.attitude.decode_set_point`).  The baseline is
raw pymavlink on the same messages: the message built from plain floats and
packed; the packet parsed by a fresh parser.  Interleaved in this process;
the ratio is baseline / ours of the median time per set-point.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from mission import Mission

from ..control.model import Allocation
from ..flight.embedded import set_point_receiver
from ..link import setpoint
from ..link.enums import GCS_COMPONENT_ID, GCS_SYSTEM_ID


class _Sink:
    """pymavlink's file interface: keeps the last packet written."""

    packet = b""

    def write(self, buf) -> None:
        self.packet = bytes(buf)


def _fleet_command(mission: Mission, seed: int = 0):
    """A plausible command, direction and speed for every vehicle of the mission."""
    rng = np.random.default_rng(seed)
    n = len(mission.vehicles)
    mass = np.array([mission.mass(v) for v in mission.vehicles])
    command = Allocation(thrust=rng.uniform(0.2, 0.8, n) * mass * 9.81, lift=rng.uniform(0.8, 1.2, n) * mass * 9.81,
                         bank=rng.uniform(-0.5, 0.5, n))
    return command, rng.uniform(-np.pi, np.pi, n), rng.uniform(-0.2, 0.2, n), rng.uniform(10, 25, n)


class WireBench:
    """The four timed operations on one mission's fleet; each returns seconds per set-point."""

    def __init__(self, mission: Mission):
        self.scales = setpoint.SetpointScales.of(mission)
        self.sysids = [v.id for v in mission.vehicles]
        self.command, self.chi, self.gamma, self.speed = _fleet_command(mission)
        self.sink = _Sink()
        self.mav = mavlink.MAVLink(self.sink, srcSystem=GCS_SYSTEM_ID, srcComponent=GCS_COMPONENT_ID)
        self.receive = set_point_receiver(mission)
        sp = setpoint.encode(self.command, self.chi, self.gamma, self.speed, self.scales)
        self.fields = [(sp.quaternion[i].tolist(), float(sp.body_pitch_rate[i]), float(sp.thrust[i]))
                       for i in range(len(self.sysids))]
        self.packets = []
        for i, sysid in enumerate(self.sysids):
            self.mav.send(setpoint.message(sp, i, sysid, 0))
            self.packets.append(self.sink.packet)

    def encode_ours(self, batches: int) -> float:
        start = time.perf_counter()
        for k in range(batches):
            sp = setpoint.encode(self.command, self.chi, self.gamma, self.speed, self.scales)
            for i, sysid in enumerate(self.sysids):
                self.mav.send(setpoint.message(sp, i, sysid, k))
        return (time.perf_counter() - start) / (batches * len(self.sysids))

    def encode_pymavlink(self, batches: int) -> float:
        start = time.perf_counter()
        for k in range(batches):
            for sysid, (q, rate, thrust) in zip(self.sysids, self.fields):
                self.mav.send(self.mav.set_attitude_target_encode(k, sysid, 1, setpoint.TYPE_MASK, q, 0.0, rate,
                                                                  0.0, thrust))
        return (time.perf_counter() - start) / (batches * len(self.sysids))

    def decode_ours(self, batches: int) -> float:
        start = time.perf_counter()
        for _ in range(batches):
            for i, packet in enumerate(self.packets):
                self.receive(i, packet)
        return (time.perf_counter() - start) / (batches * len(self.packets))

    def decode_pymavlink(self, batches: int) -> float:
        parser = mavlink.MAVLink(None)
        start = time.perf_counter()
        for _ in range(batches):
            for packet in self.packets:
                parser.parse_buffer(packet)
        return (time.perf_counter() - start) / (batches * len(self.packets))


def measure(mission: Mission, repeats: int = 15, set_points: int = 2000) -> dict:
    """Medians over ``repeats`` interleaved rounds of about ``set_points`` set-points each."""
    bench = WireBench(mission)
    batches = max(1, set_points // len(bench.sysids))
    names = ("encode_ours", "encode_pymavlink", "decode_ours", "decode_pymavlink")
    times = {name: [] for name in names}
    for _ in range(repeats):
        for name in names:
            times[name].append(getattr(bench, name)(batches))
    med = {name: statistics.median(t) for name, t in times.items()}
    out = {"vehicles": len(bench.sysids), "repeats": repeats, "set_points_per_repeat": batches * len(bench.sysids)}
    for op in ("encode", "decode"):
        ours, raw = med[f"{op}_ours"], med[f"{op}_pymavlink"]
        out.update({f"{op}_ours_us": ours * 1e6, f"{op}_ours_per_s": 1.0 / ours,
                    f"{op}_pymavlink_us": raw * 1e6, f"{op}_pymavlink_per_s": 1.0 / raw,
                    f"{op}_pymavlink_over_ours": raw / ours})
    return out
