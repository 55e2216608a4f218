"""The page's server: FastAPI on uvicorn, in a thread of its own beside the control loop.

It serves the page (``gcs/ui/static``), the flight's scene and newest
snapshot over HTTP, and a WebSocket that sends the newest snapshot at
:data:`SEND_INTERVAL_S`.  It only ever reads what the loop has published
(:class:`gcs.ui.snapshot.Publisher`), so a slow or absent browser cannot
hold the loop up.

Security: on loopback (the default) no token is needed.  A bind to any
other address gets a token, generated at start and printed once in the URL;
every request and WebSocket must then carry it (``?token=``, or the cookie
the page receives with it).  Without a token, a request whose Host is not a
loopback name or address is refused (DNS rebinding).  A WebSocket or a
command from another Origin is refused on every bind.  Commands (HOLD) are refused unless the server was
started with control allowed (``--ui-control``).
"""

from __future__ import annotations

import asyncio
import json
import secrets
import socket
import threading
import time
from pathlib import Path

import uvicorn
from fastapi import FastAPI, Request, WebSocket
from fastapi.responses import HTMLResponse, JSONResponse, Response
from starlette.websockets import WebSocketDisconnect

from .bind import ServerError, is_loopback, parse_bind
from .snapshot import Publisher

SEND_INTERVAL_S = 0.05
"""The WebSocket's update period (20 Hz)."""
START_TIMEOUT_S = 10.0
CLOSE_TIMEOUT_S = 1.0
"""How long :meth:`PageServer.stop` waits for the WebSockets to send their last snapshot and close."""
COOKIE = "gcs_token"
STATIC_DIR = Path(__file__).resolve().parent / "static"
"""The page's files, shipped as package data."""
STATIC = {"app.js": "text/javascript", "style.css": "text/css", "view3d.js": "text/javascript"}


def _static(name: str) -> str:
    return (STATIC_DIR / name).read_text(encoding="utf-8")


def app(publisher: Publisher, token: str | None, replay=None) -> FastAPI:
    """The page's web application over a publisher; ``token`` None: no token asked (loopback)."""
    api = FastAPI(docs_url=None, redoc_url=None, openapi_url=None)

    def authorised(conn) -> bool:
        if token is None:
            return True
        given = conn.query_params.get("token") or conn.cookies.get(COOKIE) or ""
        return secrets.compare_digest(given.encode(), token.encode())

    def local_host(conn) -> bool:
        """Without a token (a loopback bind) the Host must name this machine's loopback: a page of another
        site whose name was made to resolve to 127.0.0.1 (DNS rebinding) sends its own name, and is refused."""
        if token is not None:
            return True
        name = conn.headers.get("host", "")
        name = name[1:name.find("]")] if name.startswith("[") else name.rsplit(":", 1)[0]
        return is_loopback(name)

    def same_origin(conn, required: bool) -> bool:
        origin = conn.headers.get("origin")
        if origin is None:
            return not required
        return origin == f"http://{conn.headers.get('host', '')}"

    @api.middleware("http")
    async def guard(request: Request, call_next):
        if not local_host(request):
            return JSONResponse({"error": "refused: the Host is not this machine's loopback address"}, status_code=403)
        if not authorised(request):
            return JSONResponse({"error": "a token is required: open the URL printed on stderr"}, status_code=403)
        if request.method != "GET" and not same_origin(request, required=False):
            return JSONResponse({"error": "refused: a request from another origin"}, status_code=403)
        response = await call_next(request)
        if token is not None and request.query_params.get("token"):
            response.set_cookie(COOKIE, token, httponly=True, samesite="strict")
        return response

    @api.get("/")
    async def index():
        return HTMLResponse(_static("index.html"), headers={"Cache-Control": "no-store"})

    @api.get("/favicon.ico")
    async def favicon():
        return Response(status_code=204)  # no icon, and no error in the browser's console for the lack of one

    @api.get("/static/{name}")
    async def static(name: str):
        if name not in STATIC:
            return JSONResponse({"error": f"no such file: {name}"}, status_code=404)
        return Response(_static(name), media_type=STATIC[name])

    @api.get("/api/scene")
    async def scene():
        return publisher.scene

    @api.get("/api/state")
    async def state():
        snap = publisher.latest
        return {"seq": 0, "state": None} if snap is None else {"seq": snap.seq, "state": snap.state,
                                                                "events": snap.events}

    @api.post("/api/hold")
    async def hold(request: Request):
        if not publisher.scene.get("control"):
            return JSONResponse({"error": "refused: the page is view-only (start gcs with --ui-control)"},
                                status_code=403)
        try:
            body = await request.json()
            target = body["vehicle"]
        except (ValueError, KeyError, TypeError):
            return JSONResponse({"error": 'expected {"vehicle": "all" or a system id}'}, status_code=400)
        ids = {v["id"] for v in publisher.scene["vehicles"]}
        if target != "all" and target not in ids:
            return JSONResponse({"error": f"no vehicle with system id {target!r}"}, status_code=400)
        publisher.commands.put(target)
        return JSONResponse({"queued": target}, status_code=202)

    @api.post("/api/replay")
    async def replay_control(request: Request):
        if replay is None:
            return JSONResponse({"error": "not a replay"}, status_code=404)
        try:
            body = await request.json()
            replay.control(**body)
        except (ValueError, TypeError) as exc:
            return JSONResponse({"error": str(exc)}, status_code=400)
        return replay.position()

    @api.websocket("/ws")
    async def stream(ws: WebSocket):
        if not local_host(ws) or not authorised(ws) or not same_origin(ws, required=True):
            await ws.close(code=1008)
            return
        await ws.accept()
        publisher.connected(+1)
        try:
            await ws.send_text(json.dumps({"type": "scene", "scene": publisher.scene}))
            seq, events_total = 0, -1
            while True:
                closing = publisher.closing  # read first: the snapshot published before the server closes is sent
                snap = publisher.latest
                if snap is not None and snap.seq != seq:
                    seq = snap.seq
                    message = {"type": "state", "seq": seq, "state": snap.state}
                    if snap.events_total != events_total:
                        events_total, message["events"] = snap.events_total, snap.events
                    if replay is not None:
                        message["replay"] = replay.position()
                    await ws.send_text(json.dumps(message))
                if closing:
                    break
                await asyncio.sleep(SEND_INTERVAL_S)
            await ws.close()
        except (WebSocketDisconnect, RuntimeError, OSError):
            pass
        finally:
            publisher.connected(-1)

    return api


