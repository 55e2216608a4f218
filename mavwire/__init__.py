"""MAVLink 2 packing and parsing, byte for byte pymavlink's, without its per-byte Python.

pymavlink's ``MAVLink.parse_buffer`` walks each packet through two calls of
its state machine, and ``msg.pack`` builds a header object and a bytearray
per packet.  In a lockstep flight that is most of the wire's cost.  This
module does the same work with fewer Python steps and uses pymavlink's own
generated classes for everything that carries meaning: their ``struct``
unpackers and field orders, their constructors and ``pack`` methods, their
CRC_EXTRA bytes.  The CRC is fastcrc's CRC-16/MCRF4XX, the one pymavlink
itself uses.

- :func:`pack` is ``msg.pack(mav)``: identical bytes and the same state left
  on the message.  With signing on it is pymavlink's own ``pack``.
- :class:`Parser` is ``mav.parse_buffer``: it decodes whole, unsigned,
  CRC-valid frames of known messages itself, and hands everything else (a
  partial frame, garbage, a bad CRC, a signed or unknown packet, anything
  while pymavlink's parser holds bytes) to pymavlink, from that byte on.
  So its messages, errors and buffered state are pymavlink's.
- :class:`RowPacker` packs one message type for many vehicles at once from
  arrays: an emulator's fleet-wide telemetry, a ground station's set-points.
- :func:`parse_fleet` is ``Parser.parse`` of many connections' chunks at
  once: the frames it decodes come back grouped by message type, each type's
  fields as numpy columns (:class:`Rows`), and every message in arrival order.

It imports nothing of the ground station, the emulator or the mission: both
ends use it (docs/development.md, "The import rules").
"""

from __future__ import annotations

import functools
import inspect
import operator
import re
import struct
import types
from collections.abc import Callable, Sequence

import numpy as np
from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink

MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2
HEADER = struct.Struct("<BBBBBBBHB")
"""magic, payload length, incompat flags, compat flags, seq, system, component, msgid (24 bits)."""
HEADER_LEN = 10
MIN_FRAME = HEADER_LEN + 2
NUMPY_ROWS = 32
"""From this many rows on, :class:`RowPacker` builds the payloads in numpy rather than row by row."""


def frame(payload: bytes, msgid: int, extra: int, seq: int, system: int, component: int) -> tuple[bytes, int]:
    """An unsigned MAVLink 2 frame of ``payload`` (trailing zeros trimmed as pymavlink does), and its CRC."""
    trimmed = payload.rstrip(b"\x00") or payload[:1]  # pymavlink keeps at least one byte
    core = _CORE.pack(len(trimmed), 0, 0, seq, system, component, msgid & 0xFFFF, msgid >> 16) + trimmed
    crc = mcrf4xx(core + _BYTE[extra])  # the CRC covers all but the magic byte, then CRC_EXTRA
    return _MAGIC + core + crc.to_bytes(2, "little"), crc


_CORE = struct.Struct(HEADER.format.replace("<B", "<", 1))
"""The header after its magic byte."""
_MAGIC = bytes((MAGIC_V2,))
_BYTE = [bytes((i,)) for i in range(256)]


