"""Metrics of a flight, as written to ``metrics.json``; :data:`DEFINITIONS` says what each key means."""

from __future__ import annotations

import numpy as np

from ..flight.runner import GUARD_STATUS, QP_STATUS, Record, nearest_neighbour_distance, surface_distances

DEFINITIONS = {
    "min_barrier_m": "summary: the smallest barrier value the flight reached, as a signed distance to the nearest "
                     "barrier surface (an obstacle's radius plus safety.margin_m, or safety.min_separation_m plus "
                     "the margin between two followers), m; negative means a barrier was crossed.  Measured on the "
                     "plant's true positions at every integration substep in lockstep (barrier_measured_on: "
                     "'plant substeps'), and on the control samples over a real link ('control samples'); "
                     "min_barrier_at gives its time and the pair",
    "margin_used_m": "summary: how far inside the safety margin any vehicle went, max(0, -min_barrier_m), m",
    "samples_below_stall": "summary: samples at which a follower flew below its stall speed, over all followers",
    "saturated_steps": "summary: control steps on which the projection onto the flyable inputs changed some "
                       "vehicle's command; with the robust filter, whose answer is flyable as it is, only steps it "
                       "could not solve",
    "departure_steps": "summary: control steps on which the input some vehicle applied within the period strayed "
                       "from what the robust filter took it to be by more than the stated model error covers (g "
                       "times the distance > min(observer.ido.model_error_mps2) + 1e-3 m/s^2): a lagging autopilot "
                       "ramps the applied input from the attitude it has to the one commanded, and its rate limits "
                       "can keep it short; the filter takes its command as applied over the window, or with "
                       "safety.robust.autopilot_lag that ramp within lag_tolerance_g, so on these steps the guarantee "
                       "is not underpinned (docs/robust-filter.md); departure_max_g: the largest such distance, g",
    "relaxed_steps": "summary: steps on which the robust filter's QP was infeasible and was solved with slack "
                     "(relaxed) or fell back to the nearest flyable input (fallback); relaxed_by_cause counts them by "
                     "the kind of row that gave (obstacle, pair, untrusted, speed, solver); widened_steps: steps that "
                     "needed the input box opened beyond its first size (still a guarantee)",
    "disturbance_bound": "summary: what the robust filter took the disturbance to be: the IDO's guaranteed "
                         "interval, or, without an IDO feeding (43), the mission's stated bound "
                         "(safety.robust.disturbance_bound_mps2 and disturbance_rate_bound_mps3); null without a "
                         "robust filter",
    "lost_samples": "samples at which the link had lost the vehicle (no heartbeat for 3 s); they are left out of "
                    "ido_coverage, which the IDO does not claim while it has no state of the vehicle",
    "safety_events": "per run: steps on which the CBF-QP was infeasible and solved with slack (relaxed: the "
                     "least-violating velocity, vehicle pairs giving before obstacles) or fell back to the previous "
                     "safe velocity (fallback: solver failure or a non-finite state), and the first time of each; "
                     "each such step is also a line in events",
    "ido_coverage": "fraction of samples, from t = 0, with lower <= d <= upper, per axis, over the samples at which "
                    "the vehicle was not lost; null where the "
                    "vehicles send no true disturbance (DEBUG_VECT DIST), as real aircraft do not",
    "disturbance_rmse": "RMS of (the estimate that fed (43)) - (true d), per axis; with no observer the "
                        "estimate is zero, so this is the RMS of d itself",
    "estimator_rmse": "the same for the IDO midpoint and for the ESO, both run on every flight",
    "tracking_mae": "mean |slot error| per axis over the avoidance window (Table 3); slot error = l_i - (l_d + kappa_i)",
    "tracking_rmse": "RMS slot error per axis over the avoidance window (Table 4)",
    "avoidance_window_s": "first to last sample at which any follower's slot lies within metrics.avoidance_range_m "
                          "of an obstacle's barrier surface (radius + margin), unless the mission states it; it "
                          "depends only on the reference, so every method is measured over the same window",
    "slot_warnings": "what `gcs check` warns about the mission (gcs.flight.assemble.slot_warnings): each stretch of the "
                     "run during which a follower's slot, the leader's reference plus its offset, lies inside an "
                     "obstacle's barrier (radius + safety.margin_m), at the end of the run or on the way, and each "
                     "pair of offsets closer than the pair barrier (safety.min_separation_m + safety.margin_m); the "
                     "safety filter holds the vehicle outside, so the slot could not be reached there",
    "min_clearance_m": "smallest distance from the vehicle to each obstacle's surface",
    "min_separation_m": "smallest distance to any other follower",
    "collisions": "samples inside an obstacle (distance below its radius) plus samples closer than "
                  "safety.min_separation_m to another follower",
    "formation_converged_s": "first time at which the slot error is within metrics.convergence_tolerance_m and "
                             "stays so for metrics.convergence_hold_s",
    "formation_reconverged_s": "the same, counted from the end of the avoidance window: when the formation has "
                               "closed up again after the obstacles (null without a window, or if it never does); "
                               "per run, the latest follower's",
    "final_slot_error_m": "norm of the slot error at the last sample",
    "input_envelope": "what the scheme demanded: largest |bank|, load-factor range, thrust range (N and u_x), "
                      "smallest speed, samples below stall speed and samples saturated",
    "qp": "per follower: samples on which a CBF row touching it was active, and the most such rows at once; "
          "per run: one whole-fleet QP per step, its solves, rows, active rows, steps that needed slack "
          "(infeasible_steps) or fell back to the previous safe velocity, and OSQP solve-time percentiles",
    "link": "per run: lockstep (in-memory pipes, the plant steps one period per tick) or real time; the "
            "connections; MAVLink packets logged up to the end of the flight (the HOLD on the way out comes "
            "after); in real time, the delay from a vehicle's sample to the set-point answering it leaving the "
            "ground station (the IDO is told it), the vehicles' samples the loop skipped, and the vehicles lost; "
            "whether every connection was MAVLink 2 signed (signed), and the packets the ground station refused, "
            "by reason (rejected_packets: unsigned, bad_signature, replay, bad_crc, malformed, non_finite; "
            "unknown_message counts packets of unknown ids, passed on unchecked and never acted on); "
            "positions ignored as late, duplicated or reordered (states_ignored); in real time, the tick "
            "latency (from the last message of the samples a tick uses to its last set-point leaving, ms) and "
            "the fraction of the vehicles' samples answered before the next was due (ticks_on_time); under "
            "injected link faults (faults), their seed, spec and every packet's fate by direction; with --ui, the "
            "page's part (ui): the pace factor (null: unpaced), the snapshots published, and the loop's own work "
            "per tick (read, compute, send, advance and the page's snapshot; not the pacing wait) with a page "
            "connected and without (tick_work_ms: page_open and page_closed, each its ticks and the p50, p99 and "
            "max, ms), the numbers gcs prints at the end of the flight",
    # The file's own layout and the keys of summary that aggregate the followers' (one block, kept together).
    "mission": "the mission's name",
    "generated_by": "the formation-gcs version that wrote the file",
    "complete": "false when the flight was interrupted (per run, and for the file: every run complete)",
    "definitions": "this table: what each key means",
    "safety": "the mission's safety.margin_m and safety.min_separation_m, which the barriers and collisions count "
              "from",
    "trapped_vehicle": "where the mission names one (metrics.trapped_vehicle): its id, name and final_slot_error_m "
                       "in each run",
    "runs": "one entry per configuration flown (robust_ido, cbf_ido, ...), by name",
    "avoidance": "per run: the safety filter flown (robust, cbf or apf)",
    "observer": "per run: the disturbance observer whose estimate fed (43) (ido, eso or none)",
    "samples": "per run: control samples recorded",
    "duration_s": "per run: mission time from the first sample to the last",
    "summary": "per run: the fleet's headline numbers, each defined under its own key",
    "events": "per run: [time_s, text] of each notable step: the controller's (lost vehicles, topology changes, "
              "re-pinning, trust), stall-speed crossings, relaxed or fallback steps of the filters, and where the "
              "flight stopped",
    "followers": "per run: each follower's metrics, by name",
    "ido_coverage_min": "summary: the smallest ido_coverage over the followers and axes; null where the vehicles "
                        "send no true disturbance",
    "final_slot_error_max_m": "summary: the largest final_slot_error_m over the followers",
    "min_barrier_at": "summary: the time_s and the pair (vehicle-obstacle or vehicle-vehicle) of min_barrier_m",
    "barrier_measured_on": "summary: what min_barrier_m was measured on: 'plant substeps' (lockstep) or 'control "
                           "samples' (a real link)",
    "departure_max_g": "summary: the largest distance between applied and commanded input (departure_steps), g",
    "relaxed_by_cause": "summary: relaxed_steps counted by the kind of row that gave (obstacle, pair, untrusted, "
                        "speed, solver)",
    "widened_steps": "summary: steps on which the robust filter opened its input box beyond its first size and "
                     "solved there (still a guarantee)",
}


