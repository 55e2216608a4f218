"""Fuzzing the ground station's receive path: hostile bytes never crash Link.poll or poison a state.

The rule (gcs.link.vehicles): a non-finite position, velocity or DIST sample
is refused and counted (``rejected_packets["non_finite"]``) and the previous
state stands, so every vehicle's position and velocity are either finite or
still the initial all-NaN of "not heard yet".
"""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from gcs.link.network import PipeConnection, Tlog, UrlConnection
from gcs.link.vehicles import Link
from mission.signing import SignedLink
from tests.fuzz_frames import FUZZ, examples, hostile_datagram, to_ground_station
from tests.ports import free_port

KEY = bytes(range(90, 122))
VEHICLES = [(s, f"UAV{s}") for s in (1, 2, 3, 4)]
EXAMPLES: dict[str, int] = {}


def piped(inbox: list[bytes], signing_key: bytes | None = None) -> Link:
    def read():
        out = list(inbox)
        inbox.clear()
        return out
    pipe = PipeConnection("pipe:fuzz", lambda data: None, read)
    if signing_key is not None:
        pipe.sign(signing_key)
    return Link([pipe], VEHICLES, clock=lambda: 0.0, sleep=lambda s: None)


def known_position(sysid: int = 1) -> bytes:
    """A valid state for vehicle ``sysid``, so that the fuzz also meets a vehicle already heard."""
    return mavlink.MAVLink_local_position_ned_message(20, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0).pack(
        mavlink.MAVLink(None, sysid, 1))


def assert_sane(link: Link) -> None:
    for v in link.vehicles.values():
        for vector in (v.position, v.velocity):
            assert np.isfinite(vector).all() or np.isnan(vector).all(), (v.name, vector)
        assert v.disturbance is None or np.isfinite(v.disturbance).all()
        assert all(np.isfinite(d).all() for _, d in v.truth.values())


