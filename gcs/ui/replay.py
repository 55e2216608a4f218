"""``gcs replay RUN.tlog --ui [HOST:]PORT``: the live page over a recorded flight, at any speed, with pause and seek.

The tlog is one of ours or one from any MAVLink vehicle that sends
LOCAL_POSITION_NED or GLOBAL_POSITION_INT.  A vehicle's LOCAL_POSITION_NED
is used where it sends any; a vehicle that sends only GLOBAL_POSITION_INT is
placed in a local east-north-up frame about its first fix.  HEARTBEATs give the mode and
armed state, STATUSTEXTs and mode changes the events.  A mission file, if
given, supplies the obstacles, the names, the leader's reference and the
slots.  Mission time 0 is the ground station's accepted arming, where the log
holds one, else the first position.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from mission import Mission

from ..flight import assemble
from ..link.enums import px4_mode_name
from ..link.frames import enu_of_ned
from .snapshot import (
    PUBLISH_INTERVAL_S,
    STALE_LINK_S,
    Publisher,
    _barrier_gap,
    _num,
    scene,
)

EARTH_RADIUS_M = 6_371_000.0
MAX_MESSAGES = 20_000_000
"""Messages read from one tlog at most (the bound of the reading loop)."""
LOST_AFTER_S = 3.0
"""As the ground station: a vehicle without a heartbeat for this long is lost."""


class ReplayError(ValueError):
    """A tlog that cannot be replayed; the message names the file and what is wrong."""


@dataclass
class Track:
    """One vehicle's recorded flight, sample times first."""

    sysid: int
    time: list[float] = field(default_factory=list)
    position: list[np.ndarray] = field(default_factory=list)
    velocity: list[np.ndarray] = field(default_factory=list)
    modes: list[tuple[float, str, bool]] = field(default_factory=list)
    """(time, mode, armed) at every HEARTBEAT."""

    def freeze(self) -> None:
        self.t = np.array(self.time)
        self.p = np.array(self.position).reshape(-1, 3)
        self.v = np.array(self.velocity).reshape(-1, 3)
        self.mode_t = np.array([m[0] for m in self.modes])


@dataclass
class Recording:
    """A tlog read for replay: per vehicle its track, and the events with their mission times."""

    tracks: dict[int, Track]
    events: list[tuple[float, str]]
    duration_s: float


