"""Read a mission YAML file into a :class:`~mission.schema.Mission`, with clear errors.

Every problem is reported as ``FILE:LINE: KEY.PATH: what is wrong``; the line
is where the key stands in the file, when it can be found.  Nothing here
prints or exits; callers format :class:`MissionError` for their users.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from .schema import Mission

MAX_BYTES = 4 * 1024 * 1024


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a mission file."""

    file: str
    key: str
    message: str
    line: int | None = None

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else self.file
        return f"{where}: {self.key}: {self.message}" if self.key else f"{where}: {self.message}"


class MissionError(Exception):
    """A mission file could not be used; ``problems`` lists every reason found."""

    def __init__(self, problems: list[Problem]):
        self.problems = problems
        super().__init__("\n".join(str(p) for p in problems))


def format_loc(loc: tuple) -> str:
    """Pydantic location tuple -> ``vehicles[2].mass_kg``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _line_of(node, loc: tuple) -> int | None:
    """Line (1-based) of the YAML node at a pydantic location, or of its nearest parent."""
    line = node.start_mark.line + 1 if node is not None else None
    for part in loc:
        if isinstance(node, yaml.MappingNode) and isinstance(part, str):
            pair = next(((k, v) for k, v in node.value if getattr(k, "value", None) == part), None)
            if pair is None:
                return line
            node, line = pair[1], pair[0].start_mark.line + 1  # report the key's own line
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and part < len(node.value):
            node = node.value[part]
            line = node.start_mark.line + 1
        # other parts are pydantic's union tags and validator names: skip them
    return line


def _repeated_keys(node, loc: tuple = (), seen_nodes: set | None = None):
    """(location, line, first line) of every key repeated within one mapping."""
    seen_nodes = set() if seen_nodes is None else seen_nodes
    if id(node) in seen_nodes:  # YAML aliases can share nodes
        return
    seen_nodes.add(id(node))
    if isinstance(node, yaml.MappingNode):
        first: dict = {}
        for key, value in node.value:
            label = getattr(key, "value", None)
            if isinstance(key, yaml.ScalarNode):
                if label in first:
                    yield loc + (label,), key.start_mark.line + 1, first[label]
                else:
                    first[label] = key.start_mark.line + 1
            yield from _repeated_keys(value, loc + (label,), seen_nodes)
    elif isinstance(node, yaml.SequenceNode):
        for k, item in enumerate(node.value):
            yield from _repeated_keys(item, loc + (k,), seen_nodes)


def _clean_loc(loc: tuple) -> tuple:
    """Drop pydantic's union tags and validator names so the path is the file's own keys."""
    return tuple(p for p in loc if isinstance(p, int) or not (p.startswith("function-") or p in {
        "polynomial", "straight", "min_jerk", "sine", "random", "constant"}))


_KINDS = {"reference": "polynomial, straight or min_jerk", "input": "sine, random or constant"}
"""The variants of each section that ``kind`` chooses between, by the section's key."""


def _message(err: dict) -> str:
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if err["type"] == "extra_forbidden":
        return "unknown key"
    if err["type"] == "finite_number":
        return f"must be a finite number, got {err.get('input')!r}"
    if err["type"] == "missing":
        return "required key is missing"
    if err["type"] == "union_tag_not_found":  # pydantic: "Unable to extract tag using discriminator 'kind'"
        kinds = _KINDS.get(next((p for p in reversed(err["loc"]) if isinstance(p, str)), ""))
        return "required key kind is missing" + (f"; it is one of {kinds}" if kinds else "")
    if err["type"] == "union_tag_invalid":
        return f"kind {err['ctx']['tag']!r} is not one of {err['ctx']['expected_tags']}"
    if err["type"] == "value_error" and "got " in msg:  # the validator already says what it got
        return msg
    if "input" in err and err["type"] not in ("model_type",) and not isinstance(err["input"], (dict, list)):
        msg += f" (got {err['input']!r})"
    return msg


