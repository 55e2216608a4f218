"""MAVLink 2 signing, shared by the ground station and the emulator: the key file and pymavlink's signing.

Both ends of a signed link load the same 32-byte secret key
(:func:`load_signing_key`) and switch pymavlink's own signing on with
:class:`SignedLink`.  The key is never printed: errors name the file and the
problem, never the content.

pymavlink 2.4.50 signs and checks with SHA-256 as the MAVLink 2 spec says
(signature = first 6 bytes of sha256(key + header + payload + crc + link_id +
timestamp)), but two details of its receive path matter here, and
:class:`SignedLink` corrects or works around them without touching the HMAC:

- ``MAVLink.check_signature`` records a packet's timestamp for its stream
  (link id, system, component) *before* it checks the signature.  One forged
  packet with a far-future timestamp would then make every genuine packet of
  that stream look like a replay: a denial of service without the key.  The C
  library checks the signature first.  :class:`SignedLink` restores the
  stream's timestamp whenever the signature fails.
- A rejected packet comes back from the parser (with ``robust_parsing``) as
  ``BAD_DATA`` with reason ``"Invalid signature"``, whatever the cause, and
  pymavlink counts unsigned packets only when an ``allow_unsigned_callback``
  is set.  :class:`SignedLink` tells the causes apart: ``unsigned``,
  ``bad_signature`` (another key, or a corrupted signature) and ``replay`` (a
  timestamp not newer than the last one of its stream, or a new stream more
  than a minute behind, which is pymavlink's rule).  pymavlink checks the
  timestamp first, so a wrong-key packet with an old timestamp counts as a
  replay.
- Packets with a message id the dialect does not know are returned as
  ``UNKNOWN_<id>`` before their CRC or signature is checked: a receiver must
  never act on them (neither end does).

Signature timestamps are in units of 10 us since 2015-01-01 UTC.  Each end
starts from its wall clock and keeps its timestamp at least at the wall clock
when it sends (:meth:`SignedLink.before_send`), so a ground station started
long after the vehicles still finds their streams fresh.
"""

from __future__ import annotations

import string
import time
from collections import Counter
from pathlib import Path

KEY_BYTES = 32
SIGNING_EPOCH_S = 1420070400
"""2015-01-01 00:00:00 UTC, the origin of MAVLink 2 signature timestamps."""
REJECTION_REASONS = ("unsigned", "bad_signature", "replay")
"""Why a signed endpoint rejects a packet."""
_HEX = frozenset(string.hexdigits.encode())


class SigningKeyError(ValueError):
    """A signing key file that cannot be used; the message names the file and the problem (never the key)."""


def load_signing_key(path) -> bytes:
    """The 32-byte secret key in ``path``: 32 raw bytes, or 64 hex characters (trailing whitespace allowed).

    Raises
    ------
    SigningKeyError
        The file is missing, unreadable or not a key; one line naming the file.
    """
    path = Path(path)
    try:
        if path.exists() and not (path.is_file() or path.is_dir()):  # reading a FIFO with no writer never returns
            raise SigningKeyError(f"{path}: is not a regular file (a FIFO, socket or device), not a signing key file")
        data = path.read_bytes()
    except FileNotFoundError:
        raise SigningKeyError(f"{path}: no such signing key file") from None
    except IsADirectoryError:
        raise SigningKeyError(f"{path}: is a directory, not a signing key file") from None
    except OSError as exc:
        raise SigningKeyError(f"{path}: cannot read the signing key file: {exc.strerror or exc}") from None
    return _parse_key(path, data)


def _parse_key(path: Path, data: bytes) -> bytes:
    if len(data) == KEY_BYTES and not set(data) <= _HEX:
        key = data
    else:
        text = data.rstrip(b" \t\r\n")
        if len(text) != 2 * KEY_BYTES:
            raise SigningKeyError(f"{path}: a signing key is {KEY_BYTES} raw bytes or {2 * KEY_BYTES} hex characters, "
                                  f"this file holds {len(data)} bytes")
        if not set(text) <= _HEX:
            raise SigningKeyError(f"{path}: the signing key is {2 * KEY_BYTES} characters long but not hexadecimal")
        key = bytes.fromhex(text.decode("ascii"))
    if not any(key):
        raise SigningKeyError(f"{path}: the signing key is all zeros, which MAVLink reserves for 'signing off'")
    return key