class PageServer:
    """uvicorn serving :func:`app` in a daemon thread; :meth:`stop` ends it."""

    def __init__(self, publisher: Publisher, bind: str, replay=None, require_token: bool | None = None):
        self.host, port = parse_bind(bind)
        self._port = port
        self._publisher = publisher
        if require_token is None:  # a token everywhere but on loopback
            require_token = not is_loopback(self.host)
        self.token = secrets.token_urlsafe(24) if require_token else None
        config = uvicorn.Config(app(publisher, self.token, replay), host=self.host, port=port, log_level="error",
                                lifespan="off", ws="websockets-sansio", access_log=False,
                                timeout_graceful_shutdown=2)
        self._server = uvicorn.Server(config)
        self._thread: threading.Thread | None = None

    def start(self) -> str:
        """Start serving; return the page's URL (with the token, if one is needed).

        The socket is bound here, so that a port taken or an address not this machine's is one
        :class:`ServerError` naming the bind and the reason."""
        sock = _listen(self.host, self._port)
        self.port = sock.getsockname()[1]
        self._thread = threading.Thread(target=self._server.run, kwargs={"sockets": [sock]}, name="gcs-ui",
                                        daemon=True)
        self._thread.start()
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self._server.started and self._thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.02)
        if not self._server.started:
            self.stop()
            raise ServerError(f"--ui {self.host}:{self._port}: the page's server did not start")
        return self.url

    @property
    def url(self) -> str:
        host = socket.gethostname() if self.host in ("0.0.0.0", "::") else self.host
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")

    def stop(self) -> None:
        """End the WebSockets, each after sending the newest snapshot (so that a page learns that the flight is
        over), waiting :data:`CLOSE_TIMEOUT_S` for them at most; then the server."""
        self._publisher.closing = True
        deadline = time.monotonic() + CLOSE_TIMEOUT_S
        while self._publisher.clients > 0 and self._thread is not None and self._thread.is_alive() \
                and time.monotonic() < deadline:
            time.sleep(0.02)
        self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=5.0)


def _listen(host: str, port: int) -> socket.socket:
    """A listening TCP socket on host:port, or ServerError naming them and the system's reason."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                                             flags=socket.AI_PASSIVE)[0]
        sock = socket.socket(family, kind, proto)
    except OSError as exc:
        raise ServerError(f"--ui {host}:{port}: {exc.strerror or exc}") from None
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(128)
    except OSError as exc:
        sock.close()
        raise ServerError(f"--ui {host}:{port}: the page's server cannot listen there: {exc.strerror or exc}") \
            from None
    return sock