def read_tlog(path: Path) -> Recording:
    """Read the vehicles' positions, modes and messages of a tlog (ReplayError if it holds no positions)."""
    path = Path(path)
    if not path.is_file():
        raise ReplayError(f"{path}: no such tlog")
    log = mavutil.mavlink_connection(str(path), dialect="common")
    tracks: dict[int, Track] = {}
    events: list[tuple[float, str]] = []
    origin_fix: dict[int, tuple[float, float, float]] = {}
    fixes: dict[int, list[tuple[float, np.ndarray, np.ndarray]]] = {}
    """GLOBAL_POSITION_INT per vehicle, used only for a vehicle that sends no LOCAL_POSITION_NED."""
    armed_at = None
    first = None
    try:
        for _ in range(MAX_MESSAGES):
            m = log.recv_match()
            if m is None:
                break
            kind, src, stamp = m.get_type(), m.get_srcSystem(), m._timestamp
            if src == 255 or kind == "BAD_DATA":
                continue
            if kind == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM \
                    and m.result == mavlink.MAV_RESULT_ACCEPTED and armed_at is None:
                armed_at = stamp
            elif kind == "HEARTBEAT" and m.type != mavlink.MAV_TYPE_GCS and m.get_srcComponent() == 1:
                mode = px4_mode_name(m.custom_mode) if m.autopilot == mavlink.MAV_AUTOPILOT_PX4 \
                    else mavutil.mode_string_v10(m)  # ArduPilot's names by vehicle type, else Mode(0x...)
                tracks.setdefault(src, Track(src)).modes.append(
                    (stamp, mode, bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)))
            elif kind == "LOCAL_POSITION_NED":
                track = tracks.setdefault(src, Track(src))
                track.time.append(stamp)
                track.position.append(enu_of_ned(m.x, m.y, m.z))
                track.velocity.append(enu_of_ned(m.vx, m.vy, m.vz))
                first = stamp if first is None else first
            elif kind == "GLOBAL_POSITION_INT":
                tracks.setdefault(src, Track(src))
                lat, lon, alt = m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3
                lat0, lon0, alt0 = origin_fix.setdefault(src, (lat, lon, alt))
                east = math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
                north = math.radians(lat - lat0) * EARTH_RADIUS_M
                fixes.setdefault(src, []).append((stamp, np.array([east, north, alt - alt0]),
                                                  enu_of_ned(m.vx * 0.01, m.vy * 0.01, m.vz * 0.01)))
            elif kind == "STATUSTEXT":
                events.append((stamp, f"sysid {src} says: {m.text}"))
    finally:
        log.close()
    for src, samples in fixes.items():
        track = tracks[src]
        if not track.time:  # the vehicle sends no LOCAL_POSITION_NED: its fixes, in a frame about the first
            track.time, track.position, track.velocity = (list(x) for x in zip(*samples))
            first = track.time[0] if first is None else min(first, track.time[0])
    tracks = {s: t for s, t in sorted(tracks.items()) if t.time}
    if not tracks:
        raise ReplayError(f"{path}: no LOCAL_POSITION_NED or GLOBAL_POSITION_INT from any vehicle")
    t0 = armed_at if armed_at is not None else first
    for track in tracks.values():
        track.time = [t - t0 for t in track.time]
        track.modes = [(t - t0, mode, armed) for t, mode, armed in track.modes]
        track.freeze()
    events = [(t - t0, text) for t, text in events]
    events += _mode_events(tracks)
    end = max(float(t.t[-1]) for t in tracks.values())
    return Recording(tracks, sorted(events, key=lambda e: e[0]), max(end, 0.0))


def _mode_events(tracks: dict[int, Track]) -> list[tuple[float, str]]:
    out = []
    for sysid, track in tracks.items():
        last, heard = None, None
        for t, mode, armed in track.modes:
            if heard is not None and t - heard > LOST_AFTER_S:
                out.append((heard + LOST_AFTER_S, f"sysid {sysid} lost: no heartbeat for {LOST_AFTER_S:g} s"))
                out.append((t, f"sysid {sysid} is back: heartbeat received"))
            if last is not None and (mode, armed) != last:
                out.append((t, f"sysid {sysid} mode {mode}{'' if armed else ', disarmed'}"))
            last, heard = (mode, armed), t
    return out


