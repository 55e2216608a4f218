"""Fly a campaign on Dask: an embedded ``distributed.LocalCluster``, or an existing cluster by address.

The campaign code decides which flights to fly and writes what comes back;
the flight itself (:func:`gcs.campaign.flight.fly_flight`) knows nothing of
Dask.  One flight is one task.  A task whose worker dies is run again by
the scheduler elsewhere; a result is written once, under its flight index.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
import time
import uuid
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from mission.campaign import LoadedCampaign, apply, validate_flight

from .flight import FlightInterrupted, fly_flight
from .results import Store
from .sampling import falsifier_for, flight_seed, points_for, values

CONNECT_TIMEOUT_S = 30.0


class EngineError(RuntimeError):
    """The Dask cluster cannot be reached or started."""


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator:
    """A ``distributed.Client``: to ``scheduler``, or to an embedded LocalCluster of ``workers`` processes.

    The embedded cluster has one single-threaded worker process per core unless ``workers`` says otherwise,
    and no dashboard.
    """
    from distributed import Client, LocalCluster
    for name in ("distributed", "tornado"):  # their shutdown chatter is not the user's business
        logging.getLogger(name).setLevel(logging.ERROR)
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise EngineError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        try:
            yield client
        finally:
            client.close()
        return
    # Ctrl-C is the sweep's to handle: worker processes started with SIGINT ignored keep it ignored (Python
    # installs its KeyboardInterrupt handler only where the parent left SIGINT alone), so a Ctrl-C at the
    # terminal, which reaches the whole process group, stops the sweep cleanly instead of every worker at once.
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        with warnings.catch_warnings():  # the scheduler's HTTP port moving off a busy 8787 is not the user's business
            warnings.filterwarnings("ignore", "Port .* is already in use", UserWarning)
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


@dataclass
class Outcome:
    """What a sweep did."""

    rows: dict[int, dict]
    """Every flight's row, by index: the ones found on resume and the ones flown now."""
    complete: bool
    """Every planned flight has a row (false: interrupted)."""
    planned: int
    flown_now: int = 0
    flight_s_now: float = 0.0
    """Mission seconds flown by this sweep (not counting resumed rows)."""
    wall_s: float = 0.0
    history: list[dict] = field(default_factory=list)
    """The falsifier's generations (CrossEntropy.history); empty for random and Sobol."""
    lost_tasks: list[int] = field(default_factory=list)
    """Flights whose task the cluster gave up on (its worker died repeatedly): flown again on resume."""


Flyer = Callable[[dict, str, str], dict]


def sample(campaign: LoadedCampaign, index: int, point: np.ndarray) -> tuple[dict, dict]:
    """(row so far, mission data) of flight ``index`` at a unit-cube point; the row says if it is invalid."""
    from gcs.flight import assemble
    from mission import MissionError

    seed = flight_seed(campaign.spec.seed, index)
    drawn = values(campaign, point)
    data = apply(campaign, drawn, seed)
    row = {"flight": index, "seed": seed, **drawn}
    mission, problems = validate_flight(data)
    if mission is not None:
        try:
            assemble.check(mission, f"flight {index}")
        except MissionError as exc:
            problems = [f"{p.key}: {p.message}" for p in exc.problems]
    if problems:
        row.update(status="invalid", problem="; ".join(problems))
    return row, data


class Sweep:
    """One run of ``gcs sweep``: plan the flights, fly the missing ones on a Dask client, write each as it lands.

    ``on_row(row, new)`` is called for every row, found (``new`` false) or flown; ``fly`` is the task (a
    module-level function, so that workers can import it).
    """

    def __init__(self, campaign: LoadedCampaign, store: Store, flights: int, client,
                 on_row: Callable[[dict, bool], None] | None = None, fly: Flyer = fly_flight):
        self.campaign, self.store, self.flights, self.client = campaign, store, flights, client
        self.on_row = on_row or (lambda row, new: None)
        self.fly = fly
        self.token = uuid.uuid4().hex[:8]
        self.data: dict[int, dict] = {}
        """Mission data of the flights planned so far, by index (for the worst flights' files)."""

    def run(self) -> Outcome:
        start = time.perf_counter()
        out = Outcome(self.store.done(), complete=False, planned=self.flights)
        for row in out.rows.values():
            self.on_row(row, False)
        try:
            if self.campaign.spec.sampler.kind == "falsifier":
                self._falsify(out)
            else:
                gen = points_for(self.campaign)
                self._fly_batch(out, {i: gen.point(i) for i in range(self.flights)})
            out.complete = not out.lost_tasks and all(i in out.rows for i in range(self.flights))
        finally:
            out.wall_s = time.perf_counter() - start
        return out

    def _falsify(self, out: Outcome) -> None:
        cem = falsifier_for(self.campaign)
        population = cem.population
        for g in range(math.ceil(self.flights / population)):
            indices = range(g * population, min((g + 1) * population, self.flights))
            points = cem.points()[: len(indices)]
            self._fly_batch(out, dict(zip(indices, points)))
            objective = np.array([_objective(out.rows.get(i)) for i in indices])
            cem.tell(points, objective)
            out.history = cem.history
            if out.lost_tasks:
                break  # the next generation would be fitted without them

    def _fly_batch(self, out: Outcome, points: dict[int, np.ndarray]) -> None:
        """Fly the flights of ``points`` that have no row yet, writing each row as it arrives."""
        from distributed import as_completed

        futures = {}
        for index, point in points.items():
            row, data = sample(self.campaign, index, point)
            self.data[index] = data
            if index in out.rows:
                continue
            if row.get("status") == "invalid":
                self._land(out, row, new=True)
                continue
            spec = self.campaign.spec
            fut = self.client.submit(self.fly, data, spec.avoidance, spec.observer,
                                     key=f"flight-{index:06d}-{self.token}", pure=False)
            futures[fut] = row
        pending = as_completed(list(futures))
        try:
            for fut in pending:
                row = dict(futures[fut])
                try:
                    result = fut.result()
                except FlightInterrupted:
                    raise KeyboardInterrupt from None
                except Exception as exc:  # noqa: BLE001  # a flight's error is a result, recorded with the flight
                    if type(exc).__name__ == "KilledWorker":
                        out.lost_tasks.append(row["flight"])
                        continue
                    row.update(status="error", problem=f"{type(exc).__name__}: {exc}")
                else:
                    row.update(result, status="flown")
                    out.flown_now += 1
                    out.flight_s_now += result["duration_s"] if math.isfinite(result["duration_s"]) else 0.0
                self._land(out, row, new=True)
        finally:
            for fut in futures:
                if not fut.done():
                    fut.cancel()

    def _land(self, out: Outcome, row: dict, new: bool) -> None:
        self.store.write(row)
        out.rows[row["flight"]] = row
        self.on_row(row, new)


def _objective(row: dict | None) -> float:
    """The falsifier's objective of a flight: its barrier value (NaN if it has none: not flown)."""
    if row is None or row.get("status") != "flown" or row.get("barrier_m") is None:
        return math.nan
    return float(row["barrier_m"])