def pack(mav: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> bytes:
    """``msg.pack(mav)``: the same bytes, and ``msg`` left with the same header, payload, buffer and CRC.

    The message's own generated ``pack`` builds the payload (so special
    fields such as STATUSTEXT's raw text are its business); only the framing
    around it is done here.  ``mav.seq`` is not advanced, as with pymavlink.
    """
    if mav.signing.sign_outgoing or mav.protocol_marker != MAGIC_V2:
        return msg.pack(mav)
    msg._pack = types.MethodType(_frame_message, msg)  # an instance attribute, seen before the class's _pack
    try:
        return msg.pack(mav)
    finally:
        del msg._pack


def _frame_message(msg, mav, crc_extra: int, payload: bytes, force_mavlink1: bool = False) -> bytes:
    """What ``MAVLink_message._pack`` does for an unsigned MAVLink 2 packet."""
    if force_mavlink1:
        return mavlink.MAVLink_message._pack(msg, mav, crc_extra, payload, force_mavlink1)
    msgid = msg._header.msgId
    buf, crc = frame(payload, msgid, crc_extra, mav.seq, mav.srcSystem, mav.srcComponent)
    mlen = buf[1]
    msg._payload = payload[:mlen]
    msg._header = mavlink.MAVLink_header(msgid, 0, 0, mlen, mav.seq, mav.srcSystem, mav.srcComponent)
    msg._msgbuf = bytearray(buf)
    msg._crc = crc
    return buf


class _Decoder:
    """Payload -> message for one generated class, as the end of ``MAVLink.decode`` builds it.

    The message is the class's own constructor's, or, for the classes whose
    constructor only stores the fields (checked on a sample at import),
    the same attributes set in one step.
    """

    def __init__(self, cls):
        self.cls = cls
        self.extra = bytes((cls.crc_extra,))
        self.unpacker = cls.unpacker
        self.size = cls.unpacker.size
        lengths, orders = cls.lengths, cls.orders
        self.flat = sum(lengths) == len(lengths)
        # (first tuple index, count) of each field in constructor order; count 1 also for char arrays
        self.slices = [(sum(lengths[:o]), lengths[o]) for o in orders]
        self.arrange = operator.itemgetter(*orders) if len(orders) > 1 else lambda t: (t[orders[0]],)
        self.chars = [i for i, (tip, _) in enumerate(self.slices) if cls.unpacker.format.count("s") and
                      isinstance(self._sample_tuple()[tip], bytes)]
        self.names = cls.fieldnames
        self.template = None
        sample = self.fields(self._sample_tuple())
        plain = cls(*sample)
        template = {k: v for k, v in vars(plain).items() if k in _BASE_ATTRIBUTES and k != "_header"}
        stored = all(getattr(plain, name) is value for name, value in zip(self.names, sample))
        if stored and set(vars(plain)) == _BASE_ATTRIBUTES | set(self.names):
            self.template = template

    def _sample_tuple(self):
        return self.unpacker.unpack(bytes(self.size))

    def fields(self, t) -> list:
        if self.flat:
            fields = list(self.arrange(t))
        else:
            fields = [t[tip] if n == 1 or isinstance(t[tip], bytes) else list(t[tip:tip + n])
                      for tip, n in self.slices]
        for i in self.chars:
            fields[i] = fields[i].rstrip(b"\x00")
        return fields

    def message(self, payload, header):
        if len(payload) != self.size:
            payload = payload[:self.size] if len(payload) > self.size else payload + bytes(self.size - len(payload))
        fields = self.fields(self.unpacker.unpack(payload))
        if self.template is None:
            msg = self.cls(*fields)
            msg._header.__dict__.update(header)
            return msg
        msg = _new(self.cls)
        d = msg.__dict__
        d.update(self.template)
        d.update(zip(self.names, fields))
        h = _new(mavlink.MAVLink_header)
        h.__dict__.update(header)
        d["_header"] = h
        return msg


_BASE_ATTRIBUTES = set(vars(mavlink.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 0))) - set(
    mavlink.MAVLink_heartbeat_message.fieldnames)
"""What every generated message object holds besides its fields."""


def _new(cls):
    return object.__new__(cls)


_DECODERS = {msgid: _Decoder(cls) for msgid, cls in mavlink.mavlink_map.items()}


