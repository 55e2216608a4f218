"""Campaign flights, in a Dask worker: each mission flown as ``gcs run`` flies it, reduced to a row.

A flight alone (:func:`fly_flight`) goes through :func:`gcs.flight.runner.fly` over MAVLink bytes
against the embedded emulator in lockstep (:func:`gcs.flight.embedded.lockstep_transport`), the
path of ``gcs run`` without a live log.  Flights of one :func:`gcs.flight.batch.batch_key` fly
together (:func:`fly_flights`) as one vectorised fleet, each its own group, against a plant that
computes what the byte pipes carry (:class:`gcs.flight.embedded.BatchTransport`): each gets the
record, bit for bit, that it gets alone (tests/test_campaign_batch.py).  A row holds the headline
metrics of :func:`gcs.results.metrics.run_metrics`, which :func:`headline` picks out, and whether
the flight failed (:func:`failed`).
"""

from __future__ import annotations

import math

from mission import Mission

HEADLINE = {
    "collisions": "samples inside an obstacle plus samples closer than safety.min_separation_m to another follower",
    "min_clearance_m": "smallest distance from any vehicle to any obstacle surface, m (NaN without obstacles)",
    "min_separation_m": "smallest distance between two followers, m",
    "formation_converged_s": "when the latest follower converged to its slot, s (NaN: never)",
    "final_slot_error_max_m": "largest slot error at the last sample, m",
    "ido_coverage_min": "smallest fraction of samples inside the IDO interval, over vehicles and axes",
    "qp_infeasible_steps": "control steps on which the CBF-QP needed slack or fell back",
    "samples_below_stall": "samples of any vehicle below its stall speed",
    "min_barrier_m": "smallest signed distance to any barrier surface, m; negative: a barrier was crossed "
                     "(NaN where the run does not report it)",
    "margin_used_m": "how much of the safety margin the flight used, m (NaN where the run does not report it)",
    "saturated_steps": "steps on which an input limit cut the command (NaN where the run does not report it)",
    "relaxed_steps": "steps on which the CBF-QP was relaxed (NaN where the run does not report it)",
    "departure_steps": "steps on which the input applied strayed from what the robust filter took it to be beyond "
                       "the stated model error (an autopilot's lag): its guarantee is not underpinned there (NaN "
                       "where the run does not report it)",
}
"""The headline metrics of a flight, each a float column of ``flights.parquet``, and what it means."""

DERIVED = {
    "barrier_m": "the smallest barrier value: min_barrier_m where the run reports it, else the smaller of "
                 "min_clearance_m - safety.margin_m and min_separation_m - (safety.min_separation_m + "
                 "safety.margin_m); the falsifier minimises it and the worst flights are the smallest",
    "duration_s": "mission time flown, s",
    "complete": "the flight flew its whole duration (false: stopped, e.g. a lost vehicle cut followers off "
                "the leader and re-pinning is off)",
    "failed": "the flight failed: see FAILURE",
}

FAILURE = ("a flight fails when it has a collision, or crosses a barrier (min_barrier_m < 0) on a flight whose "
           "CBF-QP was never relaxed (relaxed_steps, or qp_infeasible_steps where relaxed_steps is not reported, "
           "is 0), or has any sample below stall speed")
"""What ``failed`` means; :func:`failed` is the one place that decides it."""


def _number(x) -> float:
    return math.nan if x is None else float(x)


def headline(run_metrics: dict) -> dict[str, float]:
    """The headline metrics of one run's metrics (a run of ``metrics.json``), NaN where absent; see HEADLINE."""
    s = run_metrics["summary"]
    qp = run_metrics.get("qp") or {}
    stall = sum(f["input_envelope"]["samples_below_stall"] for f in run_metrics.get("followers", {}).values())
    return {
        "collisions": _number(s.get("collisions")),
        "min_clearance_m": _number(s.get("min_clearance_m")),
        "min_separation_m": _number(s.get("min_separation_m")),
        "formation_converged_s": _number(s.get("formation_converged_s")),
        "final_slot_error_max_m": _number(s.get("final_slot_error_max_m")),
        "ido_coverage_min": _number(s.get("ido_coverage_min")),
        "qp_infeasible_steps": _number(qp.get("infeasible_steps")),
        "samples_below_stall": _number(s.get("samples_below_stall", stall)),
        "min_barrier_m": _number(s.get("min_barrier_m")),
        "margin_used_m": _number(s.get("margin_used_m")),
        "saturated_steps": _number(s.get("saturated_steps")),
        "relaxed_steps": _number(s.get("relaxed_steps")),
        "departure_steps": _number(s.get("departure_steps")),
    }