def _r(x, digits: int = 6):
    """Round floats (and lists of them) for JSON; NaN becomes None."""
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_r(v, digits) for v in np.asarray(x).tolist()]
    if x is None or not np.isfinite(x):
        return None
    return round(float(x), digits)


def avoidance_window(rec: Record) -> tuple[float, float] | None:
    """The Tables 3/4 window, see the module docstring."""
    m = rec.mission
    if m.metrics.avoidance_window_s is not None:
        return tuple(m.metrics.avoidance_window_s)
    if not m.obstacles:
        return None
    centers = np.array([o.center_m for o in m.obstacles])
    barrier = np.array([o.radius_m for o in m.obstacles]) + m.safety.margin_m
    gap, _ = surface_distances(rec.slot, centers, barrier)  # (K, N): the nearest barrier of each slot
    near = np.flatnonzero((gap <= m.metrics.avoidance_range_m).any(axis=1))
    if len(near) == 0:
        return None
    return float(rec.time[near[0]]), float(rec.time[near[-1]])


def converged_time(time: np.ndarray, error: np.ndarray, tolerance: float, hold: float) -> float | None:
    """First t at which ``error`` is within ``tolerance`` and stays so for ``hold`` s (or to the end)."""
    ok = error <= tolerance
    bad = np.flatnonzero(~ok)
    pos = np.searchsorted(bad, np.arange(len(ok)))
    next_bad = np.full(len(ok), np.inf)
    has = pos < len(bad)
    next_bad[has] = time[bad[pos[has]]]
    idx = np.flatnonzero(ok & (next_bad - time >= hold))
    return float(time[idx[0]]) if len(idx) else None


