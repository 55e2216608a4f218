"""Tests of the `plant-sim` command: usage errors, a bad mission, and a clean stop on a signal."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time

import pytest
import yaml

from mission import locate
from plant_sim import cli

from .support import MISSIONS


def run(capsys, *args) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("args, fragment", [
    (["--gcs-url", "udpout:localhost"], "--gcs-url 'udpout:localhost' is not udpout:HOST:PORT"),
    (["--gcs-url", "udpout:127.0.0.1:70000"], "port must be a number in 1..65535"),
    (["--gcs-url", "tcp:127.0.0.1:5760"], "is not udpout:HOST:PORT"),
    (["--gcs-url", "udpout:no-such-host.invalid:14550"], "cannot resolve the host 'no-such-host.invalid'"),
    (["--rate", "ATTITUDE"], "expected NAME=HZ"),
    (["--rate", "RAW_IMU=5"], "expected NAME=HZ"),
    (["--rate", "ATTITUDE=-1"], "must be a number >= 0"),
    (["--rate", "ATTITUDE=fast"], "must be a number >= 0"),
    (["--rate", "ATTITUDE=nan"], "must be a number >= 0"),
    (["--rate", "=5"], "expected NAME=HZ"),
    (["--duration", "-1"], "--duration -1.0"),
    (["--base-port", "70000"], "--base-port 70000 is outside"),
])
def test_usage_errors_are_one_line_and_exit_2(capsys, args, fragment):
    code, out, err = run(capsys, MISSIONS / "paper.yaml", *args)
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1 and fragment in err, err


def test_rates_are_parsed_case_insensitively():
    assert cli.parse_rates(["attitude=20", "DEBUG_VECT=0"]) == {"ATTITUDE": 20.0, "DEBUG_VECT": 0.0}


def test_sysid_beyond_mavlink_is_one_line_and_exit_1(capsys, tmp_path):
    data = yaml.safe_load((MISSIONS / "paper.yaml").read_text())
    data["vehicles"][3]["id"] = 256
    data["formation"]["edges"] = [[a if a != 4 else 256, b if b != 4 else 256] for a, b in data["formation"]["edges"]]
    path = tmp_path / "big-id.yaml"
    path.write_text(yaml.safe_dump(data))
    code, out, err = run(capsys, path, "--duration", 0)
    assert code == 1 and out == ""
    line = locate(path, "vehicles[3].id")
    assert err.strip() == (f"{path}:{line}: vehicles[3].id: 256 is not a MAVLink system id (1..255), "
                           "and plant-sim serves each vehicle over MAVLink")


def test_rate_option_reaches_the_emulator(capsys, monkeypatch):
    seen = {}
    real = cli.Emulator

    def spy(mission, rates, signing_key=None, **kwargs):
        seen.update(rates)
        return real(mission, rates, signing_key, **kwargs)

    monkeypatch.setattr(cli, "Emulator", spy)
    code, _, err = run(capsys, MISSIONS / "paper.yaml", "--rate", "VFR_HUD=2", "--duration", 0)
    assert code == 0, err
    assert seen == {"VFR_HUD": 2.0}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly(sig):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:  # where vehicle 1's telemetry goes
        sink.bind(("127.0.0.1", 0))
        code, out, err = run_until_signal(sink.getsockname()[1], sig)
    assert code == 0, err
    assert out == ""
    assert err.splitlines()[-1].startswith("plant-sim: stopped after") and "(signal)" in err


def run_until_signal(base_port: int, sig) -> tuple[int, str, str]:
    """Start plant-sim, wait for its description, send ``sig``; its exit status and output."""
    proc = subprocess.Popen([sys.executable, "-m", "plant_sim.cli", str(MISSIONS / "paper.yaml"), "--base-port",
                             str(base_port), "--duration", "20"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 10
        header = proc.stderr.readline()  # the description comes once the sockets are open
        assert header.endswith("4 vehicles, 5 obstacles, home 47.397742, 8.545594, 488 m\n"), header
        assert time.monotonic() < deadline
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
    return proc.returncode, out, header + err
