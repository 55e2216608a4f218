"""The command-line side of the page: ``gcs run ... --ui [HOST:]PORT`` and ``gcs replay RUN.tlog --ui``."""

from __future__ import annotations

import argparse
import sys
import time
from contextlib import contextmanager

import numpy as np

from mission import Mission

from .bind import BindError, parse_bind
from .snapshot import FlightView, Publisher, scene


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _factor(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive factor of real time")
    return value


def _bind(text: str) -> str:
    try:
        parse_bind(text)
    except BindError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--ui {text}: ")) from None
    return text


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """``--ui``, ``--pace`` and ``--ui-control`` for ``gcs run``."""
    parser.add_argument("--ui", type=_bind, metavar="[HOST:]PORT",
                        help="serve a live page of the flight (127.0.0.1 unless HOST is given; any other bind needs "
                             "the token printed in the URL)")
    parser.add_argument("--pace", type=_factor, metavar="FACTOR",
                        help="with the embedded emulator: fly at FACTOR times real time (1.0: real time), to watch it")
    parser.add_argument("--ui-control", action="store_true",
                        help="with --ui: the page may send HOLD (all, or one vehicle); view-only otherwise")


def check_run_arguments(parser: argparse.ArgumentParser, args) -> None:
    """Usage errors (exit status 2) for flags that need another."""
    if args.ui_control and not args.ui:
        parser.error("--ui-control needs --ui")
    if args.pace and getattr(args, "connect", None):
        parser.error("--pace is for the embedded emulator; with --connect the vehicles fly in real time")


def timing_line(views: list[FlightView]) -> str | None:
    """The loop's own work per tick, median with the page open and closed (ms), from every flight."""
    ticks = [t for v in views for t in v.tick_s]
    if not ticks:
        return None
    seconds, open_, _ = (np.array(x) for x in zip(*ticks))
    parts = []
    for flag, what in ((True, "open"), (False, "closed")):
        chosen = seconds[open_ == flag]
        if chosen.size:
            parts.append(f"{1e3 * np.median(chosen):.2f} ms with the page {what} ({chosen.size} ticks)")
    return "gcs: loop work per tick, median: " + "; ".join(parts)


class LivePage:
    """The page of the flights of one command: its publisher, its server (None: paced, no page), their views."""

    def __init__(self, mission: Mission, run: str, bind: str | None, pace: float | None, control: bool):
        self.mission, self.pace, self.control = mission, pace, control
        self.publisher = Publisher(scene(mission, run, control))
        self.views: list[FlightView] = []
        self.url: str | None = None
        if bind is not None:
            # FastAPI and uvicorn: only when a page is served
            from .server import PageServer
            self.server = PageServer(self.publisher, bind)
        else:
            self.server = None

    def watch(self, name: str, transport) -> FlightView:
        """The runner's sink for one flight (:func:`gcs.flight.flights.fly_all`'s ``watch``)."""
        self.publisher.scene = dict(self.publisher.scene, run=name)
        view = FlightView(self.mission, transport, self.publisher, pace=self.pace, control=self.control,
                          served=self.server is not None)
        self.views.append(view)
        return view


@contextmanager
def live_page(mission: Mission, run: str, bind: str | None, pace: float | None, control: bool):
    """Serve the page for the flights inside; yield its :meth:`LivePage.watch` (None: neither page nor pace).

    With ``pace`` but no page, the flight is paced all the same.
    """
    with serving(mission, run, bind, pace, control) as page:
        yield None if page is None else page.watch


@contextmanager
def serving(mission: Mission, run: str, bind: str | None, pace: float | None, control: bool):
    """:func:`live_page`, yielding the :class:`LivePage` itself."""
    if bind is None and pace is None:
        yield None
        return
    page = LivePage(mission, run, bind, pace, control)
    try:
        if page.server is not None:
            page.url = page.server.start()
            _say(f"gcs: the flight's page is at {page.url}" + ("" if control else " (view only)"))
        yield page
    finally:
        for view in page.views:
            view.finish()
        line = timing_line(page.views)
        if line and page.server is not None:
            _say(line)
        if page.server is not None:
            page.server.stop()


def add_replay_parser(sub) -> None:
    """``gcs replay RUN.tlog --ui [HOST:]PORT [--mission FILE] [--speed FACTOR]``."""
    r = sub.add_parser("replay", help="the live page over a recorded flight (a tlog)",
                       description="Serve the live page over a recorded flight, at any speed, with pause and seek. "
                                   "Reads a tlog of gcs or of any MAVLink vehicle that sends LOCAL_POSITION_NED or "
                                   "GLOBAL_POSITION_INT.  Runs until Ctrl-C.")
    r.add_argument("tlog", metavar="RUN.tlog",
                   help="the telemetry log to replay: a run's RUN.tlog, or any MAVLink tlog (MAVProxy's, QGC's)")
    r.add_argument("--ui", type=_bind, metavar="[HOST:]PORT", required=True,
                   help="where to serve the page (127.0.0.1 unless HOST is given; any other bind needs the token "
                        "printed in the URL)")
    r.add_argument("--mission", metavar="MISSION", help="the mission flown: its obstacles, names and slots")
    r.add_argument("--speed", type=_factor, default=1.0, metavar="FACTOR", help="replay speed (default 1.0)")
    r.set_defaults(func=cmd_replay)


def cmd_replay(args, out, err) -> int:
    from mission import load_mission

    from ..flight import assemble
    from .replay import Player, ReplayError, read_tlog, replay_scene
    from .server import PageServer

    mission = None
    if args.mission is not None:
        mission = load_mission(args.mission)
        assemble.check(mission, args.mission)
    try:
        recording = read_tlog(args.tlog)
    except ReplayError as exc:
        _say(f"gcs: {exc}")
        return 1
    from pathlib import Path
    publisher = Publisher(replay_scene(recording, mission, Path(args.tlog).stem))
    player = Player(recording, publisher, mission, speed=args.speed)
    server = PageServer(publisher, args.ui, replay=player)
    player.start()
    try:
        url = server.start()
        _say(f"gcs: replay of {args.tlog} ({recording.duration_s:.1f} s, {len(recording.tracks)} vehicle(s)); "
             f"the page is at {url} (Ctrl-C ends it)")
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        _say("gcs: replay ended")
        return 0
    finally:
        player.stop()
        server.stop()