class Parser:
    """``mav.parse_buffer(data)``, decoding the frames it can itself and the rest with pymavlink.

    Parameters
    ----------
    mav : pymavlink MAVLink
        The protocol object whose parser state, counters and signing apply.
        With a signing key set, or a callback, every byte goes to pymavlink.
    """

    def __init__(self, mav: mavlink.MAVLink):
        self.mav = mav

    def idle(self) -> bool:
        """Whether this parser may decode frames itself: pymavlink holds no bytes, and neither a signing key nor a
        callback asks for pymavlink's own path."""
        mav = self.mav
        return not mav.buf_len() and mav.signing.secret_key is None and mav.callback is None

    def parse(self, data: bytes) -> list:
        """The messages in ``data`` (any bytes: whole packets, parts of one, garbage), in order."""
        mav = self.mav
        if not self.idle():
            return mav.parse_buffer(data) or []
        data = bytes(data)  # slices are then the payload's bytes, whatever buffer came in
        view = memoryview(data)
        found, k = whole_frames(data, view)
        out = [_message(data, view, *f) for f in found]
        self.count(k, len(out))
        if k < len(data):
            out.extend(mav.parse_buffer(data[k:]) or ())
        return out

    def count(self, nbytes: int, packets: int) -> None:
        """What pymavlink's parser counts of the whole frames decoded here."""
        if nbytes:
            mav = self.mav
            mav.total_bytes_received += nbytes
            mav.total_packets_received += packets
            mav.have_prefix_error = False


def whole_frames(data: bytes, view: memoryview) -> tuple[list[tuple[int, int, _Decoder, int]], int]:
    """The frames at the start of ``data`` that pymavlink would decode to messages: whole, MAVLink 2, unsigned
    (no incompatibility flag), of a known id, with a valid CRC (CRC_EXTRA included); as (start, end, decoder,
    CRC) each, and the offset where they stop (the rest is pymavlink's: garbage, a bad CRC, a part, ...)."""
    out, k, n = [], 0, len(data)
    while n - k >= MIN_FRAME and data[k] == MAGIC_V2 and data[k + 2] == 0:
        end = k + data[k + 1] + MIN_FRAME
        decoder = _DECODERS.get(data[k + 7] | data[k + 8] << 8 | data[k + 9] << 16)
        if end > n or decoder is None:
            break
        crc = data[end - 2] | data[end - 1] << 8
        if crc != mcrf4xx(decoder.extra, mcrf4xx(view[k + 1:end - 2])):
            break  # pymavlink's BAD_DATA, from here on
        out.append((k, end, decoder, crc))
        k = end
    return out, k


def _message(data: bytes, view: memoryview, k: int, end: int, decoder: _Decoder, crc: int):
    """The pymavlink message of the whole frame ``data[k:end]``, equal to ``parse_buffer``'s in every attribute."""
    header = {"mlen": data[k + 1], "seq": data[k + 4], "srcSystem": data[k + 5], "srcComponent": data[k + 6],
              "msgId": decoder.cls.id, "incompat_flags": 0, "compat_flags": data[k + 3]}
    msg = decoder.message(data[k + HEADER_LEN:end - 2], header)
    buf = bytearray(view[k:end])
    msg._msgbuf = buf
    msg._payload = buf[6:-2]  # sic: pymavlink's offset, kept so that the messages are equal in every field
    msg._crc = crc
    return msg


def _numpy_format(fmt: str) -> list[tuple[str, str]]:
    """numpy dtype fields of a little-endian ``struct`` format: ``"<I4fB10s"`` -> [("f0", "<u4"), ...]."""
    codes = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4", "Q": "<u8", "q": "<i8",
             "f": "<f4", "d": "<f8", "c": "S1"}
    fields, count = [], ""
    for ch in fmt.lstrip("<"):
        if ch.isdigit():
            count += ch
            continue
        n = int(count or 1)
        count = ""
        if ch == "s":
            fields.append((f"f{len(fields)}", f"S{n}"))
        else:
            fields.extend((f"f{len(fields)}", codes[ch]) for _ in range(n))
    return fields


@functools.cache
def _wire_plan(cls) -> tuple[list, list[int], list[int], Callable | None]:
    """Constructor defaults; per payload field (struct order) its argument index and array length to expand;
    and, for a message without arrays to expand, one itemgetter doing it all."""
    defaults = [p.default for p in list(inspect.signature(cls.__init__).parameters.values())[1:]]
    kinds = dict(zip(cls.fieldnames, cls.fieldtypes))
    index = [cls.fieldnames.index(name) for name in cls.ordered_fieldnames]
    expand = [n if kinds[name] != "char" else 0 for name, n in zip(cls.ordered_fieldnames, cls.array_lengths)]
    getter = operator.itemgetter(*index) if not any(expand) and len(index) > 1 else None
    return defaults, index, expand, getter


