"""The signing key file (mission.signing.load_signing_key) and how both command lines report a bad one."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from mission.signing import SignedLink, SigningKeyError, load_signing_key

MISSIONS = Path(__file__).resolve().parents[2] / "mission"
KEY = bytes(range(1, 33))


@pytest.mark.parametrize("content", [KEY, KEY.hex().encode(), KEY.hex().encode() + b"\n",
                                     KEY.hex().upper().encode() + b"\r\n"],
                         ids=["raw", "hex", "hex+newline", "HEX+crlf"])
def test_accepted_key_files(tmp_path, content):
    path = tmp_path / "key"
    path.write_bytes(content)
    assert load_signing_key(path) == KEY


def _bad(tmp_path, name: str) -> Path:
    path = tmp_path / name
    if name == "short":
        path.write_bytes(KEY.hex()[:-2].encode() + b"\n")
    elif name == "long":
        path.write_bytes(KEY + b"!")
    elif name == "not-hex":
        path.write_bytes(("zz" + KEY.hex()[2:]).encode())
    elif name == "hex-of-16-bytes":
        path.write_bytes(KEY[:16].hex().encode())  # 32 characters: not to be taken as 32 raw bytes
    elif name == "zeros":
        path.write_bytes(bytes(32))
    elif name == "directory":
        path.mkdir()
    elif name == "fifo":
        os.mkfifo(path)  # no writer ever opens it: a plain read would wait forever
    elif name == "device":
        path.symlink_to(os.devnull)
    elif name == "below-a-file":
        path.write_text("")
        path = path / "key"
    elif name == "symlink-loop":
        path.symlink_to(path)
    return path


@pytest.mark.parametrize("name, match", [
    ("missing", "no such signing key file"),
    ("short", "32 raw bytes or 64 hex characters, this file holds 63 bytes"),
    ("long", "this file holds 33 bytes"),
    ("not-hex", "64 characters long but not hexadecimal"),
    ("hex-of-16-bytes", "this file holds 32 bytes"),
    ("zeros", "all zeros"),
    ("directory", "is a directory"),
    ("device", "is not a regular file"),
    ("below-a-file", "cannot read the signing key file: Not a directory"),
    ("symlink-loop", "cannot read the signing key file: Too many levels of symbolic links"),
])
def test_rejected_key_files_name_the_file_and_the_problem(tmp_path, name, match):
    path = _bad(tmp_path, name)
    with pytest.raises(SigningKeyError, match=match) as info:
        load_signing_key(path)
    assert str(info.value).startswith(f"{path}: ")
    assert KEY.hex()[4:20] not in str(info.value).lower()


def test_a_fifo_key_file_is_refused_at_once(tmp_path):
    """A FIFO (or device) given as the key file is refused without reading it: the command does not hang
    waiting for a writer that never comes."""
    path = _bad(tmp_path, "fifo")
    outcome = {}

    def load():
        try:
            load_signing_key(path)
        except SigningKeyError as exc:
            outcome["error"] = str(exc)

    reader = threading.Thread(target=load, daemon=True)
    reader.start()
    reader.join(timeout=5.0)
    if reader.is_alive():  # it is blocked opening the FIFO: a writer that opens and closes lets it go
        with open(path, "wb"):
            pass
        reader.join(timeout=5.0)
        pytest.fail("load_signing_key blocked reading a FIFO")
    assert outcome["error"] == f"{path}: is not a regular file (a FIFO, socket or device), not a signing key file"


def _run(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("command", [
    ("gcs.cli", "run", str(MISSIONS / "paper.yaml")),
    ("gcs.cli", "compare", str(MISSIONS / "paper.yaml")),
    ("plant_sim.cli", str(MISSIONS / "paper.yaml"), "--duration", "0"),
], ids=["gcs run", "gcs compare", "plant-sim"])
@pytest.mark.parametrize("name", ["missing", "not-hex", "short", "fifo"])
def test_command_lines_say_one_line_and_exit_1(tmp_path, command, name):
    path = _bad(tmp_path, name)
    out = ["--out", str(tmp_path / "out")] if command[0] == "gcs.cli" else []
    done = _run(*command, *out, "--signing-key-file", str(path))
    assert done.returncode == 1, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith(("gcs:", "plant-sim:"))]
    assert len(lines) == 1 and str(path) in lines[0] and "Traceback" not in done.stderr
    assert "signing key" in lines[0]
    assert KEY.hex()[2:20] not in done.stderr.lower()
    assert not (tmp_path / "out").exists()


def test_the_key_is_not_in_the_repr_of_a_signed_link():
    link = SignedLink(mavlink.MAVLink(None), KEY, link_id=3)
    assert repr(link) == "SignedLink(link_id=3, rejected={})"
    with pytest.raises(ValueError, match="a signing key is 32 bytes, got 31"):
        SignedLink(mavlink.MAVLink(None), KEY[:31])
