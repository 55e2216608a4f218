"""mavwire packs and parses exactly as pymavlink does: every message of the dialect, streams cut anywhere, garbage."""

import math
import random
import struct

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


def signed_pair():
    """A sender and a receiver signing with one key, and a LOCAL_POSITION_NED packet the sender signed."""
    key = bytes(range(1, 33))
    sender, receiver = mavlink.MAVLink(None, srcSystem=2, srcComponent=1), mavlink.MAVLink(None)
    receiver.robust_parsing = True
    SignedLink(sender, key)
    SignedLink(receiver, key)
    return sender, receiver, mavwire.pack(sender, sender.local_position_ned_encode(5, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0))


def test_signed_links_go_through_pymavlink_and_verify():
    sender, receiver, packet = signed_pair()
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


def bits(value):
    """A decoded field compared bit for bit: floats by their IEEE bytes (NaN payloads too), lists elementwise."""
    if isinstance(value, list):
        return [bits(v) for v in value]
    return ("f", struct.pack("<d", value)) if isinstance(value, float) else value


def random_frame(cls, rng: random.Random, extra_bytes: int = 0) -> bytes:
    """A frame of ``cls`` from random payload bytes (zeros often, so that MAVLink 2 trims trailing ones),
    with ``extra_bytes`` past the dialect's fields (a newer sender's extensions)."""
    size = min(cls.unpacker.size + extra_bytes, 255)
    payload = bytes(rng.randrange(256) if rng.random() < 0.6 else 0 for _ in range(size))
    if rng.random() < 0.3:  # a long run of zeros at the end: a short MAVLink 2 payload
        cut = rng.randrange(1, size + 1)
        payload = payload[:cut] + bytes(size - cut)
    return mavwire.frame(payload, cls.id, cls.crc_extra, rng.randrange(256), rng.randrange(1, 256),
                         rng.randrange(256))[0]


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.msgname)
def test_fleet_parse_gives_pymavlinks_fields_bit_for_bit_for_every_message(cls):
    rng = random.Random(1000 + cls.id)
    frames = [random_frame(cls, rng, extra_bytes=rng.choice([0, 0, 0, 3])) for _ in range(12)]
    frames.append(mavwire.frame(bytes(cls.unpacker.size), cls.id, cls.crc_extra, 0, 1, 1)[0])  # all zero: 1 byte
    for _ in range(3):  # float fields of every kind: NaN, inf, denormal, -0.0 at random places
        payload = bytearray(rng.randrange(256) for _ in range(cls.unpacker.size))
        for at in range(0, len(payload) - 3, 4):
            if rng.random() < 0.3:
                payload[at:at + 4] = rng.choice([b"\x00\x00\xc0\x7f", b"\x01\x00\x80\x7f", b"\x00\x00\x80\xff",
                                                 b"\x01\x00\x00\x00", b"\x00\x00\x00\x80"])
        frames.append(mavwire.frame(bytes(payload), cls.id, cls.crc_extra, 7, 9, 1)[0])
    senders = [mavwire.Parser(mavlink.MAVLink(None)) for _ in range(3)]
    batch = mavwire.parse_fleet([(senders[i % 3], f) for i, f in enumerate(frames)])
    want = [mavlink.MAVLink(None).parse_buffer(f)[0] for f in frames]
    assert [state(m) for m in batch.messages()] == [state(m) for m in want]
    assert [kind for _, kind, _ in batch.events] == [cls.id] * len(frames)  # every one decoded in numpy
    rows = batch.rows[cls.id]
    for name in cls.fieldnames:  # a char array: its bytes, which pymavlink keeps beside the text it makes of them
        assert bits(rows[name].tolist()) == [bits(getattr(m, f"_{name}_raw", getattr(m, name))) for m in want], name
    assert rows.system.tolist() == [m.get_srcSystem() for m in want]
    assert rows.component.tolist() == [m.get_srcComponent() for m in want]
    assert rows.seq.tolist() == [m.get_seq() for m in want]
    assert sum(p.mav.total_packets_received for p in senders) == len(frames)


