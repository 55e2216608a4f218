"""The ground station's link against the emulator over in-memory pipes: routing, commands, loss, tlog."""

from functools import partial

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.flight.embedded import lockstep_transport
from gcs.link.errors import LinkError
from gcs.link.network import PipeConnection
from gcs.link.transport import MavlinkTransport, SimClock
from gcs.link.vehicles import Link
from mission import load_mission
from plant_sim.emulator import Emulator
from tests.conftest import MISSIONS, mission_variant, tlog_messages


@pytest.fixture
def paper():
    return load_mission(MISSIONS / "paper.yaml")


def _link(mission, shared=False, tlog=None):
    """An emulator and a link to it: one pipe per vehicle, or one pipe shared by all (a radio)."""
    emu, clock = Emulator(mission), SimClock()
    if shared:
        def write(data):
            for i in range(len(emu.sysids)):  # a broadcast medium: every vehicle hears every packet
                emu.receive(i, data)
        pipes = [PipeConnection("radio", write, lambda: [p for i in range(len(emu.sysids)) for p in emu.outgoing(i)],
                                tlog)]
    else:
        pipes = [PipeConnection(f"pipe:{s}", partial(emu.receive, i), partial(emu.outgoing, i), tlog)
                 for i, s in enumerate(emu.sysids)]
    link = Link(pipes, [(v.id, v.label) for v in mission.vehicles], clock=clock, sleep=lambda s: None)
    emu.advance(0.0)
    return emu, clock, link


def _run(emu, clock, link, seconds, dt=0.02):
    for _ in range(round(seconds / dt)):
        emu.advance(dt)
        clock.t += dt
        link.service()


@pytest.mark.parametrize("shared", [False, True])
def test_state_in_enu_and_routing_by_system_id(paper, shared):
    emu, clock, link = _link(paper, shared)
    link.wait_for_vehicles(1.0)
    for i, v in enumerate(paper.vehicles):
        status = link.vehicles[v.id]
        assert status.mode == "HOLD" and not status.armed
        np.testing.assert_allclose(status.position, v.position_m, atol=1e-5)
        np.testing.assert_allclose(status.disturbance, emu.fleet.disturbance()[i], atol=1e-6)
    assert link.command(3, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1]) == mavlink.MAV_RESULT_ACCEPTED
    _run(emu, clock, link, 1.0)
    assert [link.vehicles[v.id].armed for v in paper.vehicles] == [False, False, True, False]


def test_refusal_and_silence_are_one_clear_error(paper):
    emu, clock, link = _link(paper)
    link.wait_for_vehicles(1.0)
    with pytest.raises(LinkError, match=r"UAV2 \(sysid 2\) refused OFFBOARD: DENIED"):
        link.require(2, mavlink.MAV_CMD_DO_SET_MODE, [1, 6, 0], "OFFBOARD")
    silent = Link([PipeConnection("void", lambda b: None, lambda: [])], [(1, "UAV1")], clock=SimClock(),
                  sleep=lambda s: None)
    with pytest.raises(LinkError, match=r"UAV1 \(sysid 1\) did not acknowledge MAV_CMD_COMPONENT_ARM_DISARM "
                                        r"after 4 tries"):
        silent.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1])
    with pytest.raises(LinkError, match=r"no answer within 2 s from UAV1 \(sysid 1: no heartbeat\) on void"):
        silent.wait_for_vehicles(2.0)


def test_silenced_vehicle_is_lost_within_3_5_s_and_comes_back(paper):
    emu, clock, link = _link(paper)
    link.wait_for_vehicles(1.0)
    muted = link.connections[1]
    read = muted._read_bytes
    muted._read_bytes = lambda: (read(), [])[1]  # UAV2's packets vanish
    lost_at = None
    for k in range(1, 300):
        emu.advance(0.02)
        clock.t = k * 0.02
        link.service()
        if link.vehicles[2].lost:
            lost_at = clock.t
            break
    assert lost_at is not None and 3.0 < lost_at <= 3.5
    assert not any(link.vehicles[s].lost for s in (1, 3, 4))
    assert link.events[-1][1].startswith("UAV2 (sysid 2) lost: no heartbeat for 3.")
    muted._read_bytes = read
    _run(emu, clock, link, 1.2)
    assert not link.vehicles[2].lost and "back" in link.events[-1][1]


def test_system_ids_beyond_255_are_refused():
    with pytest.raises(LinkError, match="UAV300: MAVLink system ids are 1..255, not 300"):
        Link([], [(300, "UAV300")])


