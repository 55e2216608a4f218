"""Fly a campaign on Dask: an embedded ``distributed.LocalCluster``, or an existing cluster by address.

The campaign code decides which flights to fly and writes what comes back;
the flights themselves (:mod:`gcs.campaign.flight`) know nothing of Dask.
Flights that can share a batch (the same :func:`gcs.flight.batch.batch_key`:
vehicle count, rates, duration, gains, safety and observer settings) fly as
one task of up to ``batch`` flights (:func:`gcs.campaign.flight.fly_flights`),
as one vectorised fleet; the others fly one per task
(:func:`gcs.campaign.flight.fly_flight`).  A batch is the unit in progress:
its rows are written when it lands.  A task whose worker dies is run again by
the scheduler elsewhere; a result is written once, under its flight index.
Each flight's row is the one it has flown alone, whatever the batching, so
the rows depend neither on the batches, nor on the workers, nor on the order
tasks finish in.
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

from .flight import FlightInterrupted, fly_flight, fly_flights
from .results import Store
from .sampling import falsifier_for, flight_seed, points_for, values

CONNECT_TIMEOUT_S = 30.0
BATCHES_PER_WORKER = 4
"""Flights are cut into at least this many batches per worker where they are few: every worker has work, and
rows land as the sweep goes."""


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
    return _sample(campaign, index, point)[:2]


def _sample(campaign: LoadedCampaign, index: int, point: np.ndarray):
    """:func:`sample`, and the validated mission (None for an invalid sample)."""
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
        mission = None
    return row, data, mission


class Sweep:
    """One run of ``gcs sweep``: plan the flights, fly the missing ones on a Dask client, write each as it lands.

    ``on_row(row, new)`` is called for every row, found (``new`` false) or flown; ``fly`` is the task (a
    module-level function, so that workers can import it).
    """

    def __init__(self, campaign: LoadedCampaign, store: Store, flights: int, client,
                 on_row: Callable[[dict, bool], None] | None = None, fly: Flyer = fly_flight,
                 batch: int | None = None):
        from gcs.flight.batch import BATCH_SIZE
        self.campaign, self.store, self.flights, self.client = campaign, store, flights, client
        self.on_row = on_row or (lambda row, new: None)
        self.fly = fly
        self.batch = BATCH_SIZE if batch is None else max(1, int(batch))
        """Most flights per task; 1: one flight per task.  Only with the default ``fly``: another flies alone."""
        self.batches_per_worker = BATCHES_PER_WORKER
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
        """Fly the flights of ``points`` that have no row yet, writing each row as its task lands."""
        from distributed import as_completed

        spec = self.campaign.spec
        todo: list[tuple[dict, dict, object]] = []
        for index, point in points.items():
            row, data, mission = _sample(self.campaign, index, point)
            self.data[index] = data
            if index in out.rows:
                continue
            if row.get("status") == "invalid":
                self._land(out, row, new=True)
                continue
            todo.append((row, data, mission))
        futures = {}
        for group in self._tasks(todo):
            rows = [row for row, _, _ in group]
            first, last = rows[0]["flight"], rows[-1]["flight"]
            if len(group) == 1:
                fut = self.client.submit(self.fly, group[0][1], spec.avoidance, spec.observer,
                                         key=f"flight-{first:06d}-{self.token}", pure=False)
            else:
                fut = self.client.submit(fly_flights, [data for _, data, _ in group], spec.avoidance, spec.observer,
                                         key=f"flights-{first:06d}-{last:06d}-{self.token}", pure=False)
            futures[fut] = rows
        pending = as_completed(list(futures))
        try:
            for fut in pending:
                rows = [dict(r) for r in futures[fut]]
                try:
                    result = fut.result()
                except FlightInterrupted:
                    raise KeyboardInterrupt from None
                except Exception as exc:  # noqa: BLE001  # a flight's error is a result, recorded with the flight
                    if type(exc).__name__ == "KilledWorker":
                        out.lost_tasks += [r["flight"] for r in rows]
                        continue
                    results = [{"status": "error", "problem": f"{type(exc).__name__}: {exc}"}] * len(rows)
                else:
                    results = result if len(rows) > 1 else [result]
                for row, res in zip(rows, results):
                    if res.get("status") == "error":
                        row.update(res)
                    else:
                        row.update(res, status="flown")
                        out.flown_now += 1
                        out.flight_s_now += res["duration_s"] if math.isfinite(res["duration_s"]) else 0.0
                    self._land(out, row, new=True)
        finally:
            for fut in futures:
                if not fut.done():
                    fut.cancel()

    def _tasks(self, todo: list[tuple[dict, dict, object]]) -> list[list[tuple[dict, dict, object]]]:
        """The flights to fly, cut into tasks: flights of one batch key together, in flight order, at most
        ``batch`` per task and at least BATCHES_PER_WORKER tasks per worker where they are few; the rest alone."""
        from gcs.flight import assemble
        from gcs.flight.batch import batch_key

        if self.fly is not fly_flight or self.batch == 1:
            return [[item] for item in todo]
        config = assemble.Configuration(self.campaign.spec.avoidance, self.campaign.spec.observer)
        groups: dict[str | None, list] = {}
        alone = []
        for item in todo:
            key = batch_key(item[2], config)
            (alone.append([item]) if key is None else groups.setdefault(key, []).append(item))
        try:
            workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        except Exception:  # noqa: BLE001  # an unusual client: size as for one worker
            workers = 1
        tasks = []
        for items in groups.values():
            size = max(1, min(self.batch, math.ceil(len(items) / (self.batches_per_worker * workers))))
            tasks += [items[k:k + size] for k in range(0, len(items), size)]
        return sorted(tasks + alone, key=lambda t: t[0][0]["flight"])

    def _land(self, out: Outcome, row: dict, new: bool) -> None:
        self.store.write(row)
        out.rows[row["flight"]] = row
        self.on_row(row, new)


def _objective(row: dict | None) -> float:
    """The falsifier's objective of a flight: its barrier value (NaN if it has none: not flown)."""
    if row is None or row.get("status") != "flown" or row.get("barrier_m") is None:
        return math.nan
    return float(row["barrier_m"])