def _latest(times) -> float | None:
    """The latest of the followers' times; None if any follower never gets there."""
    times = list(times)
    return None if not times or None in times else max(times)


def _percentiles_ms(x: np.ndarray) -> dict:
    if len(x) == 0:
        return {"p50": None, "p90": None, "p99": None, "max": None}
    p = np.percentile(x * 1e3, [50, 90, 99, 100])
    return {"p50": _r(p[0], 4), "p90": _r(p[1], 4), "p99": _r(p[2], 4), "max": _r(p[3], 4)}


def samples_skipped(rec: Record) -> int:
    """Control periods between consecutive samples of the record beyond the first: the samples a real-time loop
    skipped (0 in lockstep)."""
    period = 1.0 / rec.mission.run.control_rate_hz
    return int(np.sum(np.maximum(np.round(np.diff(rec.time) / period) - 1, 0))) if len(rec.time) > 1 else 0


def _link(rec) -> dict | None:
    """The transport's account, with the samples a real-time loop skipped."""
    if rec.link is None:
        return None
    return {**rec.link, "samples_skipped": samples_skipped(rec)}


def _safety_events(rec: Record) -> dict | None:
    """Steps on which the CBF-QP needed slack or fell back, and when (None with APF)."""
    if (rec.qp_status == QP_STATUS["apf"]).all():
        return None
    out = {}
    for status in ("relaxed", "fallback"):
        hit = rec.qp_status == QP_STATUS[status]
        out[f"{status}_steps"] = int(hit.sum())
        out[f"{status}_first_s"] = _r(rec.time[hit][0]) if hit.any() else None
    return out


DEPARTURE_TOLERANCE_MPS2 = 1e-3
"""Departures of the applied input below the stated model error plus this (float32 rounding on the wire) are
covered."""


def _departure(rec: Record) -> dict:
    """departure_steps and departure_max_g (DEFINITIONS)."""
    if rec.departure is None or not len(rec.departure):
        return {"departure_steps": 0, "departure_max_g": 0.0}
    covered = min(rec.mission.observer.ido.model_error_mps2) + DEPARTURE_TOLERANCE_MPS2
    over = rec.departure * rec.mission.gravity_mps2 > covered
    return {"departure_steps": int(over.any(axis=1).sum()), "departure_max_g": _r(float(rec.departure.max()))}


