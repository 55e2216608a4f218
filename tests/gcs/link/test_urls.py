"""Connection URLs: every way one can be wrong gives one LinkError line naming the URL and the reason."""

from __future__ import annotations

import socket

import pytest

from gcs.link.errors import LinkError
from gcs.link.network import UrlConnection
from gcs.link.urls import Url, check_url, parse_url
from tests.ports import free_port


@pytest.mark.parametrize("url, expected", [
    ("udpin:0.0.0.0:14540", Url("udpin", "0.0.0.0", 14540)),
    ("udpout:127.0.0.1:14550", Url("udpout", "127.0.0.1", 14550)),
    ("tcp:localhost:5760", Url("tcp", "localhost", 5760)),
    ("tcpin:0.0.0.0:65535", Url("tcpin", "0.0.0.0", 65535)),
    ("serial:/dev/ttyUSB0:921600", Url("serial", "/dev/ttyUSB0", 921600)),
    ("serial:/dev/ttyUSB0", Url("serial", "/dev/ttyUSB0", 57600)),
])
def test_good_urls_parse(url, expected):
    parsed = parse_url(url)
    assert parsed == expected
    assert parsed.device == (expected.host if expected.scheme == "serial" else url)


@pytest.mark.parametrize("url, message", [
    ("http://example.org", "unknown scheme; expected one of udpin:"),
    ("udpin127.0.0.1:14540", "unknown scheme"),
    ("udpin:127.0.0.1", "the port is missing; expected udpin:HOST:PORT"),
    ("udpin:127.0.0.1:", "the port is missing"),
    ("tcp:", "the host is missing; expected tcp:HOST:PORT"),
    ("udpout::14550", "the host is missing"),
    ("udpin:127.0.0.1:abc", "the port 'abc' is not a number"),
    ("udpin:127.0.0.1:1e3", "the port '1e3' is not a number"),
    ("udpin:127.0.0.1:-1", "the port -1 is outside 1..65535"),
    ("udpin:127.0.0.1:70000", "the port 70000 is outside 1..65535"),
    ("tcp:127.0.0.1:0", "the port 0 is outside 1..65535"),
    ("serial:", "expected serial:DEVICE"),
])
def test_bad_url_is_one_line_naming_it(url, message):
    with pytest.raises(LinkError, match=f"^connection URL '{url}': ") as info:
        parse_url(url)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_unresolvable_host():
    with pytest.raises(LinkError, match=r"^cannot open udpout:no-such-host\.invalid:14550: cannot resolve the host "
                                        r"'no-such-host\.invalid'"):
        check_url("udpout:no-such-host.invalid:14550")


def test_missing_serial_device():
    with pytest.raises(LinkError, match=r"^cannot open serial:/dev/no-such-radio:57600: no such device /dev/no-such"):
        check_url("serial:/dev/no-such-radio:57600")


def test_address_not_on_this_machine():
    with pytest.raises(LinkError, match=r"cannot bind 192\.0\.2\.1:14540: "):  # TEST-NET-1, never local
        check_url("udpin:192.0.2.1:14540")


@pytest.mark.parametrize("reuse", [False, True], ids=["plain", "reuseaddr"])
def test_udp_port_held_by_another_program(reuse):
    """pymavlink's own udpin sets SO_REUSEADDR and would share the port with a holder that does too, silently."""
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        if reuse:
            holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        for opener in (check_url, UrlConnection):
            with pytest.raises(LinkError, match=f"udpin port {port} on 127.0.0.1 is already in use"):
                opener(f"udpin:127.0.0.1:{port}")
    finally:
        holder.close()


def test_tcp_port_held_by_a_listener():
    holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        port = holder.getsockname()[1]
        with pytest.raises(LinkError, match=f"tcpin port {port} on 127.0.0.1 is already in use"):
            check_url(f"tcpin:127.0.0.1:{port}")
    finally:
        holder.close()


def test_a_free_port_opens_and_is_released_by_the_check():
    port = free_port()
    assert check_url(f"udpin:127.0.0.1:{port}") == Url("udpin", "127.0.0.1", port)
    conn = UrlConnection(f"udpin:127.0.0.1:{port}")  # the check let go of the port
    try:
        assert conn.fileno() is not None
    finally:
        conn.close()


def test_refused_tcp_prints_nothing_of_pymavlink(capfd):
    """pymavlink prints '[Errno 111] Connection refused sleeping' per retry; the user gets one line, ours."""
    port = free_port(socket.SOCK_STREAM)  # nobody listens there now
    with pytest.raises(LinkError, match=f"cannot open tcp:127.0.0.1:{port}: Connection refused"):
        UrlConnection(f"tcp:127.0.0.1:{port}")
    out, err = capfd.readouterr()
    assert out == "" and err == ""