def finite_states_of_vehicle_1(datagrams: list[bytes]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(position, velocity) in ENU of every LOCAL_POSITION_NED of system 1 with six finite fields in the
    datagrams, decoded by pymavlink alone (a superset of what the link may take: it also drops stale ones)."""
    parser, states = mavlink.MAVLink(None), []
    parser.robust_parsing = True
    for data in datagrams:
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() == "LOCAL_POSITION_NED" and msg.get_srcSystem() == 1:
                ned = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
                if all(map(np.isfinite, ned)):
                    states.append((np.array([msg.y, msg.x, -msg.z]), np.array([msg.vy, msg.vx, -msg.vz])))
    return states


@FUZZ
@given(datagrams=st.lists(hostile_datagram(to_ground_station()), min_size=1, max_size=5))
def test_fuzz_link_poll_over_a_pipe(datagrams):
    EXAMPLES["Link.poll (pipe)"] = EXAMPLES.get("Link.poll (pipe)", 0) + 1
    inbox = [known_position()]
    link = piped(inbox)
    link.poll()
    heard, heard_velocity = link.vehicles[1].position.copy(), link.vehicles[1].velocity.copy()
    inbox.extend(datagrams)
    link.service()
    assert_sane(link)
    v = link.vehicles[1]
    assert np.isfinite(v.position).all()  # once known, a state never goes back to unknown
    # the previous state stands unless a finite state of vehicle 1 came in: the state is that of one frame
    states = [(heard, heard_velocity)] + finite_states_of_vehicle_1(datagrams)
    assert any(np.array_equal(v.position, p) and np.array_equal(v.velocity, u) for p, u in states), (
        v.position, v.velocity, states)


@FUZZ
@given(data=hostile_datagram(to_ground_station()))
def test_fuzz_signed_link_acts_on_nothing_unsigned(data):
    EXAMPLES["Link.poll (pipe, signed)"] = EXAMPLES.get("Link.poll (pipe, signed)", 0) + 1
    link = piped([data], KEY)
    link.poll()
    for v in link.vehicles.values():
        assert v.heartbeat_at is None and np.isnan(v.position).all() and v.acks == {} and v.messages == []


def test_non_finite_telemetry_is_refused_counted_and_the_previous_state_stands():
    inbox = [known_position()]
    link = piped(inbox)
    link.poll()
    vehicle = mavlink.MAVLink(None, 1, 1)
    inbox += [mavlink.MAVLink_local_position_ned_message(40, np.nan, 0, 0, 0, 0, 0).pack(vehicle),
              mavlink.MAVLink_local_position_ned_message(60, 0, 0, 0, 0, np.inf, 0).pack(vehicle),
              mavlink.MAVLink_debug_vect_message(b"DIST", 20_000, 0, -np.inf, 0).pack(vehicle)]
    link.poll()
    v = link.vehicles[1]
    np.testing.assert_allclose(v.position, [2.0, 1.0, 3.0])  # ENU of NED (1, 2, -3)
    np.testing.assert_allclose(v.velocity, [0.0, 0.5, 0.0])
    assert v.state_boot_ms == 20 and v.disturbance is None
    assert link.rejected_packets() == {"non_finite": 3}


def test_fuzz_url_connection_over_udp():
    """The same hostile datagrams at a real udpin connection, read by Link.poll."""
    cases = examples(hostile_datagram(to_ground_station()))
    port = free_port()
    conn = UrlConnection(f"udpin:127.0.0.1:{port}")
    link = Link([conn], VEHICLES)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for data in [known_position(), *cases]:
            sender.sendto(data or b"\x00", ("127.0.0.1", port))
            link.poll()
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            link.poll()
            time.sleep(0.01)
        assert_sane(link)
        assert np.isfinite(link.vehicles[1].position).all()
    finally:
        sender.close()
        link.close()
    EXAMPLES["Link.poll (UrlConnection udpin)"] = len(cases)


def test_zz_print_fuzz_counts(capsys):
    """Prints the examples run per target by this test run (the counts docs/reliability.md quotes)."""
    with capsys.disabled():
        print("\nfuzz examples:", ", ".join(f"{k}: {n}" for k, n in EXAMPLES.items()))


class _PerMessage(PipeConnection):
    """A pipe that Link.poll reads message by message (Connection.receive), as it reads a connection under
    injected faults: the path the fleet parse must equal."""

    faulty = True


def _ticking():
    """A clock that moves on with every reading (so that the order of the readings shows)."""
    t = [0.0]

    def clock():
        t[0] += 0.001
        return t[0]
    return clock


def _link_state(link: Link) -> list:
    out = [link.rejected_packets()]
    for v in link.vehicles.values():
        out.append(repr((v.position.tolist(), v.velocity.tolist(), v.state_boot_ms, v.state_at, v.sample_at,
                         None if v.disturbance is None else v.disturbance.tolist(), v.disturbance_us,
                         {k: (us, d.tolist()) for k, (us, d) in v.truth.items()}, v.mode, v.armed, v.acks,
                         v.messages, list(v.lags), v.least_lag, v.ignored_states, v.heartbeat_at)))
    return out


@FUZZ
@given(datagrams=st.lists(st.tuples(st.integers(0, 2), hostile_datagram(to_ground_station())), min_size=1,
                          max_size=12), signed=st.booleans())
def test_fuzz_the_fleet_parse_of_link_poll_is_the_per_message_path(datagrams, signed, tmp_path_factory):
    """Three connections' hostile datagrams, polled together: the fleet parse and the per-message path leave
    every vehicle, every rejection count and the tlog the same."""
    EXAMPLES["Link.poll (fleet vs per message)"] = EXAMPLES.get("Link.poll (fleet vs per message)", 0) + 1
    _assert_fleet_parse_is_per_message(datagrams, signed, tmp_path_factory.mktemp("tlog"))


def test_the_fleet_parse_of_link_poll_is_the_per_message_path_for_every_kind_of_telemetry(tmp_path):
    """DIST and names that are not quite it, non-finite values, stale, repeated and reordered samples, several
    vehicles on one connection and several packets in one datagram."""
    for signed in (False, True):
        _assert_fleet_parse_is_per_message(_telemetry(signed), signed, tmp_path / str(signed))


def _telemetry(signed: bool) -> list[tuple[int, bytes]]:
    packers = {s: mavlink.MAVLink(None, s, 1) for s in (1, 2, 3, 9)}
    if signed:  # signed with the links' key, but for vehicle 9's
        for sysid, mav in packers.items():
            SignedLink(mav, KEY if sysid != 9 else bytes(32 * [7]))

    def pack(sysid, msg):
        return msg.pack(packers[sysid])
    lpn, dist = mavlink.MAVLink_local_position_ned_message, mavlink.MAVLink_debug_vect_message
    nan = float("nan")
    datagrams = [
        (0, pack(1, lpn(40, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0)) + pack(1, dist(b"DIST", 40_000, 0.1, 0.2, 0.3))),
        (0, pack(1, dist(b"DIST\x00\x01", 60_000, 1, 2, 3)) + pack(1, dist(b"DISTANCE", 70_000, 9.0, 9.0, 9.0))),
        (0, pack(1, lpn(60, 1.5, 2.0, -3.0, 0.5, 0.0, 0.0))),
        (0, pack(1, lpn(50, 9.0, 9.0, -9.0, 0.5, 0.0, 0.0))),  # older than the newest: ignored
        (0, pack(1, lpn(60, 9.0, 9.0, -9.0, 0.5, 0.0, 0.0))),  # the same time again: ignored
        (1, pack(2, lpn(20, nan, 2.0, -3.0, 0.5, 0.0, 0.0)) + pack(2, lpn(20, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0))),
        (1, pack(2, dist(b"DIST", 20_000, nan, 0.0, 0.0)) + pack(2, dist(b"DIST", 20_000, 0.0, 0.0, 0.1))),
        (1, pack(3, lpn(30, 4.0, 2.0, -3.0, 0.5, 0.0, 0.0)) + pack(9, lpn(30, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0))),
        (2, pack(3, dist(b"DIST", 30_000, 0.0, 0.0, 0.1)) + pack(3, dist(b"DIST", 10_000, 0.0, 0.0, 0.2))),
        (2, pack(3, mavlink.MAVLink_heartbeat_message(1, 12, 129, 6 << 16, 4, 3))),
        (2, pack(3, mavlink.MAVLink_attitude_message(30, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0))),
    ]
    datagrams += [(2, pack(3, dist(b"DIST", 1000 * t, 0.0, 0.0, 0.1))) for t in range(100, 400, 3)]  # past the window
    datagrams += [(2, pack(3, dist(b"DIST", 1000 * t, 0.0, 0.0, 0.1))) for t in range(399, 300, -7)]  # out of order
    datagrams += [(2, pack(3, dist(b"DIST", 1000 * t, 0.0, 0.0, 0.1))) for t in range(400, 420)]
    return datagrams


def _assert_fleet_parse_is_per_message(datagrams, signed: bool, folder) -> None:
    folder.mkdir(exist_ok=True)
    links, inboxes, tlogs = [], [], []
    for kind in (PipeConnection, _PerMessage):
        boxes = [[known_position(1), known_position(2)], [], []]
        tlog = Tlog(folder / f"{kind.__name__}.tlog")
        conns = [kind(f"pipe:{k}", lambda data: None, lambda box=box: [box.pop(0) for _ in range(len(box))], tlog)
                 for k, box in enumerate(boxes)]
        if signed:
            for conn in conns:
                conn.sign(KEY)
        links.append(Link(conns, VEHICLES, clock=_ticking(), sleep=lambda s: None))
        inboxes.append(boxes)
        tlogs.append(tlog)
    for link, boxes in zip(links, inboxes):
        link.poll()
        for k, data in datagrams:
            boxes[k].append(data)
        link.poll()
    for tlog in tlogs:
        tlog.close()
    assert _link_state(links[0]) == _link_state(links[1])
    logged = [tlog.path.read_bytes() for tlog in tlogs]
    assert [x[8:] for x in _tlog_packets(logged[0])] == [x[8:] for x in _tlog_packets(logged[1])]  # but the times


def _tlog_packets(data: bytes) -> list[bytes]:
    """A tlog's records (8-byte time and the packet) split by the packets' own lengths."""
    out, k = [], 0
    while k < len(data):
        n = 8 + data[k + 9] + 12 + (13 if data[k + 10] & 1 else 0) if data[k + 8] == 0xFD else 8 + data[k + 9] + 8
        out.append(data[k:k + n])
        k += n
    return out


def test_the_dist_window_keeps_the_latest_samples_whatever_their_order():
    """TRUTH_WINDOW samples are kept per vehicle: the latest in time, also after late and repeated ones."""
    from gcs.link.vehicles import TRUTH_WINDOW
    rng = np.random.default_rng(1)
    times = list(range(0, 150)) + rng.integers(0, 300, 200).tolist() + list(range(300, 310)) + [5, 305, 2]
    inbox = []
    link = piped(inbox)
    mav = mavlink.MAVLink(None, 1, 1)
    for t in times:
        inbox.append(mavlink.MAVLink_debug_vect_message(b"DIST", 1000 * t + 7, 0.0, 0.0, 0.1).pack(mav))
    link.poll()
    assert sorted(link.vehicles[1].truth) == sorted(set(times))[-TRUTH_WINDOW:]


@pytest.mark.parametrize("joined", [False, True], ids=["pipes", "datagrams"])
def test_the_sample_pairs_of_link_poll_are_handled_as_the_event_loop_handles_them(monkeypatch, joined):
    """The lockstep tick, each vehicle's LOCAL_POSITION_NED and then its DEBUG_VECT in chunks of their own (or,
    ``joined``, in one, as plant-sim's datagrams carry them), handled pair by pair (Link._samples): every vehicle
    as event by event, under a clock that moves with every reading; with stale, repeated, non-finite and
    not-DIST samples, a vehicle nobody flies and telemetry nobody reads among them, and batches that are not
    such pairs (a heartbeat, a DIST missing, a DIST before its position in one chunk)."""
    lpn, dist = mavlink.MAVLink_local_position_ned_message, mavlink.MAVLink_debug_vect_message
    nan = float("nan")
    packers = {s: mavlink.MAVLink(None, s, 1) for s in (1, 2, 3, 9)}
    ticks = []
    for k in range(80):  # past the DIST window
        tick = []
        for s in (1, 2, 3, 9):
            t = 20 * k if not (s == 2 and k == 5) else 20 * (k - 2)  # vehicle 2 once sends a stale state
            x = nan if (s == 3 and k == 4) else 1.0 + k
            name = b"DIST" if not (s == 1 and k == 7) else b"DISX"
            tick.append((s, lpn(t, x, 2.0, -3.0, 0.5, 0.0, 0.1).pack(packers[s])))
            tick.append((s, dist(name, 1000 * t + 3, 0.01 * k, 0.0, nan if (s == 2 and k == 9) else 0.1)
                         .pack(packers[s])))
            if k % 3 == 0:
                tick.append((s, mavlink.MAVLink_attitude_message(t, 0.1, 0.2, 0.3, 0, 0, 0).pack(packers[s])))
        if k == 6:
            tick.append((1, mavlink.MAVLink_heartbeat_message(1, 12, 129, 6 << 16, 4, 3).pack(packers[1])))
        if k == 8:
            tick = tick[:-1]  # vehicle 9's DIST is missing
        if k == 30:  # vehicle 3's DIST of this instant comes twice
            tick.insert(6, (3, dist(b"DIST", 1000 * 20 * k + 3, 0.5, 0.0, 0.1).pack(packers[3])))
        if k == 40:  # vehicle 2's DIST before its position
            tick[2:4] = tick[3:1:-1]
        if joined:  # each vehicle's messages of the tick in one chunk
            chunks = []
            for s, data in tick:
                if chunks and chunks[-1][0] == s:
                    chunks[-1] = (s, chunks[-1][1] + data)
                else:
                    chunks.append((s, data))
            tick = chunks
        ticks.append(tick)
    pipe_of = {1: 0, 2: 1, 3: 2, 9: 2}
    states, paired = [], []
    for pairs in (True, False):
        def offered(self, *args, samples=Link._samples, pairs=pairs):
            return paired.append(samples(self, *args)) or paired[-1] if pairs else False
        monkeypatch.setattr(Link, "_samples", offered)
        boxes = [[], [], []]
        conns = [PipeConnection(f"pipe:{k}", lambda data: None, lambda box=box: [box.pop(0) for _ in range(len(box))])
                 for k, box in enumerate(boxes)]
        link = Link(conns, VEHICLES[:3], clock=_ticking(), sleep=lambda s: None)
        for tick in ticks:
            for s, data in tick:
                boxes[pipe_of[s]].append(data)
            link.poll()
        states.append(_link_state(link) + [(v.truth_newest, v.truth_in_order, v.resync, list(v.lag_minima))
                                           for v in link.vehicles.values()])
    assert states[0] == states[1]
    assert 50 <= paired.count(True) < len(paired) == len(ticks) and states[0][0]  # most ticks taken, some rejected