def barrier_minimum(rec: Record) -> dict:
    """The smallest signed distance to any barrier surface over the flight, where and when (``min_barrier_m``)."""
    m = rec.mission
    exact = rec.substep_position is not None and len(rec.substep_position)
    points, times = (rec.substep_position, rec.substep_time) if exact else (rec.position, rec.time)
    best = {"min_barrier_m": None, "min_barrier_at": None,
            "barrier_measured_on": "plant substeps" if exact else "control samples"}
    value = np.inf
    if m.obstacles:
        centers = np.array([o.center_m for o in m.obstacles]).reshape(-1, 3)
        radii = np.array([o.radius_m for o in m.obstacles]) + m.safety.margin_m
        nearest, closest = surface_distances(points, centers, radii)
        k, i = np.unravel_index(np.argmin(nearest), nearest.shape)
        if nearest[k, i] < value:
            value = float(nearest[k, i])
            j = int(np.argmin(closest[i]))
            name = m.obstacles[j].name or f"obstacle{j}"
            best["min_barrier_at"] = {"time_s": _r(times[k]), "pair": f"{rec.names[i]}-{name}"}
    if len(m.vehicles) > 1:
        gap = nearest_neighbour_distance(points) - (m.safety.min_separation_m + m.safety.margin_m)
        k, i = np.unravel_index(np.argmin(gap), gap.shape)
        if gap[k, i] < value:
            value = float(gap[k, i])
            d = np.linalg.norm(points[k] - points[k, i], axis=1)
            d[i] = np.inf
            best["min_barrier_at"] = {"time_s": _r(times[k]), "pair": f"{rec.names[i]}-{rec.names[int(np.argmin(d))]}"}
    if np.isfinite(value):
        best["min_barrier_m"] = _r(value)
    return best


def _guard(rec: Record) -> dict:
    """What the robust filter did: relaxed, fallback and widened steps, by cause."""
    status = rec.guard_status if rec.guard_status is not None else np.zeros(len(rec.time), int)
    causes: dict[str, int] = {}
    for _, rows in rec.guard_causes:
        kinds = {row.split(" ")[0] for row in rows} or {"solver"}
        for kind in kinds:
            causes[kind] = causes.get(kind, 0) + 1
    return {
        "relaxed_steps": int(np.isin(status, [GUARD_STATUS["relaxed"], GUARD_STATUS["fallback"]]).sum()),
        "relaxed_by_cause": causes,
        "widened_steps": int((status == GUARD_STATUS["widened"]).sum()),
    }


def disturbance_bound(rec: Record) -> str | None:
    """What the robust filter took the disturbance to be (``disturbance_bound``)."""
    if rec.config.avoidance != "robust":
        return None
    if rec.config.observer == "ido":
        return "the IDO's guaranteed interval"
    r = rec.mission.safety.robust
    return (f"stated: |d| <= {list(r.disturbance_bound_mps2)} m/s^2 per axis, |d'| <= "
            f"{r.disturbance_rate_bound_mps3:g} m/s^3 (safety.robust)")