def replay_scene(recording: Recording, mission: Mission | None, name: str) -> dict:
    """The page's scene: the mission's, with the vehicles of the log; or the log's alone."""
    if mission is not None:
        doc = scene(mission, name, control=False, kind="replay")
        known = {v["id"] for v in doc["vehicles"]}
        doc["vehicles"] += [{"id": s, "name": f"sysid {s}", "offset": None} for s in recording.tracks if s not in known]
    else:
        points = np.concatenate([t.p for t in recording.tracks.values()])
        step = max(1, len(points) // 200)
        doc = {"kind": "replay", "run": name, "mission": "(no mission)", "control": False, "margin_m": None,
               "min_separation_m": None, "obstacles": [],
               "vehicles": [{"id": s, "name": f"sysid {s}", "offset": None} for s in recording.tracks],
               "leader_path": [[round(float(x), 2) for x in p] for p in points[::step]]}
    doc["duration_s"] = recording.duration_s
    doc["leader_path"] = doc["leader_path"] or [[0.0, 0.0, 0.0]]
    return doc


class Player:
    """Plays a recording into a publisher, in a thread: :meth:`control` pauses, resumes, seeks, sets the speed."""

    def __init__(self, recording: Recording, publisher: Publisher, mission: Mission | None, speed: float = 1.0):
        self.recording, self.publisher, self.mission = recording, publisher, mission
        self.speed, self.paused, self.t = speed, False, 0.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gcs-replay", daemon=True)
        self.names = {v["id"]: v["name"] for v in publisher.scene["vehicles"]}
        self.offsets = {v["id"]: v["offset"] for v in publisher.scene["vehicles"]}
        self.reference = assemble.reference(mission) if mission is not None else None
        if mission is not None:
            self.centers = np.array([o.center_m for o in mission.obstacles]).reshape(-1, 3)
            self.barriers = np.array([o.radius_m for o in mission.obstacles]) + mission.safety.margin_m

    def control(self, action: str, t: float | None = None, speed: float | None = None) -> None:
        """``play``, ``pause``, ``seek`` (to ``t`` seconds) or ``speed`` (a positive factor)."""
        with self._lock:
            if action == "pause":
                self.paused = True
            elif action == "play":
                self.paused = False
                if self.t >= self.recording.duration_s:
                    self.t = 0.0
            elif action == "seek" and t is not None and math.isfinite(float(t)):
                self.t = min(max(0.0, float(t)), self.recording.duration_s)
            elif action == "speed" and speed is not None and 0 < float(speed) < math.inf:
                self.speed = float(speed)
            else:
                raise ValueError(f"unknown replay action {action!r} (play, pause, seek with t, speed with speed)")
        self._publish()

    def position(self) -> dict:
        return {"t": round(self.t, 2), "duration": round(self.recording.duration_s, 2), "paused": self.paused,
                "speed": self.speed}

    def start(self) -> None:
        self._publish()
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(PUBLISH_INTERVAL_S):
            now = time.monotonic()
            with self._lock:
                if not self.paused:
                    self.t = min(self.t + (now - last) * self.speed, self.recording.duration_s)
                    if self.t >= self.recording.duration_s:
                        self.paused = True
            last = now
            self._publish()

    def _publish(self) -> None:
        t = self.t
        events = [f"t={at:.2f}s: {text}" for at, text in self.recording.events if at <= t]
        self.publisher.publish(self.state(t), events[-200:], replace=True)

    def state(self, t: float) -> dict:
        """The page's state at mission time ``t``: each vehicle's newest sample then."""
        leader = self.reference(t).position if self.reference is not None else None
        rows = []
        for sysid, track in self.recording.tracks.items():
            k = int(np.searchsorted(track.t, t, side="right")) - 1
            m = int(np.searchsorted(track.mode_t, t, side="right")) - 1
            mode, armed = (track.modes[m][1], track.modes[m][2]) if m >= 0 else ("UNKNOWN", False)
            heard = track.mode_t[m] if m >= 0 else -math.inf
            if k < 0:
                pos, vel, age = np.full(3, np.nan), np.full(3, np.nan), math.inf
            else:
                pos, vel, age = track.p[k], track.v[k], t - track.t[k]
            offset = self.offsets.get(sysid)
            slot = leader + np.array(offset) if leader is not None and offset is not None else np.full(3, np.nan)
            barrier = _barrier_gap(pos[None], self.centers, self.barriers)[0] if self.mission is not None else None
            lost = t - heard > LOST_AFTER_S
            rows.append({
                "id": sysid, "name": self.names.get(sysid, f"sysid {sysid}"), "mode": mode, "armed": armed,
                "lost": bool(lost), "link_age_s": _num(age, 2), "stale": bool(lost or age > STALE_LINK_S),
                "pos": [_num(x, 2) for x in pos], "slot": [_num(x, 2) for x in slot],
                "heading": _num(math.atan2(vel[0], vel[1]), 4) if np.isfinite(vel).all() else None,
                "speed": _num(np.linalg.norm(vel), 2), "stalled": False, "bank_deg": None, "load_factor": None,
                "barrier_m": None if barrier is None else _num(barrier, 2), "ido_width": None, "relaxed": None,
            })
        return {"t": _num(t, 2), "leader": None if leader is None else [_num(x, 2) for x in leader],
                "vehicles": rows, "flying": True}