def wire_values(cls, args: Sequence) -> Sequence:
    """The payload's values in ``struct`` order of the message ``cls(*args)`` (its constructor's defaults
    for the arguments not given), as its generated ``pack`` passes them; for :meth:`RowPacker.pack_rows`."""
    defaults, index, expand, getter = _wire_plan(cls)
    full = args if len(args) == len(defaults) else [*args, *defaults[len(args):]]
    if getter is not None:
        return getter(full)
    out = []
    for i, n in zip(index, expand):
        if n:
            out.extend(full[i][:n])
        else:
            out.append(full[i])
    return out


class RowPacker:
    """Pack one message type for many senders at once: row r is one packet from system ``system[r]``.

    The payloads are built in one numpy structured array (the wire layout of
    the class's ``struct`` format); only the trimming, the CRC and the cut
    into packets are per row.  Rows are the same bytes as :func:`pack` of the
    message with the same fields, seq and ids.

    Parameters
    ----------
    cls : pymavlink message class
    """

    def __init__(self, cls):
        self.msgid, self.extra = cls.id, cls.crc_extra
        self.unpacker = cls.unpacker
        self.layout = np.dtype([("header", "u1", HEADER_LEN), *_numpy_format(cls.unpacker.format), ("tail", "u1", 2)])
        self.size = cls.unpacker.size
        assert self.layout.itemsize == HEADER_LEN + self.size + 2, cls

    def pack(self, seq: Sequence[int], system: Sequence[int], component: int | Sequence[int],
             columns: Sequence) -> list[bytes]:
        """Packets of the rows: ``columns`` are the payload's values in wire order (``struct`` order), arrays
        or scalars broadcast over the rows; ``component`` one id for all rows or one each."""
        if len(seq) < NUMPY_ROWS:
            return self._pack_each(seq, system, component, columns)
        n = len(seq)
        rows = np.zeros(n, dtype=self.layout)
        for name, column in zip(self.layout.names[1:-1], columns, strict=True):
            rows[name] = column
        raw = rows.view(np.uint8).reshape(n, -1)
        size, stride = self.size, self.layout.itemsize
        if raw[:, HEADER_LEN + size - 1].all():  # every payload ends in a nonzero byte: none is trimmed
            mlen = size
        else:
            nonzero = raw[:, HEADER_LEN:HEADER_LEN + size] != 0
            used = np.flatnonzero(nonzero.any(axis=0))
            if len(used) and nonzero[:, used[-1]].all():  # the same last nonzero byte in every payload
                mlen = int(used[-1]) + 1
            else:
                mlen = np.where(nonzero.any(axis=1), size - np.argmax(nonzero[:, ::-1], axis=1), 1)
        header = raw[:, :HEADER_LEN]
        header[:, 0], header[:, 1], header[:, 4], header[:, 5], header[:, 6] = MAGIC_V2, mlen, seq, system, component
        header[:, 7], header[:, 8], header[:, 9] = self.msgid & 0xFF, (self.msgid >> 8) & 0xFF, self.msgid >> 16
        buf_of = rows.tobytes
        # each row's CRC_EXTRA after its payload (the CRC covers it), then the CRC in its place; the packets cut at once
        every, start = np.arange(n), np.arange(0, n * stride, stride)
        end = HEADER_LEN + mlen  # one length, or one per row
        raw[every, end] = self.extra
        view = memoryview(buf_of())
        crc = np.fromiter(map(mcrf4xx, map(view.__getitem__, map(slice, (start + 1).tolist(), (start + end + 1).tolist()))),
                          dtype=np.uint16, count=n)
        raw[every, end], raw[every, end + 1] = crc & 0xFF, crc >> 8
        buf = buf_of()
        return list(map(buf.__getitem__, map(slice, start.tolist(), (start + end + 2).tolist())))

    def pack_rows(self, seq: Sequence[int], system: Sequence[int], component: int, rows: Sequence) -> list[bytes]:
        """Packets of rows given as the payload's values in ``struct`` order (:func:`wire_values`)."""
        return [frame(self.unpacker.pack(*row), self.msgid, self.extra, q, sysid, component)[0]
                for row, q, sysid in zip(rows, seq, system)]

    def _pack_each(self, seq, system, component, columns) -> list[bytes]:
        """The same packets with one ``struct`` call per row: cheaper than numpy's set-up for a few rows."""
        n = len(seq)
        values = [np.broadcast_to(c, (n,)).tolist() if not isinstance(c, bytes) else [c] * n for c in columns]
        system, component = (np.broadcast_to(x, (n,)).tolist() for x in (system, component))
        return [frame(self.unpacker.pack(*row), self.msgid, self.extra, s, sysid, comp)[0]
                for row, s, sysid, comp in zip(zip(*values), seq, system, component)]