def run_metrics(rec: Record) -> dict:
    """Per-follower and fleet metrics of one flight."""
    m = rec.mission
    window = avoidance_window(rec)
    in_window = (rec.time >= window[0]) & (rec.time <= window[1]) if window else np.ones(len(rec.time), bool)
    nearest, closest = rec.obstacle_clearance, rec.min_clearance  # (K, N), (N, M)
    min_sep = rec.separation  # (K, N)
    d = rec.disturbance
    known = np.isfinite(d)  # a real vehicle sends no truth: coverage and errors are then None
    known = known & ~rec.lost[:, :, None]  # no IDO claim while the link has lost the vehicle
    hits = (rec.ido_lower <= d) & (d <= rec.ido_upper) & known
    coverage = np.where(known.any(axis=0), hits.sum(axis=0) / np.maximum(known.sum(axis=0), 1), np.nan)  # (N, 3)
    slot_err = rec.slot_error
    err_norm = np.linalg.norm(slot_err, axis=2)
    weight = rec.mass * m.gravity_mps2
    n_factor = rec.load_factor
    stall = np.array([m.limits_si(v)["stall_speed_mps"] for v in m.vehicles])
    tolerance, hold = m.metrics.convergence_tolerance_m, m.metrics.convergence_hold_s
    after = rec.time >= window[1] if window else np.zeros(len(rec.time), bool)
    followers = {}
    for i, v in enumerate(m.vehicles):
        e = slot_err[in_window, i]
        inside = nearest[:, i] < 0
        too_close = min_sep[:, i] < m.safety.min_separation_m
        followers[v.label] = {
            "ido_coverage": _r(coverage[i]),
            "lost_samples": int(rec.lost[:, i].sum()),
            "disturbance_rmse": _r(np.sqrt(((rec.estimate[:, i] - d[:, i]) ** 2).mean(axis=0))),
            "estimator_rmse": {
                "ido": _r(np.sqrt(((0.5 * (rec.ido_lower[:, i] + rec.ido_upper[:, i]) - d[:, i]) ** 2).mean(axis=0))),
                "eso": _r(np.sqrt(((rec.eso[:, i] - d[:, i]) ** 2).mean(axis=0))),
            },
            "tracking_mae": _r(np.abs(e).mean(axis=0)),
            "tracking_rmse": _r(np.sqrt((e**2).mean(axis=0))),
            "avoidance_window_s": _r(window) if window else None,
            "min_clearance_m": {o.name or f"obstacle{j}": _r(closest[i, j]) for j, o in enumerate(m.obstacles)},
            "min_separation_m": _r(min_sep[:, i].min()),
            "collisions": int((inside | too_close).sum()),
            "formation_converged_s": _r(converged_time(rec.time, err_norm[:, i], m.metrics.convergence_tolerance_m,
                                                       m.metrics.convergence_hold_s)),
            "formation_reconverged_s": _r(converged_time(rec.time[after], err_norm[after, i], tolerance, hold))
                                       if after.any() else None,
            "final_slot_error_m": _r(err_norm[-1, i]),
            "input_envelope": {
                "max_bank_deg": _r(np.degrees(np.abs(rec.bank[:, i]).max()), 3),
                "max_load_factor": _r(n_factor[:, i].max(), 4),
                "min_load_factor": _r(n_factor[:, i].min(), 4),
                "thrust_min_n": _r(rec.thrust[:, i].min(), 4),
                "thrust_max_n": _r(rec.thrust[:, i].max(), 4),
                "u_x_min": _r(rec.thrust[:, i].min() / weight[i], 4),
                "u_x_max": _r(rec.thrust[:, i].max() / weight[i], 4),
                "min_speed_mps": _r(rec.speed[:, i].min(), 4),
                "samples_below_stall": int((rec.speed[:, i] < stall[i]).sum()),
                "samples_saturated": int(rec.saturated[:, i].sum()),
            },
            "qp": {
                "active_samples": int((rec.qp_active[:, i] > 0).sum()),
                "active_constraints_max": int(rec.qp_active[:, i].max(initial=0)),
            },
        }
    solved = rec.qp_status != QP_STATUS["apf"]
    qp = {
        "solves": int((rec.qp_status[solved] != QP_STATUS["inactive"]).sum()),
        "rows_mean": _r(rec.qp_rows[solved].mean(), 3),
        "rows_max": int(rec.qp_rows.max(initial=0)),
        "active_constraints_mean": _r(rec.qp_active.sum(axis=1)[solved].mean(), 3),
        "active_constraints_max": int(rec.qp_active.sum(axis=1).max(initial=0)),
        "infeasible_steps": int(np.isin(rec.qp_status, [QP_STATUS["relaxed"], QP_STATUS["fallback"]]).sum()),
        "fallback_steps": int((rec.qp_status == QP_STATUS["fallback"]).sum()),
        "solve_time_ms": _percentiles_ms(rec.qp_time[solved & (rec.qp_status != QP_STATUS["inactive"])]),
    } if solved.any() else None
    summary = {
        "collisions": int(sum(f["collisions"] for f in followers.values())),
        "min_clearance_m": _r(nearest.min()) if m.obstacles else None,
        "min_separation_m": _r(min_sep.min()),
        "ido_coverage_min": _r(coverage.min()) if np.isfinite(coverage).all() else None,
        "formation_converged_s": _latest(f["formation_converged_s"] for f in followers.values()),
        "formation_reconverged_s": _latest(f["formation_reconverged_s"] for f in followers.values()),
        "final_slot_error_max_m": _r(err_norm[-1].max()),
        **barrier_minimum(rec),
        "samples_below_stall": int(sum(f["input_envelope"]["samples_below_stall"] for f in followers.values())),
        "saturated_steps": int(rec.saturation_acted.any(axis=1).sum()) if rec.saturation_acted is not None else 0,
        **_departure(rec),
        **_guard(rec),
        "disturbance_bound": disturbance_bound(rec),
    }
    summary["margin_used_m"] = (_r(max(0.0, -summary["min_barrier_m"]))
                                if summary["min_barrier_m"] is not None else None)
    return {
        "avoidance": rec.config.avoidance,
        "observer": rec.config.observer,
        "complete": rec.complete,
        "samples": int(len(rec.time)),
        "duration_s": _r(rec.time[-1] - rec.time[0]),
        "avoidance_window_s": _r(window) if window else None,
        "summary": summary,
        "qp": qp,
        "link": _link(rec),
        "safety_events": _safety_events(rec),
        "events": rec.events,
        "followers": followers,
    }