def test_tlog_reads_back_with_pymavlink(paper, tmp_path):
    from gcs.flight import assemble
    from gcs.flight.runner import fly

    path = mission_variant(tmp_path, "paper.yaml", run={"duration_s": 2.0})
    mission = load_mission(path)
    transport = lockstep_transport(mission, tmp_path / "run.tlog")
    fly(mission, assemble.Configuration("cbf", "ido"), transport)
    transport.close()
    counts, sources, stamps = {}, {}, []
    for m in tlog_messages(tmp_path / "run.tlog"):
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
        sources.setdefault(m.get_type(), set()).add(m.get_srcSystem())
        stamps.append(m._timestamp)
    n, ticks = len(mission.vehicles), 101  # 2 s at 50 Hz, t = 0 included
    assert counts["SET_ATTITUDE_TARGET"] == n * ticks
    assert counts["LOCAL_POSITION_NED"] == n * ticks
    assert counts["DEBUG_VECT"] == n * ticks
    assert counts["HEARTBEAT"] == n * 3 + n * 3  # vehicles at t = 0, 1, 2 s; the GCS on each of n pipes
    assert counts["COMMAND_LONG"] == counts["COMMAND_ACK"] == n * 5  # 2 intervals, OFFBOARD, arm, HOLD
    assert sources["SET_ATTITUDE_TARGET"] == {255} and sources["LOCAL_POSITION_NED"] == {1, 2, 3, 4}
    assert np.all(np.diff(stamps) >= 0) and stamps[-1] - stamps[0] == pytest.approx(2.0, abs=0.05)


def test_lockstep_notices_a_missing_position(paper):
    transport = lockstep_transport(paper)
    pipe = transport.link.connections[0]
    pipe._read_bytes, pipe.read_many = (lambda: []), None  # read alone, and nothing arrives
    transport._step_plant(0.02)
    transport._ticks += 1
    with pytest.raises(LinkError, match="lockstep: no position of time 20 ms from UAV1"):
        transport.read_states()
    transport.close()


def test_transport_refuses_to_start_without_vehicles(paper):
    link = Link([PipeConnection("void", lambda b: None, lambda: [])], [(v.id, v.label) for v in paper.vehicles],
                clock=SimClock(), sleep=lambda s: None)
    with pytest.raises(LinkError, match="no answer within 0.1 s from UAV1"):
        MavlinkTransport(paper, link, step_plant=lambda dt: None, sim_clock=SimClock(), connect_timeout_s=0.1)


def test_lockstep_at_a_rate_that_is_not_whole_milliseconds(tmp_path):
    from gcs.flight import assemble
    from gcs.flight.runner import fly

    mission = load_mission(mission_variant(tmp_path, "paper.yaml", run={"duration_s": 2.0, "control_rate_hz": 30}))
    transport = lockstep_transport(mission)
    rec = fly(mission, assemble.Configuration("cbf", "ido"), transport)
    transport.close()
    assert rec.complete and len(rec.time) == 61
    np.testing.assert_allclose(np.diff(rec.time), 1 / 30, atol=1e-9)


def test_least_lag_is_the_minimum_of_the_lag_window_as_lags_come_and_go():
    from gcs.link.vehicles import LAG_WINDOW, VehicleStatus
    v = VehicleStatus(1, "UAV1")
    rng = np.random.default_rng(5)
    lags = np.concatenate([rng.uniform(0.001, 0.05, 3 * LAG_WINDOW), np.linspace(0.0, 0.1, LAG_WINDOW),
                           np.linspace(0.1, 0.0, 2 * LAG_WINDOW)])  # the least leaves the window, again and again
    for k, lag in enumerate(lags):
        v.add_lag(float(lag))
        np.testing.assert_allclose(v.least_lag, lags[max(0, k + 1 - LAG_WINDOW):k + 1].min(), rtol=0, atol=0)
    assert len(v.lags) == LAG_WINDOW


@pytest.mark.parametrize("pipes, shared", [(3, True), (40, True), (40, False)])
def test_the_heartbeat_goes_to_every_pipe_as_connection_send_packs_it(pipes, shared):
    """The ground station's 1 Hz HEARTBEAT, packed for all pipes at once (one write_many call where they share
    it, in numpy from NUMPY_ROWS pipes on): on each pipe pymavlink's packet of its own sequence number."""
    written, calls = [], []

    def write_many(items):
        calls.append(len(items))
        written.extend(items)
    conns = [PipeConnection(f"pipe:{i}", lambda data, i=i: written.append((i, data)), lambda: [],
                            write_many=write_many if shared else None, key=i) for i in range(pipes)]
    rng = np.random.default_rng(pipes)
    for conn in conns:
        conn.mav.seq = int(rng.integers(0, 256))
    before = [conn.mav.seq for conn in conns]
    link = Link(conns, [], clock=lambda: 0.0, sleep=lambda s: None)
    link.service()
    assert calls == ([pipes] if shared else [])
    assert [i for i, _ in written] == list(range(pipes))
    for (_, data), seq, conn in zip(written, before, conns):
        mav = mavlink.MAVLink(None, srcSystem=conn.mav.srcSystem, srcComponent=conn.mav.srcComponent)
        mav.seq = seq
        assert data == mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                         mavlink.MAV_STATE_ACTIVE, 3).pack(mav)
        assert conn.mav.seq == (seq + 1) % 256 and conn.mav.total_packets_sent == 1
        assert conn.mav.total_bytes_sent == len(data)
