"""MAVSDK 4.x (its C++ core through ctypes) flies plant-sim vehicles: discovery, telemetry, arming, offboard.

plant-sim runs as a subprocess, as a user would start it; MAVSDK listens on
``udpin://127.0.0.1:PORT`` like it does for PX4 SITL.  Every wait is bounded.
"""

from __future__ import annotations

import asyncio
import math

import yaml
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from mission import load_mission
from plant_sim.telemetry import EARTH_RADIUS_M
from tests.px4_support import px4_data

from .conftest import PAPER, plant_sim_process

WAIT_S = 5.0


async def first(stream, accept=lambda x: True, timeout=WAIT_S):
    """The first item of an async stream that ``accept`` takes, within ``timeout`` seconds."""
    async def scan():
        async for item in stream:
            if accept(item):
                return item
    try:
        return await asyncio.wait_for(scan(), timeout)
    finally:
        await stream.aclose()


def mode_name(x) -> str:
    return FlightMode(int(x)).name


def expected_position(index: int, mission=PAPER) -> tuple[float, float, float]:
    m = load_mission(mission)
    east, north, up = m.vehicles[index].position_m
    lat0 = m.home.latitude_deg
    return (lat0 + math.degrees(north / EARTH_RADIUS_M),
            m.home.longitude_deg + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat0)))), up)


async def fly_offboard(system, index: int, roll_deg: float, mission=PAPER) -> None:
    """Check one vehicle end to end: position, attitude, HOLD; arm; OFFBOARD and the roll; back to HOLD."""
    tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
    pos = await first(tel.subscribe_position())
    lat, lon, up = expected_position(index, mission)
    assert abs(pos.latitude_deg - lat) < 1e-6 and abs(pos.longitude_deg - lon) < 1e-6
    assert abs(pos.relative_altitude_m - up) < 0.1
    att = await first(tel.subscribe_attitude_euler())
    assert abs(att.roll_deg) < 1e-3 and abs(att.yaw_deg - 45.0) < 1e-3  # at rest along the leader's first leg
    assert mode_name(await first(tel.subscribe_flight_mode())) == "HOLD"
    await asyncio.wait_for(act.arm(), WAIT_S)
    assert await first(tel.subscribe_armed(), bool)
    await off.set_attitude(Attitude(roll_deg, 5.0, 90.0, 0.3))
    await asyncio.wait_for(off.start(), WAIT_S)
    await first(tel.subscribe_flight_mode(), lambda x: mode_name(x) == "OFFBOARD")
    att = await first(tel.subscribe_attitude_euler(), lambda a: abs(a.roll_deg - roll_deg) < 0.5)
    assert abs(att.roll_deg - roll_deg) < 0.5
    await asyncio.wait_for(off.stop(), WAIT_S)
    await first(tel.subscribe_flight_mode(), lambda x: mode_name(x) == "HOLD")


async def connect(ports: list[int]) -> Mavsdk:
    """One MAVSDK instance listening on each port."""
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    for port in ports:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
    return m


async def autopilots(m: Mavsdk, count: int, timeout: float = 10.0) -> dict[int, object]:
    """The autopilot systems by system id, once ``count`` of them have been discovered."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while True:
        found = {}
        for system in await m.get_systems():
            if await system.has_autopilot():
                found[await system.get_system_id()] = system
        if len(found) >= count or loop.time() > deadline:
            return found
        await asyncio.sleep(0.1)


def test_mavsdk_flies_one_vehicle(tmp_path, base_port):
    async def scenario():
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
            await m.add_any_connection(f"udpin://127.0.0.1:{base_port}")
            system = await m.first_autopilot(timeout_s=10.0)
            assert system is not None, "MAVSDK discovered no autopilot"
            assert await system.get_system_id() == 1
            await fly_offboard(system, 0, roll_deg=20.0)

    with plant_sim_process(tmp_path / "plant-sim.log", "--base-port", base_port):
        asyncio.run(asyncio.wait_for(scenario(), 15.0))


def test_mavsdk_flies_three_vehicles_at_once(tmp_path, base_port):
    async def scenario():
        m = await connect([base_port + i for i in range(3)])
        try:
            systems = await autopilots(m, 3)
            assert sorted(systems)[:3] == [1, 2, 3], systems
            await asyncio.gather(*(fly_offboard(systems[i + 1], i, roll_deg=-15.0 + 10 * i) for i in range(3)))
        finally:
            m.destroy()

    with plant_sim_process(tmp_path / "plant-sim.log", "--base-port", base_port):
        asyncio.run(asyncio.wait_for(scenario(), 15.0))


def test_mavsdk_flies_a_px4_profile_vehicle(tmp_path, base_port):
    """MAVSDK's offboard attitude (roll, pitch, yaw, thrust; every rate ignored) flies a vehicle that decodes as PX4
    does: its position and trimmed attitude at the start, OFFBOARD, the roll reached through the attitude lag, HOLD."""
    path = tmp_path / "px4.yaml"
    path.write_text(yaml.safe_dump(px4_data(), sort_keys=False))

    async def scenario():
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
            await m.add_any_connection(f"udpin://127.0.0.1:{base_port}")
            system = await m.first_autopilot(timeout_s=10.0)
            assert system is not None, "MAVSDK discovered no autopilot"
            await fly_offboard(system, 0, roll_deg=20.0, mission=path)

    with plant_sim_process(tmp_path / "plant-sim.log", "--base-port", base_port, mission=path):
        asyncio.run(asyncio.wait_for(scenario(), 15.0))
