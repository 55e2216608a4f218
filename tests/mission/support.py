"""Helpers for the mission-validation tests: the shipped missions, mutation by key path, problem parsing."""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

MISSION_DIR = Path(__file__).resolve().parents[2] / "mission"
PAPER = MISSION_DIR / "paper.yaml"
SHIPPED = ("paper.yaml", "cruise.yaml", "cruise-6dof.yaml", "apf-trap.yaml", "slot-in-obstacle.yaml")

DELETE = object()
"""Value for :func:`mutate` that removes the key instead of setting it."""

# The printed IDO design of the paper (Section "Simulation results").
PRINTED_W = [[30, 4, 0], [-20, 12, 0], [0, -12, 50]]
PRINTED_Q = {
    "Q1": PRINTED_W,
    "Q2": [[14, 3, 0], [-18, 3, 0], [0, -10, 10]],
    "Q3": [[40, 3, 0], [-1, 9, 0], [0, -10, 20]],
    "Q4": [[7, 3, 0], [-9, 9, 0], [0, -10, 25]],
}

_PART = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def paper_text() -> str:
    return PAPER.read_text(encoding="utf-8")


def paper_data() -> dict:
    return yaml.safe_load(paper_text())


def split_key(key: str) -> list:
    """``vehicles[1].mass_kg`` -> ``["vehicles", 1, "mass_kg"]``."""
    return [name if name else int(index) for name, index in _PART.findall(key)]


def mutate(data: dict, changes: dict) -> dict:
    """A deep copy of ``data`` with each ``key.path[i]`` set to its value (or removed for DELETE)."""
    out = copy.deepcopy(data)
    for key, value in changes.items():
        *head, last = split_key(key)
        node = out
        for part in head:
            node = node[part]
        if value is DELETE:
            del node[last]
        else:
            node[last] = value
    return out


def line_of(text: str, fragment: str) -> int:
    """1-based number of the only line of ``text`` containing ``fragment``."""
    hits = [n for n, line in enumerate(text.splitlines(), 1) if fragment in line]
    assert len(hits) == 1, f"{fragment!r} is on lines {hits} of the mission text; the test needs exactly one"
    return hits[0]


def replace_once(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times in the mission text"
    return text.replace(old, new)


@dataclass
class Result:
    code: int
    out: str
    err: str

    @property
    def err_lines(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.strip()]


@dataclass
class Expect:
    """One problem line that should be printed."""

    key: str | None
    """Exact key path, or None for a problem with the whole file."""
    fragments: list[str] = field(default_factory=list)
    """Text the message must contain."""
    line: int | None = None
    """Exact line number, when the test pins it."""


_KEYED = re.compile(r"(?P<key>[A-Za-z_]\w*(?:\[\d+\]|\.[A-Za-z_]\w*)*): (?P<msg>.*)")
_WHERE = re.compile(r"(?::(?P<line>\d+))?: (?P<rest>.*)")


def parse_problem(text: str, file: str) -> tuple[int | None, str | None, str]:
    """``FILE[:LINE]: [KEY: ]MESSAGE`` -> (line, key, message); asserts the line starts with the file."""
    assert text.startswith(file), f"problem line does not start with the file name {file!r}: {text!r}"
    where = _WHERE.fullmatch(text[len(file):])
    assert where, f"problem line is not FILE[:LINE]: ...: {text!r}"
    line = int(where["line"]) if where["line"] else None
    keyed = _KEYED.fullmatch(where["rest"])
    if keyed:
        return line, keyed["key"], keyed["msg"]
    return line, None, where["rest"]


def assert_problems(result: Result, file: str | Path, expected: list[Expect], *, code: int = 1) -> None:
    """The command failed with exactly ``expected`` on stderr, one line each, and nothing else."""
    file = str(file)
    everything = result.out + result.err
    assert "Traceback" not in everything, everything
    assert result.code == code, f"exit status {result.code}, expected {code}; stderr:\n{result.err}"
    assert result.out == "", f"a rejected mission printed on stdout:\n{result.out}"
    # First the content, independent of how the lines are broken, so that a
    # wrong message and a badly formatted one fail with different reasons.
    flat = " ".join(result.err.split())
    for exp in expected:
        for text in [file, *([exp.key] if exp.key else []), *exp.fragments]:
            assert text in flat, f"{text!r} is not in the problems printed:\n{result.err}"
    lines = result.err_lines
    assert len(lines) == len(expected), (
        f"expected {len(expected)} problem line(s), one per problem, got {len(lines)}:\n{result.err}")
    for text, exp in zip(lines, expected):
        line, key, message = parse_problem(text, file)
        assert key == exp.key, f"key {key!r}, expected {exp.key!r}: {text!r}"
        for fragment in exp.fragments:
            assert fragment in message, f"{fragment!r} not in the message of {text!r}"
        if exp.line is not None:
            assert line == exp.line, f"line {line}, expected {exp.line}: {text!r}"
