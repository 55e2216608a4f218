"""MAVProxy, headless, detects a plant-sim vehicle and names its mode (AUTO.LOITER is LOITER to it)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from .conftest import plant_sim_thread, process

DEADLINE_S = 12.0


def mavproxy_command(port: int, state_dir: Path) -> list[str]:
    script = Path(sys.executable).with_name("mavproxy.py")
    launcher = [sys.executable, str(script)] if script.exists() else [sys.executable, "-m", "MAVProxy.mavproxy"]
    return [*launcher, f"--master=udpin:127.0.0.1:{port}", "--daemon", "--non-interactive",
            f"--state-basedir={state_dir}"]


def wait_for_text(log: Path, fragments: list[str], deadline_s: float) -> str:
    """The text of ``log`` once it holds every fragment, or at the deadline."""
    end = time.monotonic() + deadline_s
    text = ""
    while time.monotonic() < end:
        text = log.read_text(errors="replace")
        if all(f in text for f in fragments):
            break
        time.sleep(0.2)
    return text


def test_mavproxy_detects_the_vehicle_and_its_mode(tmp_path, base_port):
    log = tmp_path / "mavproxy.log"
    with plant_sim_thread(base_port), process(log, mavproxy_command(base_port, tmp_path), cwd=tmp_path):
        text = wait_for_text(log, ["Detected vehicle 1:1", "LOITER"], DEADLINE_S)
        tlog, end = tmp_path / "mav.tlog", time.monotonic() + DEADLINE_S
        while time.monotonic() < end and not (tlog.exists() and tlog.stat().st_size > 0):
            time.sleep(0.2)  # MAVProxy writes its tlog from a buffer: give it a moment before it is stopped
    assert "Detected vehicle 1:1 on link 0" in text, text
    assert "LOITER" in text, text
    assert tlog.stat().st_size > 0


def test_a_tlog_that_mavproxy_recorded_replays(tmp_path, base_port):
    """``gcs replay`` reads a tlog written by another program: MAVProxy's own log of a plant-sim vehicle
    (its timestamps and framing, not ours), with the vehicle's positions, its mode and its track."""
    from gcs.ui.replay import Player, read_tlog, replay_scene
    from gcs.ui.snapshot import Publisher

    log, tlog = tmp_path / "mavproxy.log", tmp_path / "mav.tlog"
    with plant_sim_thread(base_port), process(log, mavproxy_command(base_port, tmp_path), cwd=tmp_path):
        wait_for_text(log, ["Detected vehicle 1:1"], DEADLINE_S)
        end = time.monotonic() + DEADLINE_S
        while time.monotonic() < end and not (tlog.exists() and tlog.stat().st_size > 20_000):
            time.sleep(0.2)  # a few seconds of the vehicle's streams
    rec = read_tlog(tlog)
    assert list(rec.tracks) == [1]
    track = rec.tracks[1]
    assert rec.duration_s > 1.0 and len(track.time) > 10
    assert [mode for _, mode, _ in track.modes][-1] == "HOLD"  # plant-sim's vehicle loiters, disarmed
    player = Player(rec, Publisher(replay_scene(rec, None, "px4")), None)
    row = player.state(rec.duration_s / 2)["vehicles"][0]
    assert row["mode"] == "HOLD" and not row["armed"]
    assert np.all(np.isfinite(row["pos"]))
