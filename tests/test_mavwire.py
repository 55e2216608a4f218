"""mavwire packs and parses exactly as pymavlink does: every message of the dialect, streams cut anywhere, garbage."""

import math
import random

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

import mavwire
from mission.signing import SignedLink


def state(msg) -> dict:
    """Everything a message carries, its header's attributes included (repr: NaN equals NaN)."""
    d = {k: repr(v) for k, v in vars(msg).items() if k != "_header"}
    d["_header"] = vars(msg._header)
    d["class"] = type(msg).__name__
    return d


def random_message(cls, rng: random.Random):
    """A message of ``cls`` from random payload bytes, decoded by pymavlink (so every field is of its type)."""
    mav = mavlink.MAVLink(None, srcSystem=rng.randrange(1, 256), srcComponent=rng.randrange(256))
    payload = bytes(rng.randrange(256) if rng.random() < 0.7 else 0 for _ in range(cls.unpacker.size))
    frame, _ = mavwire.frame(payload, cls.id, cls.crc_extra, rng.randrange(256), mav.srcSystem, mav.srcComponent)
    (msg,) = mavlink.MAVLink(None).parse_buffer(frame)
    return msg


CLASSES = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.msgname)
def test_pack_and_parse_match_pymavlink_for_every_message(cls):
    rng = random.Random(cls.id)
    for _ in range(3):
        msg = random_message(cls, rng)
        seq, sysid, compid = rng.randrange(256), rng.randrange(1, 256), rng.randrange(256)
        slow_mav, fast_mav = (mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid) for _ in range(2))
        slow_mav.seq = fast_mav.seq = seq
        fast_msg = random_message(cls, random.Random(0)).__class__.__new__(cls)
        fast_msg.__dict__.update(vars(msg))
        expected = msg.pack(slow_mav)
        assert mavwire.pack(fast_mav, fast_msg) == expected
        assert state(fast_msg) == state(msg)  # header, payload, buffer and CRC left as pymavlink leaves them
        slow, fast = mavlink.MAVLink(None), mavlink.MAVLink(None)
        want = slow.parse_buffer(expected)
        got = mavwire.Parser(fast).parse(expected)
        assert [state(m) for m in got] == [state(m) for m in want]
        assert (fast.total_bytes_received, fast.total_packets_received) == (slow.total_bytes_received,
                                                                           slow.total_packets_received)


def stream(rng: random.Random, count: int) -> bytes:
    """Packets of the lockstep's kinds with some damage: garbage, a bad CRC, an unknown id, a MAVLink 1 packet."""
    mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    out = bytearray()
    for k in range(count):
        kind = rng.randrange(8)
        if kind == 0:
            out += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 20)))  # garbage
            continue
        msg = rng.choice([mav.local_position_ned_encode(k, 1.5, -2.0, -30.0, 0.1, 0.2, 0.0),
                          mav.debug_vect_encode(b"DIST", 1000 * k, 0.01, -0.02, 0.3),
                          mav.heartbeat_encode(1, 12, 129, 6 << 16, 4),
                          mav.statustext_encode(4, b"Offboard lost: failsafe, switching to HOLD"),
                          mav.set_attitude_target_encode(k, 3, 1, 5, [0.9, 0.1, 0.0, 0.42], 0.0, 0.2, 0.0, 0.5)])
        packet = bytearray(msg.pack(mav, force_mavlink1=kind == 1))
        mav.seq = (mav.seq + 1) % 256
        if kind == 2:
            packet[-1] ^= 0x5A  # bad CRC
        elif kind == 3:
            packet[7] = 0xEE  # an id the dialect does not know
        out += packet
    return bytes(out)