def read_text(path: Path) -> str:
    """The file's text; raises MissionError if it is missing, too large or not UTF-8 text."""
    name = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise MissionError([Problem(name, "", "no such file")]) from None
    except IsADirectoryError:
        raise MissionError([Problem(name, "", "is a directory, not a mission file")]) from None
    except OSError as exc:
        raise MissionError([Problem(name, "", f"cannot be read: {exc.strerror}")]) from None
    if len(raw) > MAX_BYTES:
        raise MissionError([Problem(name, "", f"is {len(raw)} bytes; a mission file is at most {MAX_BYTES}")])
    if b"\x00" in raw:
        raise MissionError([Problem(name, "", "is a binary file, not YAML text")])
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MissionError([Problem(name, "", f"is not UTF-8 text (bad byte at offset {exc.start})")]) from None


def _syntax_problem(name: str, exc: yaml.YAMLError) -> Problem:
    """``FILE:LINE: YAML syntax error at column C: what``, and where an unclosed construct opens."""
    mark = getattr(exc, "problem_mark", None)
    what = getattr(exc, "problem", None) or str(exc)
    context, opened = getattr(exc, "context", None), getattr(exc, "context_mark", None)
    if context and opened is not None and (mark is None or opened.line != mark.line):
        what += f" ({context} that starts on line {opened.line + 1}, column {opened.column + 1})"
    where = f" at column {mark.column + 1}" if mark else ""
    return Problem(name, "", f"YAML syntax error{where}: {what}", mark.line + 1 if mark else None)


def compose(path: Path) -> tuple[str, Any, Any]:
    """A YAML file's name, node tree (for line numbers) and data; a syntax error is one MissionError."""
    name = str(path)
    text = read_text(path)
    try:
        return name, yaml.compose(text, Loader=yaml.SafeLoader), yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MissionError([_syntax_problem(name, exc)]) from None


def refuse_repeated_keys(name: str, node) -> None:
    """Raise MissionError for keys a mapping repeats: YAML would keep only the last of them."""
    repeated = list(_repeated_keys(node))
    if repeated:
        raise MissionError([Problem(name, format_loc(loc), f"repeated key (first on line {first}); "
                                    "YAML would silently keep only the last", line) for loc, line, first in repeated])


def load_mission(path: str | Path) -> Mission:
    """Parse and validate a mission file; raise :class:`MissionError` listing every problem."""
    name, node, data = compose(Path(path))
    if data is None:
        raise MissionError([Problem(name, "", "the file is empty; a mission is a YAML mapping")])
    if not isinstance(data, dict):
        raise MissionError([Problem(name, "", f"the top level must be a mapping of keys, got {type(data).__name__}")])
    refuse_repeated_keys(name, node)
    try:
        mission = Mission.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = _clean_loc(err["loc"])
            problems.append(Problem(name, format_loc(loc), _message(err), _line_of(node, loc)))
        raise MissionError(problems) from None
    problems = [Problem(name, key, msg, _line_of(node, _parse_key(key))) for key, msg in mission.problems()]
    if problems:
        raise MissionError(problems)
    return mission


def locate(path: str | Path, key: str) -> int | None:
    """Line of ``key`` (as in ``formation.edges`` or ``vehicles[2].mass_kg``) in a readable YAML file."""
    return locator(path)(key)


def locator(path: str | Path):
    """:func:`locate` for many keys of one file: the file is parsed once; returns ``key -> line or None``."""
    try:
        node = yaml.compose(Path(path).read_text(encoding="utf-8"), Loader=yaml.SafeLoader)
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return lambda key: None
    return lambda key: _line_of(node, _parse_key(key))


def _parse_key(key: str) -> tuple:
    out: list = []
    for part in key.replace("]", "").split("."):
        head, *idx = part.split("[")
        out.append(head)
        out.extend(int(i) for i in idx)
    return tuple(out)