_DTYPE_CODES = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4", "Q": "<u8", "q": "<i8",
                "f": "<f4", "d": "<f8"}


@functools.cache
def field_dtype(cls) -> np.dtype:
    """The payload of ``cls`` as a numpy structured dtype, read off its ``struct`` format: one field per
    message field, named as pymavlink names it, in wire order (an array field is a subarray, a char array
    ``S<n>``: its bytes with the trailing NULs stripped, as pymavlink keeps them in ``_<name>_raw`` beside
    the text it makes of them)."""
    items = re.findall(r"(\d*)([a-zA-Z])", cls.unpacker.format.lstrip("<"))
    assert len(items) == len(cls.ordered_fieldnames), cls
    fields = []
    for name, (count, code) in zip(cls.ordered_fieldnames, items):
        n = int(count or 1)
        if code in "sc":
            fields.append((name, f"S{n}"))
        else:
            fields.append((name, _DTYPE_CODES[code], (n,)) if n > 1 else (name, _DTYPE_CODES[code]))
    dtype = np.dtype(fields)
    assert dtype.itemsize == cls.unpacker.size, cls
    return dtype


_HEADER_DTYPE = np.dtype([("magic", "u1"), ("mlen", "u1"), ("incompat_flags", "u1"), ("compat_flags", "u1"),
                          ("seq", "u1"), ("system", "u1"), ("component", "u1"), ("msgid", "u1", (3,))])


class Rows:
    """Whole, CRC-valid frames of one message type, from any senders, decoded at once: row r is one packet.

    The payloads are zero-padded to the full size (MAVLink 2 trims trailing
    zeros; bytes past the dialect's fields are dropped), as pymavlink's
    ``decode`` does, and read as one numpy structured array of
    :func:`field_dtype`: ``rows["x"]`` is every packet's ``x`` as pymavlink
    would decode it, bit for bit.  The columns are read when first asked
    for: a type that nobody reads (telemetry a ground station only logs)
    costs no decode.
    """

    def __init__(self, decoder: _Decoder, frames: list[bytes], chunks: list[int] | None = None):
        self.cls = decoder.cls
        self._decoder = decoder
        self.frames = frames
        """Each packet's bytes (what a tlog records)."""
        self.chunks = chunks
        """Each packet's chunk, the index in what :func:`parse_fleet` was given (None outside it)."""

    @functools.cached_property
    def fields(self) -> np.ndarray:
        """Every row's payload as one structured array of :func:`field_dtype`."""
        size = self._decoder.size
        full, zeros = size + MIN_FRAME, bytes(size)
        payloads = b"".join([f[HEADER_LEN:-2] if len(f) == full else (f[HEADER_LEN:-2] + zeros)[:size]
                             for f in self.frames])
        return np.frombuffer(payloads, dtype=field_dtype(self.cls))

    @functools.cached_property
    def _header(self) -> np.ndarray:
        return np.frombuffer(b"".join([f[:HEADER_LEN] for f in self.frames]), dtype=_HEADER_DTYPE)

    @property
    def seq(self) -> np.ndarray:
        """Each row's sequence number."""
        return self._header["seq"]

    @property
    def system(self) -> np.ndarray:
        """Each row's sender system id."""
        return self._header["system"]

    @property
    def component(self) -> np.ndarray:
        """Each row's sender component id."""
        return self._header["component"]

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, name: str) -> np.ndarray:
        """Field ``name`` of every row: (rows,) or, for an array field, (rows, length)."""
        return self.fields[name]

    def message(self, r: int) -> mavlink.MAVLink_message:
        """Row ``r`` as the pymavlink message ``parse_buffer`` gives for it."""
        f = self.frames[r]
        return _message(f, memoryview(f), 0, len(f), self._decoder, f[-2] | f[-1] << 8)


