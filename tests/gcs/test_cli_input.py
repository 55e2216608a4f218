"""Bad command-line input to `gcs run` and `gcs compare`: one line naming what is wrong, exit 1, no traceback,
found before anything flies, and nothing left beside ``--out``."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from gcs import cli
from gcs.flight import flights
from tests.conftest import MISSIONS
from tests.ports import free_port

PAPER = MISSIONS / "paper.yaml"


@pytest.fixture
def no_flight(monkeypatch):
    """Make any flight fail the test: bad input must be refused before one starts."""

    def refuse(*args, **kwargs):
        raise AssertionError("a flight started despite bad input")

    monkeypatch.setattr(flights, "fly_all", refuse)
    monkeypatch.setattr(flights, "fly_connected", refuse)


def tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def one_line(capsys, argv: list[str]) -> str:
    """Run ``gcs argv`` in-process; assert exit 1, nothing on stdout, one stderr line; return that line."""
    code = cli.main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    assert code == 1, err
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("gcs: "), lines[0]
    return lines[0]


# -- --connect URLs ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("url, fragment", [
    ("http://127.0.0.1:14540", "unknown scheme; expected one of udpin:"),
    ("udpin:127.0.0.1", "the port is missing"),
    ("udpin:127.0.0.1:70000", "the port 70000 is outside 1..65535"),
    ("tcp:127.0.0.1:fivesevensixty", "the port 'fivesevensixty' is not a number"),
    ("udpout:no-such-host.invalid:14550", "cannot resolve the host 'no-such-host.invalid'"),
    ("serial:/dev/no-such-radio:57600", "no such device /dev/no-such-radio"),
], ids=["unknown-scheme", "missing-port", "port-out-of-range", "port-not-a-number", "unresolvable-host",
        "missing-serial-device"])
def test_bad_connect_url(capsys, tmp_path, no_flight, url, fragment):
    line = one_line(capsys, ["run", str(PAPER), "--out", str(tmp_path / "out"), "--connect", url])
    assert url in line and fragment in line, line
    assert tree(tmp_path) == []


def test_the_bad_one_of_several_urls_is_named(capsys, tmp_path, no_flight):
    good = f"udpin:127.0.0.1:{free_port()}"
    line = one_line(capsys, ["run", str(PAPER), "--out", str(tmp_path / "out"), "--connect", good,
                             "--connect", "udpin:127.0.0.1:0"])
    assert "'udpin:127.0.0.1:0'" in line and good not in line, line


@pytest.mark.parametrize("reuse", [False, True], ids=["plain", "reuseaddr"])
def test_udp_port_in_use(capsys, tmp_path, no_flight, reuse):
    """Held with SO_REUSEADDR (as pymavlink's own udpin holds it), pymavlink alone would share it silently."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        if reuse:
            holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        line = one_line(capsys, ["run", str(PAPER), "--out", str(tmp_path / "out"),
                                 "--connect", f"udpin:127.0.0.1:{port}"])
    assert line == (f"gcs: cannot open udpin:127.0.0.1:{port}: udpin port {port} on 127.0.0.1 is already in use by "
                    "another program (another ground station, MAVProxy, QGroundControl?)")
    assert tree(tmp_path) == []


def test_tcp_port_in_use(capsys, tmp_path, no_flight):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        port = holder.getsockname()[1]
        line = one_line(capsys, ["run", str(PAPER), "--out", str(tmp_path / "out"),
                                 "--connect", f"tcpin:127.0.0.1:{port}"])
    assert f"tcpin port {port} on 127.0.0.1 is already in use" in line


def test_a_bad_mission_is_reported_before_a_bad_url(capsys, tmp_path, no_flight):
    bad = tmp_path / "bad.yaml"
    bad.write_text(PAPER.read_text().replace("duration_s: 31.6", "duration_s: -1"))
    code = cli.main(["run", str(bad), "--out", str(tmp_path / "out"), "--connect", "nonsense"])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith(f"{bad}:") and "run.duration_s" in err and "nonsense" not in err


# -- --out --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("command", ["run", "compare"])
def test_out_is_a_file(capsys, tmp_path, no_flight, command):
    target = tmp_path / "results"
    target.write_text("keep me")
    line = one_line(capsys, [command, str(PAPER), "--out", str(target)])
    assert line == f"gcs: --out {target}: exists and is not a folder"
    assert target.read_text() == "keep me" and tree(tmp_path) == ["results"]


def test_out_below_a_file(capsys, tmp_path, no_flight):
    (tmp_path / "file").write_text("")
    line = one_line(capsys, ["run", str(PAPER), "--out", str(tmp_path / "file" / "deeper" / "out")])
    assert line == f"gcs: --out {tmp_path / 'file' / 'deeper' / 'out'}: {tmp_path / 'file'} is a file, not a folder"
    assert tree(tmp_path) == ["file"]


def test_out_in_a_folder_nobody_may_write(capsys, no_flight):
    """A folder the user may not write is refused before the flight, root included: Linux refuses every
    write to the /proc/sys folder itself, whoever asks (a mode-0500 folder would not stop root)."""
    line = one_line(capsys, ["run", str(PAPER), "--out", "/proc/sys/gcs-results"])
    assert line == "gcs: --out /proc/sys/gcs-results: the folder /proc/sys is not writable"
    assert not Path("/proc/sys/gcs-results").exists()


def test_out_where_nobody_may_write(capsys, no_flight):
    """/proc takes no new entries from anyone, root included."""
    line = one_line(capsys, ["run", str(PAPER), "--out", "/proc/gcs-results"])
    assert "/proc/gcs-results" in line, line
    assert not Path("/proc/gcs-results").exists()


# -- as a user runs it --------------------------------------------------------------------------------------------
def test_port_in_use_through_the_real_command(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "FORCE_COLOR")}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "gcs.cli", "run", str(PAPER), "--out", str(tmp_path / "out"),
                               "--connect", f"udpin:127.0.0.1:{port}"], capture_output=True, text=True, env=env,
                              timeout=120)
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.splitlines() == [f"gcs: cannot open udpin:127.0.0.1:{port}: udpin port {port} on 127.0.0.1 "
                                        "is already in use by another program (another ground station, MAVProxy, "
                                        "QGroundControl?)"]
    assert tree(tmp_path) == []