REASONS = ("collision", "barrier crossed", "below stall")


def failure_reasons(row: dict) -> list[str]:
    """Why a flight's headline metrics make it a failure (of REASONS; empty: it did not fail). FAILURE says when."""
    relaxed = row["relaxed_steps"] if math.isfinite(row["relaxed_steps"]) else row["qp_infeasible_steps"]
    crossed = row["min_barrier_m"] < 0 and not relaxed > 0
    flags = (row["collisions"] > 0, crossed, row["samples_below_stall"] > 0)
    return [reason for reason, flag in zip(REASONS, flags) if flag]


def failed(row: dict) -> bool:
    """Whether a flight failed: :func:`failure_reasons` gives any."""
    return bool(failure_reasons(row))


def barrier_value(row: dict, mission: Mission) -> float:
    """The smallest barrier value of a flight, m (DERIVED['barrier_m'])."""
    if math.isfinite(row["min_barrier_m"]):
        return row["min_barrier_m"]
    safety = mission.safety
    values = [row["min_separation_m"] - (safety.min_separation_m + safety.margin_m)]
    if math.isfinite(row["min_clearance_m"]):
        values.append(row["min_clearance_m"] - safety.margin_m)
    finite = [v for v in values if math.isfinite(v)]
    return min(finite) if finite else math.nan


class FlightInterrupted(RuntimeError):
    """The flight was stopped by Ctrl-C in its worker: it has no result and is flown again on resume."""


def fly_flight(data: dict, avoidance: str, observer: str) -> dict:
    """Fly one sampled mission (a validated mission as a dict) and return its row of results.

    Runs in a Dask worker; imports the flight code there.
    """
    from gcs.flight import assemble
    from gcs.flight.embedded import lockstep_transport
    from gcs.flight.flights import _fly_one
    from gcs.results.metrics import run_metrics

    mission = Mission.model_validate(data)
    record = _fly_one(mission, assemble.Configuration(avoidance, observer), lockstep_transport(mission), None, None)
    if not record.complete and any("interrupted" in e for e in record.events):
        raise FlightInterrupted("interrupted")
    return row_of(run_metrics(record), mission)


def fly_flights(datas: list[dict], avoidance: str, observer: str) -> list[dict]:
    """Fly sampled missions of one batch key as one fleet (:func:`gcs.flight.batch.fly_batch`); a row each.

    Runs in a Dask worker.  Should the batch raise, each flight is flown again alone, so that an error
    is the row of the flight that raised it, ``{"status": "error", "problem": ...}``, as from
    :func:`fly_flight`.  Ctrl-C in the worker raises FlightInterrupted: no flight of the batch has a row.
    """
    from gcs.flight import assemble
    from gcs.flight.batch import fly_batch
    from gcs.results.metrics import run_metrics

    missions = [Mission.model_validate(d) for d in datas]
    try:
        records = fly_batch(missions, assemble.Configuration(avoidance, observer))
    except KeyboardInterrupt:
        raise FlightInterrupted("interrupted") from None
    except Exception:  # noqa: BLE001  # each alone: an error belongs to the flight that raised it
        return [_alone(d, avoidance, observer) for d in datas]
    if any(not r.complete and any("interrupted" in e for e in r.events) for r in records):
        raise FlightInterrupted("interrupted")
    return [row_of(run_metrics(r), m) for r, m in zip(records, missions)]


def _alone(data: dict, avoidance: str, observer: str) -> dict:
    try:
        return fly_flight(data, avoidance, observer)
    except FlightInterrupted:
        raise
    except Exception as exc:  # noqa: BLE001
        return {"status": "error", "problem": f"{type(exc).__name__}: {exc}"}


def row_of(run_metrics: dict, mission: Mission) -> dict:
    """A flight's row from its run metrics: the headline, the barrier value, the duration and failure."""
    row = headline(run_metrics)
    row["barrier_m"] = barrier_value(row, mission)
    row["duration_s"] = _number(run_metrics.get("duration_s"))
    row["complete"] = bool(run_metrics.get("complete", True))
    row["failed"] = failed(row)
    return row