@pytest.mark.parametrize("seed", range(12))
def test_a_damaged_stream_cut_anywhere_parses_as_pymavlink_parses_it(seed):
    rng = random.Random(seed)
    data = stream(rng, 40)
    cuts = sorted(rng.sample(range(1, len(data)), 15))
    chunks = [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)])]
    slow, fast = (mavlink.MAVLink(None) for _ in range(2))
    for mav in (slow, fast):
        mav.robust_parsing = True
    parser = mavwire.Parser(fast)
    for chunk in chunks:
        want = slow.parse_buffer(chunk) or []
        got = parser.parse(chunk)
        assert [state(m) for m in got] == [state(m) for m in want]
        assert bytes(fast.buf[fast.buf_index:]) == bytes(slow.buf[slow.buf_index:])  # the same partial frame held
    assert (fast.total_bytes_received, fast.total_packets_received, fast.total_receive_errors) == (
        slow.total_bytes_received, slow.total_packets_received, slow.total_receive_errors)


def test_without_robust_parsing_garbage_raises_as_in_pymavlink():
    good = mavlink.MAVLink(None, srcSystem=1).heartbeat_encode(1, 12, 0, 0, 3).pack(mavlink.MAVLink(None, 1))
    with pytest.raises(mavlink.MAVError, match="invalid MAVLink prefix"):
        mavwire.Parser(mavlink.MAVLink(None)).parse(good + b"\x00garbage")


def test_signed_links_go_through_pymavlink_and_verify():
    key = bytes(range(1, 33))
    sender, receiver = mavlink.MAVLink(None, srcSystem=2, srcComponent=1), mavlink.MAVLink(None)
    receiver.robust_parsing = True
    SignedLink(sender, key)
    SignedLink(receiver, key)
    packet = mavwire.pack(sender, sender.local_position_ned_encode(5, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0))
    assert packet[2] & mavlink.MAVLINK_IFLAG_SIGNED  # pymavlink signed it
    (msg,) = mavwire.Parser(receiver).parse(packet)
    assert msg.get_type() == "LOCAL_POSITION_NED" and msg.get_signed()
    (bad,) = mavwire.Parser(receiver).parse(packet[:-1] + bytes([packet[-1] ^ 1]))
    assert bad.get_type() == "BAD_DATA"


@pytest.mark.parametrize("rows", [1, 5, mavwire.NUMPY_ROWS, 300])
def test_row_packer_equals_packing_each_message(rows):
    rng = np.random.default_rng(rows)
    position = rng.normal(0.0, 50.0, (rows, 3))
    position[0] = 0.0  # an all-zero payload but for the time: trailing zeros trimmed
    seq = rng.integers(0, 256, rows)
    system = np.arange(1, rows + 1) % 256
    lpn = mavwire.RowPacker(mavlink.MAVLink_local_position_ned_message)
    dist = mavwire.RowPacker(mavlink.MAVLink_debug_vect_message)
    got_lpn = lpn.pack(seq, system, 1, (1234, *position.T, *(-position.T)))
    got_dist = dist.pack(seq, system, 1, (0, *position.T, b"DIST"))
    for r in range(rows):
        mav = mavlink.MAVLink(None, srcSystem=int(system[r]), srcComponent=1)
        mav.seq = int(seq[r])
        x, y, z = position[r].tolist()
        assert got_lpn[r] == mav.local_position_ned_encode(1234, x, y, z, -x, -y, -z).pack(mav)
        assert got_dist[r] == mav.debug_vect_encode(b"DIST", 0, x, y, z).pack(mav)


def test_row_packer_rounds_to_float32_as_struct_does():
    values = np.array([math.pi, 1e-45, 3.4028234e38, -0.0, 1.0000001])
    packer = mavwire.RowPacker(mavlink.MAVLink_debug_vect_message)
    wide = packer.pack([0] * 40, [1] * 40, 1, (7, np.resize(values, 40), 0.0, 0.0, b"X"))
    narrow = packer.pack([0] * 5, [1] * 5, 1, (7, values, 0.0, 0.0, b"X"))
    assert wide[:5] == narrow
