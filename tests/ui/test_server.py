"""The page's server without a browser: the token, the Origin check, view-only, and the loop's tick timing."""

from __future__ import annotations

import json
import re
import socket
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect as ws_connect

from gcs.flight import assemble
from gcs.flight.flights import fly_all
from gcs.ui import server as server_module
from gcs.ui.bind import is_loopback, parse_bind
from gcs.ui.command import serving
from gcs.ui.server import PageServer
from gcs.ui.snapshot import Publisher, scene
from mission import load_mission
from tests.conftest import MISSIONS, mission_variant


def _request(url: str, data: dict | None = None, headers: dict | None = None) -> tuple[int, dict | str, dict]:
    body = None if data is None else json.dumps(data).encode()
    req = urllib.request.Request(url, data=body, headers={"Content-Type": "application/json", **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            text, status, hdrs = r.read().decode(), r.status, dict(r.headers)
    except urllib.error.HTTPError as e:
        text, status, hdrs = e.read().decode(), e.code, dict(e.headers)
    try:
        return status, json.loads(text), hdrs
    except ValueError:
        return status, text, hdrs


@pytest.fixture
def publisher():
    mission = load_mission(MISSIONS / "paper.yaml")
    return Publisher(scene(mission, "robust_ido", control=False))


@pytest.fixture
def served(publisher):
    started = []

    def start(**kw):
        server = PageServer(publisher, "127.0.0.1:0", **kw)
        server.start()
        started.append(server)
        return server
    yield start
    for s in started:
        s.stop()


def test_only_a_loopback_bind_goes_without_a_token(publisher):
    assert parse_bind("8000") == ("127.0.0.1", 8000)
    assert parse_bind("0.0.0.0:8000") == ("0.0.0.0", 8000)
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.10")
    assert PageServer(publisher, "0.0.0.0:0").token is not None
    assert PageServer(publisher, "192.168.1.10:8000").token is not None
    assert PageServer(publisher, "127.0.0.1:0").token is None


def test_without_the_token_every_request_and_websocket_is_refused(served):
    server = served(require_token=True)
    base = f"http://127.0.0.1:{server.port}"
    assert server.url == f"{base}/?token={server.token}"
    for path in ("/", "/static/app.js", "/api/scene", "/api/state"):
        assert _request(base + path)[0] == 403, path
        assert _request(f"{base}{path}?token=wrong")[0] == 403, path
    status, page, headers = _request(server.url)
    assert status == 200 and "<svg" in page
    cookie = headers["set-cookie"].split(";")[0]
    assert _request(base + "/api/scene", headers={"Cookie": cookie})[0] == 200  # the page's own requests
    with pytest.raises(InvalidStatus):
        ws_connect(f"ws://127.0.0.1:{server.port}/ws", origin=base, open_timeout=5)
    with ws_connect(f"ws://127.0.0.1:{server.port}/ws?token={server.token}", origin=base, open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=5))["type"] == "scene"


def test_a_page_with_a_token_refuses_a_wrong_one_and_another_origin(served):
    """The token a bind beyond loopback gets (``test_only_a_loopback_bind_goes_without_a_token``), enforced as on
    such a bind, but on 127.0.0.1 (tests serve nothing beyond loopback): a wrong token is refused on every request
    and WebSocket, the right one served, and a WebSocket from another origin is refused even with it."""
    server = served(require_token=True)
    port, token = server.port, server.token
    assert token is not None and server.url.endswith(f":{port}/?token={token}")
    base = f"http://127.0.0.1:{port}"
    for path in ("/", "/static/app.js", "/api/scene", "/api/state"):
        assert _request(f"{base}{path}?token={token[:-1]}")[0] == 403, path
        assert _request(f"{base}{path}?token={token}")[0] == 200, path
    url = f"ws://127.0.0.1:{port}/ws"
    with pytest.raises(InvalidStatus):
        ws_connect(f"{url}?token=wrong", origin=base, open_timeout=5)
    with ws_connect(f"{url}?token={token}", origin=base, open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=5))["scene"]["mission"] == "paper"
    for origin in ("http://evil.example", f"http://{socket.gethostname()}.evil.example:{port}", None):
        with pytest.raises(InvalidStatus):
            ws_connect(f"{url}?token={token}", origin=origin, open_timeout=5)


