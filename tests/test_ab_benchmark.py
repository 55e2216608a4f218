"""benchmarks/ab.py: an earlier commit's ground station timed beside this one's, in one process."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "ab.py"


def _is_checkout() -> bool:
    return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True).returncode == 0


@pytest.fixture(autouse=True, scope="module")
def checkout():
    """The suite runs in a git checkout (CI's is a fresh clone): benchmarks/ab.py reads earlier commits."""
    assert _is_checkout(), f"{ROOT} is not a git checkout; benchmarks/ab.py needs one"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120, cwd=ROOT)


def test_control_step_against_head_gives_both_medians_and_their_ratio():
    run = _run("HEAD", "--vehicles", "4", "--repeats", "40", "--chunk", "10")
    assert run.returncode == 0, run.stderr
    [line] = run.stdout.splitlines()
    m = re.fullmatch(r"control step N=4 M=20: this checkout ([\d.]+) ms, base ([\d.]+) ms "
                     r"\(medians of 40 each\); this / base ([\d.]+)", line)
    assert m, line
    this, base, ratio = map(float, m.groups())
    assert this > 0 and base > 0 and abs(ratio - this / base) < 0.01 * ratio + 1e-3


def test_an_unknown_commit_is_one_line_from_git():
    run = _run("no-such-commit-anywhere")
    assert run.returncode == 1
    assert run.stderr.strip().startswith("benchmarks/ab.py: git archive no-such-commit-anywhere:")
    assert len(run.stderr.strip().splitlines()) == 1 and "Traceback" not in run.stderr