def timestamp_now() -> int:
    """The wall clock as a MAVLink 2 signature timestamp: units of 10 us since 2015-01-01 UTC."""
    return int((max(time.time(), SIGNING_EPOCH_S) - SIGNING_EPOCH_S) * 100_000)


class SignedLink:
    """pymavlink's signing switched on for one ``MAVLink`` object: sign everything, accept only signed packets.

    Parameters
    ----------
    mav : pymavlink MAVLink
        The protocol object to sign with; its parser must use ``robust_parsing``
        so that rejected packets come back as BAD_DATA, not as exceptions.
    key : bytes
        The 32-byte secret key.
    link_id : int
        The link id this end signs with (0..255).
    rejected : Counter, optional
        Where to count rejections by reason (:data:`REJECTION_REASONS`); a new one by default.
    """

    def __init__(self, mav, key: bytes, link_id: int = 0, rejected: Counter | None = None):
        if len(key) != KEY_BYTES:
            raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
        self.mav = mav
        self.rejected = Counter() if rejected is None else rejected
        s = mav.signing
        s.secret_key, s.link_id, s.sign_outgoing, s.allow_unsigned_callback = key, link_id, True, None
        s.timestamp = timestamp_now()
        self._check = mav.check_signature  # pymavlink's own check, bound to mav
        mav.check_signature = self._check_signature

    def __repr__(self) -> str:
        return f"SignedLink(link_id={self.mav.signing.link_id}, rejected={dict(self.rejected)})"  # never the key

    def _check_signature(self, msgbuf, src_system: int, src_component: int) -> bool:
        streams = self.mav.signing.stream_timestamps
        stream = (msgbuf[-13], src_system, src_component)
        before = streams.get(stream)
        if self._check(msgbuf, src_system, src_component):
            return True
        if streams.get(stream) == before:
            self.rejected["replay"] += 1  # refused on its timestamp, before the signature was looked at
            return False
        if before is None:  # the signature failed after pymavlink recorded the timestamp: undo that
            del streams[stream]
        else:
            streams[stream] = before
        self.rejected["bad_signature"] += 1
        return False

    def count_bad_data(self, msg) -> str | None:
        """For a BAD_DATA message: ``"unsigned"`` if it is an unsigned packet refused for that (counted here),
        ``"signature"`` if it failed its signature or timestamp (counted already), None if it is not about signing."""
        if getattr(msg, "reason", None) != "Invalid signature":
            return None
        data = msg.data
        signed = len(data) > 2 and data[0] == 0xFD and data[2] & 0x01
        if signed:
            return "signature"
        self.rejected["unsigned"] += 1
        return "unsigned"

    def before_send(self) -> None:
        """Keep the outgoing timestamp at least at the wall clock (the spec's rule; pymavlink adds 1 per packet)."""
        s = self.mav.signing
        now = timestamp_now()
        if now > s.timestamp:
            s.timestamp = now


def count_refused(msg, rejected: Counter, signing: SignedLink | None) -> str | None:
    """Count a parsed message that neither end may act on, by reason, in ``rejected``; say which kind it was.

    ``"bad"``: a BAD_DATA (bad CRC, malformed, or refused by the signing check, which counts its own);
    ``"unknown"``: an id outside the dialect, whose CRC and signature could not be checked
    (``unknown_message``); None: a message to act on.
    """
    kind = msg.get_type()
    if kind == "BAD_DATA":
        if signing is None or signing.count_bad_data(msg) is None:
            rejected["bad_crc" if "CRC" in msg.reason else "malformed"] += 1
        return "bad"
    if kind.startswith("UNKNOWN_"):
        rejected["unknown_message"] += 1
        return "unknown"
    return None