def test_a_websocket_from_another_origin_is_refused(served):
    server = served()
    url = f"ws://127.0.0.1:{server.port}/ws"
    for origin in ("http://evil.example", f"http://localhost:{server.port + 1}", None):
        with pytest.raises(InvalidStatus):
            ws_connect(url, origin=origin, open_timeout=5)
    with ws_connect(url, origin=f"http://127.0.0.1:{server.port}", open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=5))["scene"]["mission"] == "paper"


def _upgrade(port: int, host: str, origin: str) -> str:
    """A WebSocket handshake with these Host and Origin headers; the status line of the answer."""
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall((f"GET /ws HTTP/1.1\r\nHost: {host}\r\nOrigin: {origin}\r\nUpgrade: websocket\r\n"
                   "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                   "Sec-WebSocket-Version: 13\r\n\r\n").encode())
        return s.recv(4096).decode(errors="replace").split("\r\n", 1)[0]


def test_a_loopback_page_refuses_another_host(served):
    """DNS rebinding: a page of another site whose name resolves to 127.0.0.1 sends its own name as Host and
    Origin; without a token it is refused all the same."""
    server = served()
    port = server.port
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"):
        assert _request(f"http://127.0.0.1:{port}/api/scene", headers={"Host": host})[0] == 200, host
        assert " 101 " in _upgrade(port, host, f"http://{host}"), host
    evil = f"evil.example:{port}"
    for path in ("/", "/api/scene", "/api/state"):
        assert _request(f"http://127.0.0.1:{port}{path}", headers={"Host": evil})[0] == 403, path
    assert _request(f"http://127.0.0.1:{port}/api/hold", {"vehicle": "all"},
                    headers={"Host": evil, "Origin": f"http://{evil}"})[0] == 403
    assert " 101 " not in _upgrade(port, evil, f"http://{evil}")


def test_a_view_only_page_refuses_commands(served, publisher):
    server = served()
    base = f"http://127.0.0.1:{server.port}"
    status, body, _ = _request(base + "/api/hold", {"vehicle": "all"})
    assert status == 403 and "view-only" in body["error"]
    assert publisher.commands.empty()
    publisher.scene = dict(publisher.scene, control=True)
    assert _request(base + "/api/hold", {"vehicle": 99})[0] == 400
    assert _request(base + "/api/hold", {"vehicle": 2}, headers={"Origin": "http://evil.example"})[0] == 403
    assert publisher.commands.empty()
    assert _request(base + "/api/hold", {"vehicle": 2})[0] == 202
    assert publisher.commands.get_nowait() == 2


FLIGHT_S = 5.0


OPEN_S, CLOSED_S = 0.4, 0.4
"""The page opens and closes in turn, so that the machine's other load falls alike on ticks with and without it."""
SMALL_BUFFER = 4096
"""Socket buffers of the page that never reads, and the server's send buffer, in the timing test (bytes)."""
SCENE_PADDING = 256 * 1024
"""Bytes added to the scene, every WebSocket's first message, in the timing test: more than the small socket
buffers and asyncio's 64 KiB write buffer hold, so that the stream to a page that never reads is held up from its
first message on, as it would be after a few minutes on a slow link."""
DRAIN_S = 0.2


def _small_send_buffer(listen):
    def small(host, port):
        sock = listen(host, port)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SMALL_BUFFER)  # the connections accepted inherit it
        return sock
    return small


def _never_reading_page(port: int) -> socket.socket:
    """A WebSocket to the page's server, opened and then never read from (nor its handshake's answer)."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, SMALL_BUFFER)
    sock.settimeout(5)
    sock.connect(("127.0.0.1", port))
    sock.sendall((f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: http://127.0.0.1:{port}\r\n"
                  "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                  "Sec-WebSocket-Version: 13\r\n\r\n").encode())
    return sock


def _drain(sock: socket.socket, seconds: float) -> list[int]:
    """What a never-reading page had been sent, read for ``seconds``: the seq of each state message, in order."""
    data, end = bytearray(), time.monotonic() + seconds
    sock.settimeout(0.02)
    while time.monotonic() < end:
        try:
            chunk = sock.recv(1 << 16)
        except TimeoutError:
            continue
        if not chunk:
            break
        data += chunk
    return [int(m) for m in re.findall(rb'"type": "state", "seq": (\d+)', data)]


def test_the_page_does_not_slow_the_loop(tmp_path, monkeypatch):
    """Same paced flight: the ticks while a page reads every snapshot, and another page never reads, take as long as
    those without either.

    The page that never reads is held up from its first message (small socket buffers and a padded scene); read
    after its window, it shows it: after the snapshot its stream was stuck on, the next one it is sent is the newest,
    several snapshots later."""
    monkeypatch.setattr(server_module, "_listen", _small_send_buffer(server_module._listen))
    path = mission_variant(tmp_path, "paper.yaml", run={"duration_s": FLIGHT_S})
    mission = load_mission(path)
    received, held = [], []

    def page(url, port, stop):
        origin = url.replace("ws://", "http://").removesuffix("/ws")
        while not stop.wait(CLOSED_S):
            stuck = _never_reading_page(port)
            try:
                with ws_connect(url, origin=origin, open_timeout=5, max_size=None) as ws:
                    opened = time.monotonic()
                    until = opened + OPEN_S
                    while (left := until - time.monotonic()) > 0 and not stop.is_set():
                        try:
                            received.append(json.loads(ws.recv(timeout=left)))
                        except TimeoutError:  # nothing new in the time left (the flight may be over)
                            break
                    was_open = time.monotonic() - opened
                held.append((was_open, _drain(stuck, DRAIN_S)))
            finally:
                stuck.close()

    stop = threading.Event()
    with serving(mission, "cbf_ido", "127.0.0.1:0", pace=1.0, control=False) as live:
        live.publisher.scene = dict(live.publisher.scene, padding="." * SCENE_PADDING)
        reader = threading.Thread(target=page, args=(live.url.replace("http://", "ws://") + "ws",
                                                     live.server.port, stop))
        reader.start()
        start = time.perf_counter()
        try:
            records = fly_all(mission, [assemble.Configuration("cbf", "ido")], watch=live.watch)
        finally:
            stop.set()
            reader.join(timeout=10)
        wall = time.perf_counter() - start
    assert records["cbf_ido"].complete
    assert wall >= 0.95 * FLIGHT_S  # paced at real time
    jumps = [seqs[1] - seqs[0] for was_open, seqs in held if was_open >= OPEN_S and len(seqs) >= 2]
    assert len(jumps) >= 3 and min(jumps) >= 4, held  # held up for its window (20 snapshots a second)
    states = [m for m in received if m["type"] == "state"]
    assert len(states) > 20  # the page was sent snapshots at 10 Hz or more while it was open
    assert len(states) / (len(received) - len(states)) >= 10 * OPEN_S * 0.8
    seconds, page_open, published = (np.array(x) for x in zip(*live.views[0].tick_s))
    assert page_open.sum() > 40 and (~page_open).sum() > 40
    for chosen in (published, np.ones_like(published)):
        with_page = np.median(seconds[chosen & page_open])
        without = np.median(seconds[chosen & ~page_open])
        print(f"tick work median: {1e3 * with_page:.2f} ms open, {1e3 * without:.2f} ms closed")
        assert with_page <= 1.5 * without + 0.002