class Batch:
    """What :func:`parse_fleet` found: the decoded frames by message id, and every message in order."""

    def __init__(self, rows: dict[int, Rows], events: list[tuple[int, int, object]]):
        self.rows = rows
        """Message id -> the frames of that type decoded here."""
        self.events = events
        """In arrival order: (chunk index, message id, row of ``rows[message id]``) for a frame decoded here,
        (chunk index, -1, message) for pymavlink's (BAD_DATA, a signed packet, ...)."""

    def messages(self) -> list:
        """Every event as a pymavlink message (as ``parser.parse`` of each chunk gives them), in order."""
        return [self.rows[kind].message(x) if kind >= 0 else x for _, kind, x in self.events]


def parse_fleet(chunks: Sequence[tuple[Parser, bytes]],
                tail: Callable[[int, bytes], list | None] | None = None) -> Batch:
    """``parser.parse(data)`` of every (parser, data) in order, with the frames of each message type decoded
    for all chunks at once (:class:`Rows`).

    A chunk is walked as :meth:`Parser.parse` walks it: its leading whole,
    unsigned, CRC-valid frames are decoded here (when the parser is idle);
    the rest goes to ``tail(chunk index, bytes)``, by default the chunk's
    parser's ``mav.parse_buffer``: garbage, bad CRCs, partial, signed and
    unknown packets are pymavlink's alone.  ``tail`` returning None drops
    the whole chunk (the emulator's rule for a datagram pymavlink chokes on).
    """
    slots: dict[int, tuple[list[bytes], list[int], _Decoder]] = {}
    """Message id -> its frames, their chunks and its decoder."""
    events: list[tuple[int, int, object]] = []

    for c, (parser, data) in enumerate(chunks):
        mav, k, first = parser.mav, 0, len(events)
        if len(mav.buf) == mav.buf_index and mav.signing.secret_key is None and mav.callback is None:  # idle
            if type(data) is not bytes:
                data = bytes(data)
            n = len(data)
            if n >= MIN_FRAME and data[0] == MAGIC_V2 and data[2] == 0 and data[1] + MIN_FRAME == n:
                msgid = data[7] | data[8] << 8 | data[9] << 16  # one whole frame: the usual chunk
                decoder = _DECODERS.get(msgid)
                if decoder is not None and data[-2] | data[-1] << 8 == mcrf4xx(decoder.extra, mcrf4xx(data[1:-2])):
                    slot = slots.get(msgid)  # what the loop below does with whole_frames' one frame, written out
                    if slot is None:
                        slot = slots[msgid] = ([], [], decoder)
                    group = slot[0]
                    events.append((c, msgid, len(group)))
                    group.append(data)
                    slot[1].append(c)
                    mav.total_bytes_received += n
                    mav.total_packets_received += 1
                    mav.have_prefix_error = False
                    continue
            found = whole_frames(data, memoryview(data))[0]
            for start, end, decoder, _ in found:
                msgid = decoder.cls.id
                slot = slots.get(msgid)
                if slot is None:
                    slot = slots[msgid] = ([], [], decoder)
                group = slot[0]
                events.append((c, msgid, len(group)))
                group.append(data[start:end])
                slot[1].append(c)
                k = end
            parser.count(k, len(found))
        if k < len(data):
            rest = data[k:] if k else data
            messages = tail(c, rest) if tail is not None else parser.mav.parse_buffer(rest) or []
            if messages is None:  # its frames stay in the rows, but no event names them
                del events[first:]
                continue
            events.extend((c, -1, m) for m in messages)
    return Batch({msgid: Rows(decoder, group, owners) for msgid, (group, owners, decoder) in slots.items()}, events)