@pytest.mark.parametrize("seed", range(12))
def test_fleet_parse_of_damaged_streams_is_each_parsers_parse(seed):
    """Several senders' damaged streams, cut anywhere and interleaved: the messages, the bytes each parser
    holds and its counters are those of pymavlink parsing each sender's chunks in order."""
    rng = random.Random(seed)
    senders = 3
    cuts = []
    for _ in range(senders):
        data = stream(rng, 30)
        at = sorted(rng.sample(range(1, len(data)), 8))
        cuts.append([data[a:b] for a, b in zip([0, *at], [*at, len(data)])])
    order = [s for s in range(senders) for _ in cuts[s]]
    rng.shuffle(order)
    slow = [mavlink.MAVLink(None) for _ in range(senders)]
    fast = [mavlink.MAVLink(None) for _ in range(senders)]
    for mav in slow + fast:
        mav.robust_parsing = True
    parsers = [mavwire.Parser(m) for m in fast]
    taken = [0] * senders
    chunks, want = [], []
    for count, s in enumerate(order, 1):
        chunk = cuts[s][taken[s]]
        taken[s] += 1
        chunks.append((parsers[s], chunk))
        want.extend(slow[s].parse_buffer(chunk) or [])
        if count % 5 == 0 or count == len(order):  # several batches, each parser's state carried over
            got = mavwire.parse_fleet(chunks).messages()
            assert [state(m) for m in got] == [state(m) for m in want]
            chunks, want = [], []
    for a, b in zip(fast, slow):
        assert bytes(a.buf[a.buf_index:]) == bytes(b.buf[b.buf_index:])
        assert (a.total_bytes_received, a.total_packets_received, a.total_receive_errors) == (
            b.total_bytes_received, b.total_packets_received, b.total_receive_errors)


def test_fleet_parse_rejects_corrupted_frames_as_pymavlink_does():
    mav = mavlink.MAVLink(None, srcSystem=4, srcComponent=1)
    good = mav.local_position_ned_encode(5, 1.0, 2.0, 3.0, 0.5, 0.0, 0.0).pack(mav)
    rng = random.Random(5)
    damaged = []
    for _ in range(200):
        frame = bytearray(good)
        for _ in range(rng.randrange(1, 3)):
            frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
        damaged.append(bytes(frame))
    damaged.append(good[:-1])  # cut short
    damaged.append(good + good[:5])  # a whole frame and the start of the next
    for frame in damaged:
        slow, fast = mavlink.MAVLink(None), mavlink.MAVLink(None)
        slow.robust_parsing = fast.robust_parsing = True
        want = slow.parse_buffer(frame) or []
        batch = mavwire.parse_fleet([(mavwire.Parser(fast), frame)])
        assert [state(m) for m in batch.messages()] == [state(m) for m in want]
        for (_, kind, _), m in zip(batch.events, want):  # what pymavlink refuses never reaches the columns
            assert kind == -1 or m.get_type() == "LOCAL_POSITION_NED"
        assert bytes(fast.buf[fast.buf_index:]) == bytes(slow.buf[slow.buf_index:])


def test_fleet_parse_leaves_signed_links_to_pymavlink():
    sender, receiver, packet = signed_pair()
    batch = mavwire.parse_fleet([(mavwire.Parser(receiver), packet)])
    assert not batch.rows and [kind for _, kind, _ in batch.events] == [-1]
    (msg,) = batch.messages()
    assert msg.get_type() == "LOCAL_POSITION_NED" and msg.get_signed()
    unsigned = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    (bad,) = mavwire.parse_fleet([(mavwire.Parser(receiver), unsigned.heartbeat_encode(1, 2, 3, 4, 5).pack(
        unsigned))]).messages()
    assert bad.get_type() == "BAD_DATA"


def test_a_tail_returning_none_drops_its_whole_chunk():
    mav = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    good = mav.heartbeat_encode(1, 2, 3, 4, 5).pack(mav)
    parsers = [mavwire.Parser(mavlink.MAVLink(None)) for _ in range(2)]
    batch = mavwire.parse_fleet([(parsers[0], good + b"\x01garbage"), (parsers[1], good)],
                                tail=lambda c, data: None)
    assert [c for c, _, _ in batch.events] == [1]
