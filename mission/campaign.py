"""Pydantic schema and loader of a campaign file: many randomised flights of one base mission.

A campaign names a base mission (a path relative to the campaign file), how
many flights to fly and the seed, a sampler (``random``, ``sobol`` or
``falsifier``), fixed changes to the base mission, and the varied
parameters.  Each parameter is a key path into the mission, as in
``disturbance.input.amplitude[0]``, ``obstacles[2].center_m`` or
``vehicles[*].position_m`` (``[*]``: every element), with a distribution.

Key paths are resolved against the base mission with every default filled
in, so ``link_faults.loss`` exists even when the file has no
``link_faults`` section.  A path names one or more numbers (a vector names
each of its entries): every number gets its own independent draw, unless
the parameter is ``shared`` (one draw for all of them).  Mode ``set``
replaces the number by the draw; mode ``add`` adds the draw to it (a
jitter).

Errors are reported like a mission's: ``FILE:LINE: key.path: what is
wrong``.  This module checks the file; whether each sampled mission can be
flown is checked sample by sample, by the same validation as ``gcs check``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError, model_validator

from .load import (
    MissionError,
    Problem,
    _clean_loc,
    _line_of,
    _message,
    _parse_key,
    compose,
    format_loc,
    load_mission,
    refuse_repeated_keys,
)
from .schema import Integer, Mission, Number, Positive, Strict


class Uniform(Strict):
    kind: Literal["uniform"]
    low: Number
    high: Number

    @model_validator(mode="after")
    def _order(self):
        if not self.low < self.high:
            raise ValueError(f"low must be below high, got low {self.low:g} and high {self.high:g}")
        return self


class Normal(Strict):
    kind: Literal["normal"]
    mean: Number
    std: Positive
    clip: Annotated[list[Number], Field(min_length=2, max_length=2)] | None = None
    """[low, high]: draws outside are moved to the nearest end."""

    @model_validator(mode="after")
    def _order(self):
        if self.clip is not None and not self.clip[0] < self.clip[1]:
            raise ValueError(f"clip must be [low, high] with low below high, got {self.clip}")
        return self


class Choice(Strict):
    kind: Literal["choice"]
    values: Annotated[list[Number], Field(min_length=1)]
    """Each equally likely."""


Distribution = Annotated[Uniform | Normal | Choice, Field(discriminator="kind")]


class Parameter(Strict):
    """One varied key path of the mission."""

    path: str
    """Key path into the mission: ``obstacles[2].center_m``, ``vehicles[*].position_m``."""
    distribution: Distribution
    mode: Literal["set", "add"] = "set"
    """set: the number becomes the draw; add: the draw is added to it (a jitter)."""
    shared: bool = False
    """One draw for every number the path names, instead of one each."""


class RandomSampler(Strict):
    kind: Literal["random"]


class SobolSampler(Strict):
    kind: Literal["sobol"]
    """Scrambled Sobol points (scipy.stats.qmc), seeded by the campaign's seed."""


class FalsifierSampler(Strict):
    """The cross-entropy method: search for the smallest barrier value instead of averaging."""

    kind: Literal["falsifier"]
    population: Annotated[Integer, Field(ge=4)] = 20
    """Flights per generation; ``flights`` / ``population`` generations are flown."""
    elite_fraction: Annotated[Number, Field(gt=0, lt=1)] = 0.2
    """The fraction of each generation, the worst flights, that the next one is fitted to."""
    smoothing: Annotated[Number, Field(gt=0, le=1)] = 0.7
    """Weight of the elite fit against the previous distribution (1: the elite alone)."""
    min_std: Annotated[Number, Field(gt=0, le=1)] = 0.02
    """Smallest standard deviation of the search, as a fraction of each parameter's range."""


Sampler = Annotated[RandomSampler | SobolSampler | FalsifierSampler, Field(discriminator="kind")]


class Campaign(Strict):
    name: str
    description: str = ""
    mission: str
    """The base mission file, relative to the campaign file."""
    flights: Annotated[Integer, Field(ge=1, le=1_000_000)]
    seed: Annotated[Integer, Field(ge=0)] = 0
    sampler: Sampler = RandomSampler(kind="random")
    avoidance: Literal["robust", "cbf", "apf"] = "robust"
    """The safety filter flown, as `gcs run --avoidance`: the robust filter by default."""
    observer: Literal["ido", "eso", "none"] = "ido"
    fixed: dict[str, Number] = {}
    """Key path -> value set in every flight before the parameters are drawn (e.g. ``run.duration_s``)."""
    parameters: Annotated[list[Parameter], Field(min_length=1)]


