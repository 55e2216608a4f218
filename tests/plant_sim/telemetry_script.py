"""A scripted few seconds of emulator traffic, for the byte-for-byte regression test of the telemetry path.

Three vehicles fly OFFBOARD set-points (one of them loses them and falls back
to HOLD with its STATUSTEXT), one stays disarmed and frozen, one stream runs
at an interval that does not divide the step, and some steps are irregular.
``record`` returns every packet the emulator sent, in order, tagged with the
vehicle index; ``tests/plant_sim/data/*.bin`` holds what the scalar,
pymavlink-packed emulator sent for it (commit 6ea1640; the paper file recorded
again where the ideal plant's wind axes at v_floor changed, plant_sim.dynamics),
``write``/``read`` are that file's format: per packet a vehicle byte, a
little-endian u16 length and the packet.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from plant_sim.emulator import Emulator

from .support import GroundStation

DATA = Path(__file__).resolve().parent / "data"


def record(mission) -> list[tuple[int, bytes]]:
    """Every packet of the script, as (vehicle index, bytes), in the order the emulator sent them."""
    e = Emulator(mission)
    gcs = GroundStation(e)
    out: list[tuple[int, bytes]] = []

    def drain():
        for i in range(len(e.vehicles)):
            out.extend((i, p) for p in e.outgoing(i))

    e.advance(0.0)
    drain()
    for i in range(3):
        gcs.set_point(i, roll=0.1 * i, pitch=0.05, yaw=math.radians(30 * i), pitch_rate=0.02, thrust=0.4)
        gcs.command(i, mavlink.MAV_CMD_DO_SET_MODE, 129, 6, 0)
        gcs.command(i, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        drain()
    gcs.command(1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 30_000)
    drain()
    for k in range(150):
        for i in (0, 1) if k < 120 else (0,):  # vehicle 2 has no set-points: HOLD after 1 s; vehicle 1 from 2.4 s
            gcs.set_point(i, roll=0.3 * math.sin(0.05 * k + i), pitch=0.02 * i, yaw=math.radians(10 * i + k),
                          pitch_rate=0.01 * math.cos(0.1 * k), thrust=0.3 + 0.002 * k)
        drain()
        e.advance(0.013 if k % 7 == 3 else 0.02)
        drain()
    return out


def write(path: Path, packets: list[tuple[int, bytes]]) -> None:
    path.write_bytes(b"".join(struct.pack("<BH", i, len(p)) + p for i, p in packets))


def read(path: Path) -> list[tuple[int, bytes]]:
    data, out, k = path.read_bytes(), [], 0
    while k < len(data):
        i, n = struct.unpack_from("<BH", data, k)
        out.append((i, data[k + 3:k + 3 + n]))
        k += 3 + n
    return out