# -- key paths ----------------------------------------------------------------------
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[(?:\d+|\*)\])*)$")


class PathError(ValueError):
    """A key path that does not name numbers of the mission."""


def _steps(path: str) -> list[str | int | None]:
    """``vehicles[*].position_m`` -> ['vehicles', None, 'position_m'] (None: every element)."""
    out: list[str | int | None] = []
    for part in path.split("."):
        match = _SEGMENT.match(part)
        if not match:
            raise PathError(f"{path!r} is not a key path (keys separated by '.', indices as [2] or [*])")
        out.append(match.group(1))
        out.extend(None if i == "*" else int(i) for i in re.findall(r"\[(\d+|\*)\]", match.group(2)))
    return out


def _text(steps: list) -> str:
    out = ""
    for s in steps:
        out += f"[{s}]" if isinstance(s, int) else ("." if out else "") + s
    return out


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def resolve(data: dict, path: str) -> list[str]:
    """Every number of ``data`` (a mission as a dict) that ``path`` names, as concrete key paths.

    Raises PathError naming the first key that does not exist or does not lead to numbers.
    """
    found: list[str] = []

    def walk(node, steps, done):
        if not steps:
            if _number(node):
                found.append(_text(done))
            elif isinstance(node, list) and node:
                for k, item in enumerate(node):
                    walk(item, [], done + [k])
            else:
                what = "null" if node is None else type(node).__name__ if not isinstance(node, list) else "empty list"
                raise PathError(f"{_text(done) or path} is {what}, not a number or a list of numbers")
            return
        step, rest = steps[0], steps[1:]
        if isinstance(step, str):
            if isinstance(node, list):
                raise PathError(f"{_text(done)} is a list, not a mapping: give an index, as {_text(done)}[0] "
                                f"or {_text(done)}[*]")
            if not isinstance(node, dict) or step not in node:
                raise PathError(f"{_text(done + [step])} does not exist in the mission")
            walk(node[step], rest, done + [step])
        elif not isinstance(node, list):
            raise PathError(f"{_text(done)} is not a list, so it has no index")
        elif step is None:
            if not node:
                raise PathError(f"{_text(done)} is empty")
            for k, item in enumerate(node):
                walk(item, rest, done + [k])
        elif step >= len(node):
            raise PathError(f"{_text(done)} has {len(node)} entries, so it has no [{step}]")
        else:
            walk(node[step], rest, done + [step])

    walk(data, _steps(path), [])
    return found


def get(data: dict, leaf: str):
    node = data
    for step in _parse_key(leaf):
        node = node[step]
    return node


def put(data: dict, leaf: str, value) -> None:
    """Set the number at a concrete key path (from :func:`resolve`) in place."""
    steps = _parse_key(leaf)
    node = data
    for step in steps[:-1]:
        node = node[step]
    node[steps[-1]] = value


# -- the loaded campaign --------------------------------------------------------------
@dataclass(frozen=True)
class Dimension:
    """One independent draw of a flight: a parameter's number, or all of them if it is shared."""

    column: str
    """Its name in the results: the concrete key path, or the parameter's own path if shared."""
    parameter: int
    """Index into ``Campaign.parameters``."""
    leaves: tuple[str, ...]
    """The concrete key paths the draw goes into."""


@dataclass(frozen=True)
class LoadedCampaign:
    """A validated campaign and its resolved base mission."""

    spec: Campaign
    file: str
    mission_file: str
    base: dict
    """The base mission as a dict, every default filled in, with ``fixed`` applied."""
    dimensions: tuple[Dimension, ...]

    @property
    def columns(self) -> list[str]:
        return [d.column for d in self.dimensions]

    def fingerprint(self) -> str:
        """Hash of everything that decides the flights (not their count): a resumed campaign must match it."""
        spec = self.spec.model_dump(mode="json", exclude={"flights", "description"})
        blob = json.dumps({"spec": spec, "base": self.base}, sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def _problems_of(exc: ValidationError, name: str, node) -> list[Problem]:
    out = []
    for err in exc.errors():
        loc = tuple(p for p in err["loc"] if isinstance(p, int) or not (
            p.startswith("function-") or p in {"uniform", "normal", "choice", "random", "sobol", "falsifier"}))
        out.append(Problem(name, format_loc(loc), _message(err), _line_of(node, loc)))
    return out


def _compose(path: Path) -> tuple[Any, Any]:
    name, node, data = compose(path)
    if not isinstance(data, dict):
        raise MissionError([Problem(name, "", "a campaign file is a YAML mapping of keys")])
    refuse_repeated_keys(name, node)
    return node, data


def load_campaign(path: str | Path) -> LoadedCampaign:
    """Parse and validate a campaign file and its base mission; raise MissionError listing every problem."""
    path = Path(path)
    name = str(path)
    node, data = _compose(path)
    try:
        spec = Campaign.model_validate(data)
    except ValidationError as exc:
        raise MissionError(_problems_of(exc, name, node)) from None
    mission_path = Path(os.path.normpath(path.parent / spec.mission))
    if not mission_path.is_file():
        raise MissionError([Problem(name, "mission", f"{mission_path} is not a mission file",
                                    _line_of(node, ("mission",)))])
    base = load_mission(mission_path).model_dump(mode="json")  # a broken base mission reports its own lines
    problems = []
    for key, value in spec.fixed.items():
        try:
            leaves = resolve(base, key)
        except PathError as exc:
            problems.append(Problem(name, f"fixed.{key}", str(exc), _line_of(node, ("fixed", key))))
            continue
        for leaf in leaves:
            old = get(base, leaf)
            put(base, leaf, _as_type(value, old))
    dims: list[Dimension] = []
    for k, par in enumerate(spec.parameters):
        where = ("parameters", k, "path")
        try:
            leaves = resolve(base, par.path)
        except PathError as exc:
            problems.append(Problem(name, format_loc(where), str(exc), _line_of(node, where)))
            continue
        if par.shared:
            dims.append(Dimension(par.path, k, tuple(leaves)))
        else:
            dims.extend(Dimension(leaf, k, (leaf,)) for leaf in leaves)
    seen: dict[str, int] = {}
    for d in dims:
        if d.column in seen and seen[d.column] != d.parameter:
            where = ("parameters", d.parameter, "path")
            problems.append(Problem(name, format_loc(where), f"{d.column} is already varied by "
                                    f"parameters[{seen[d.column]}]", _line_of(node, where)))
        seen.setdefault(d.column, d.parameter)
    if problems:
        raise MissionError(problems)
    return LoadedCampaign(spec, name, str(mission_path), base, tuple(dims))


def _as_type(value: float, like):
    """A whole number where the mission holds an integer (``run.seed``); the float otherwise."""
    if isinstance(like, int) and not isinstance(like, bool):
        return int(round(value))
    return float(value)


def apply(campaign: LoadedCampaign, values: dict[str, float], seed: int) -> dict:
    """The mission of one flight as a dict: the base with ``run.seed`` = ``seed`` and each drawn value applied.

    ``values`` maps each dimension's column to its draw; ``add`` parameters add it to the base number.
    """
    import copy
    data = copy.deepcopy(campaign.base)
    data["run"]["seed"] = int(seed)
    for dim in campaign.dimensions:
        par = campaign.spec.parameters[dim.parameter]
        for leaf in dim.leaves:
            old = get(campaign.base, leaf)
            new = old + values[dim.column] if par.mode == "add" else values[dim.column]
            put(data, leaf, _as_type(new, old))
    return data


def validate_flight(data: dict) -> tuple[Mission | None, list[str]]:
    """The schema's and the cross-field checks of one sampled mission: (mission, []) or (None, problems).

    Each problem is ``key.path: what is wrong``; ``gcs.flight.assemble.check`` adds the ground station's own.
    """
    try:
        mission = Mission.model_validate(data)
    except ValidationError as exc:
        return None, [f"{format_loc(_clean_loc(e['loc']))}: {_message(e)}" for e in exc.errors()]
    problems = [f"{key}: {msg}" for key, msg in mission.problems()]
    return (None, problems) if problems else (mission, [])

