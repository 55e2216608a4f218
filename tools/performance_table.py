"""Write the measured tables of docs/performance.md from a ``gcs bench --json`` document.

    gcs bench --json > docs/bench.json
    python -m tools.performance_table                       # docs/bench.json -> docs/performance.md
    python -m tools.performance_table BENCH.json --page P   # another document or page
    gcs bench --only compare,emulator --json > parts.json
    python -m tools.performance_table --merge parts.json    # those parts into docs/bench.json, then the page

The tables replace what stands between the page's ``<!-- bench:begin -->`` and ``<!-- bench:end -->``
lines: the machine, one row per target (the command, the median and spread, the baseline and the ratio
against it, met or not; "not measured" where the document lacks the part), and the control-step,
robust-filter, lockstep, wire, real-time, ``gcs compare`` and emulator tables.  ``--merge`` replaces the
document's parts by those of another ``gcs bench --json`` document, whose machine and load the page then
names beside them.  ``tests/test_docs_reference.py`` fails when the page differs from what this writes
from docs/bench.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "docs" / "bench.json"
PAGE = ROOT / "docs" / "performance.md"
BEGIN, END = "<!-- bench:begin -->", "<!-- bench:end -->"
COMMAND = "python -m tools.performance_table"

CONTROL_MS_AT_100 = 1.0
"""The control step at N = 100, M = 20, ms."""
NAIVE_RATIO = 10.0
"""The control step against the naive safety filter, at every N and M."""
CONTROL_MS_AT_1000 = 15.0
"""The control step at N = 1000, ms."""
PER_VEHICLE_GROWTH = 2.0
"""Largest growth of the per-vehicle cost from N = 10 to N = 1000."""
LOCKSTEP_FACTOR = 30.0
"""Real-time factor of the paper mission in lockstep over MAVLink."""
ON_TIME = 0.99
"""Real time: the fraction of ticks whose set-points leave before the next sample is due."""
TICK_P99_MS = 5.0
"""Real time: p99 of the tick latency, ms."""
UDP_VEHICLES = 50
UDP_RATE_HZ = 50.0
"""The real-time part's default fleet and rate (``gcs bench --udp-vehicles``, the fleet's control rate)."""


def _met(ok: bool) -> str:
    return "met" if ok else "**not met**"


NOT_MEASURED = "not measured"


def _row(target: str, command: str, measured: str, baseline: str, verdict: str) -> str:
    return f"| {target} | {command} | {measured} | {baseline} | {verdict} |"


def _not_measured(target: str, command: str, why: str = NOT_MEASURED) -> str:
    return _row(target, command, why, "", NOT_MEASURED)


def _ms(x: float) -> str:
    return f"{x:.3f}" if x < 10 else f"{x:.1f}" if x < 1000 else f"{x:,.0f}".replace(",", " ")


def _ratio(x: float) -> str:
    return f"{x:.1f}x" if x < 100 else f"{x:,.0f}x".replace(",", " ")


def _rows_at(rows: list[dict], n: int | None = None, m: int | None = None) -> list[dict]:
    return [r for r in rows if (n is None or r["vehicles"] == n) and (m is None or r["obstacles"] == m)]


def _control_targets(rows: list[dict]) -> list[str]:
    """The four targets of the control step; each row says "not measured" where the grid lacks its (N, M)."""
    out = []
    cmd = "`gcs bench --only control`"
    target = f"control step <= {CONTROL_MS_AT_100:g} ms at N = 100, M = 20"
    at_100 = _rows_at(rows, 100, 20)
    for r in at_100:
        out.append(_row(target, cmd, f"{_ms(r['ours_median_ms'])} ms (p10..p90 {r['ours_p10_ms']:.2f}.."
                                     f"{r['ours_p90_ms']:.2f})",
                        f"naive {_ms(r['naive_median_ms'])} ms: {_ratio(r['naive_over_ours'])}",
                        _met(r["ours_median_ms"] <= CONTROL_MS_AT_100)))
    if not at_100:
        out.append(_not_measured(target, cmd, "not measured: N = 100, M = 20 not in the grid" if rows else NOT_MEASURED))
    target = f">= {NAIVE_RATIO:g}x the naive baseline"
    if rows:
        low = sorted({r["vehicles"] for r in rows if r["naive_over_ours"] < NAIVE_RATIO})
        ratios = ", ".join(f"N = {n}: {_ratio(min(r['naive_over_ours'] for r in _rows_at(rows, n)))}"
                           + (f"..{_ratio(max(r['naive_over_ours'] for r in _rows_at(rows, n)))}"
                              if len(_rows_at(rows, n)) > 1 else "")
                           for n in sorted({r["vehicles"] for r in rows}))
        verdict = "met" if not low else f"**not met** at N = {', '.join(map(str, low))}"
        out.append(_row(target, cmd, ratios, "a fresh OSQP problem per vehicle per step, every obstacle and vehicle "
                                             "a row", verdict))
    else:
        out.append(_not_measured(target, cmd))
    target = f"<= {CONTROL_MS_AT_1000:g} ms at N = 1000"
    big = _rows_at(rows, 1000)
    if big:
        times = " / ".join(_ms(r["ours_median_ms"]) for r in big)
        ms = " / ".join(str(r["obstacles"]) for r in big)
        out.append(_row(target, cmd, f"{times} ms (M = {ms})",
                        f"naive {' / '.join(_ratio(r['naive_over_ours']) for r in big)}",
                        _met(all(r["ours_median_ms"] <= CONTROL_MS_AT_1000 for r in big))))
    else:
        out.append(_not_measured(target, cmd, "not measured: N = 1000 not in the grid" if rows else NOT_MEASURED))
    target = f"per-vehicle cost grows <= {PER_VEHICLE_GROWTH:g}x from N = 10 to 1000"
    growth = []
    for m in sorted({r["obstacles"] for r in rows}):
        small, large = _rows_at(rows, 10, m), _rows_at(rows, 1000, m)
        if small and large:
            growth.append((m, small[0]["ours_per_vehicle_us"], large[0]["ours_per_vehicle_us"]))
    if growth:
        text = ", ".join(f"{a:.1f} -> {b:.1f} us (M = {m})" for m, a, b in growth)
        out.append(_row(target, cmd, text, "", _met(all(b <= PER_VEHICLE_GROWTH * a for _, a, b in growth))))
    else:
        out.append(_not_measured(target, cmd, "not measured: N = 10 and 1000 not both in the grid" if rows
                                 else NOT_MEASURED))
    return out


def _robust_targets(doc: dict) -> list[str]:
    from gcs.bench import robust_step

    rows = {(r["vehicles"], r["obstacles"]): r for r in doc.get("robust_filter", [])}
    cmd = "`gcs bench --only control`"
    ratio_target = f"robust filter <= {robust_step.TARGET_RATIO:g}x the velocity filter at N = 100, M = 20"
    out, checked = [], doc.get("robust_targets", [])
    for t in sorted(checked, key=lambda t: (t["vehicles"], t["obstacles"])):
        r = rows[(t["vehicles"], t["obstacles"])]
        spread = f"(p10..p90 {r['robust_filter_p10_ms']:.2f}..{r['robust_filter_p90_ms']:.2f})"
        if t["what"] == "robust_over_velocity_filter":
            out.append(_row(ratio_target, cmd, f"{r['robust_filter_median_ms']:.2f} ms {spread}",
                            f"velocity filter {r['velocity_filter_median_ms']:.2f} ms: {t['measured']:.2f}x",
                            _met(t["met"])))
        else:
            out.append(_row(f"robust filter <= {robust_step.TARGET_MS_AT_1000:g} ms at N = 1000, M = {t['obstacles']}",
                            cmd, f"{t['measured']:.2f} ms {spread}",
                            f"velocity filter {r['velocity_filter_median_ms']:.2f} ms: "
                            f"{r['robust_over_velocity_filter']:.2f}x", _met(t["met"])))
    why = "not measured: not in the grid" if rows else NOT_MEASURED
    if not any(t["what"] == "robust_over_velocity_filter" for t in checked):
        out.insert(0, _not_measured(ratio_target, cmd, why))
    if not any(t["what"] == "robust_filter_median_ms" for t in checked):
        out.append(_not_measured(f"robust filter <= {robust_step.TARGET_MS_AT_1000:g} ms at N = 1000", cmd, why))
    return out


def _lockstep_target(doc: dict) -> list[str]:
    paper = (doc.get("lockstep") or {}).get("paper")
    target = f"lockstep paper mission >= {LOCKSTEP_FACTOR:g}x real time over MAVLink"
    cmd = "`gcs bench --only lockstep`"
    if not paper:
        return [_not_measured(target, cmd)]
    return [_row(target, cmd, f"{paper['mavlink_realtime_factor']:.1f}x ({paper['mavlink_median_s']:.3f} s for "
                              f"{paper['flown_s']:g} s, median of {paper['repeats']})",
                 f"without the wire {paper['direct_realtime_factor']:.1f}x ({paper['direct_median_s']:.3f} s)",
                 _met(paper["mavlink_realtime_factor"] >= LOCKSTEP_FACTOR))]


def _realtime_targets(doc: dict) -> list[str]:
    d = doc.get("realtime")
    cmd = "`gcs bench --only realtime`"
    vehicles, rate = (d["vehicles"], d["rate_hz"]) if d else (UDP_VEHICLES, UDP_RATE_HZ)
    on_time = f"real time, {vehicles} vehicles at {rate:g} Hz: >= {ON_TIME:.0%} of ticks on time"
    p99 = f"real time: p99 tick latency <= {TICK_P99_MS:g} ms"
    empty = (d or {}).get("empty_loop") or {}
    lat = (d or {}).get("tick_latency_ms") or {}
    late = empty.get("late_ms") or {}
    rows = [_row(on_time, cmd, f"{d['on_time_fraction']:.1%} ({d['ticks']} ticks, {d['samples_skipped']} samples "
                               f"skipped)", f"the empty loop beside it: {empty['on_time_fraction']:.1%}",
                 _met(d["on_time_fraction"] >= ON_TIME))
            if d and empty else _not_measured(on_time, cmd)]
    rows.append(_row(p99, cmd, f"p50 {lat['p50']:.2f}, p99 {lat['p99']:.2f}, max {lat['max']:.1f} ms",
                     f"the empty loop's wake lateness: p99 {late.get('p99', float('nan')):.1f} ms",
                     _met(lat["p99"] <= TICK_P99_MS))
                if lat else _not_measured(p99, cmd))
    return rows


def _campaign_target(doc: dict) -> list[str]:
    from gcs.bench import campaign

    c = doc.get("campaign")
    cmd = "`gcs bench --only campaign` (one core)"
    if not c:
        return [_not_measured(f"campaign: >= {campaign.TARGET:g} flight-s per wall-s ({campaign.CAMPAIGN.name}, "
                              "two cores)", cmd)]
    lo, hi = c["batch_spread"]
    target = c["target_flight_s_per_wall_s_two_cores"]
    return [_row(f"campaign: >= {target:g} flight-s per wall-s ({c['campaign']}, two cores)", cmd,
                 f"a batch of {c['batch_flights']} flights on one core: {c['batch_flight_s_per_wall_s']:.1f} "
                 f"({lo:.1f}..{hi:.1f}, {c['repeats']} repeats); two cores at most "
                 f"{c['two_cores_flight_s_per_wall_s_at_most']:.0f}",
                 f"{c['alone_flights']} flights alone through `gcs run`'s path: {c['alone_flight_s_per_wall_s']:.2f}: "
                 f"{c['batch_over_alone']:.1f}x", "the two-core sweep: [Campaigns](campaigns.md)")]


def _compare_target(doc: dict) -> list[str]:
    from gcs.bench import compare

    d = doc.get("compare")
    cmd = "`gcs bench --only compare`"
    target = f"`gcs compare mission/paper.yaml` (its runs, figures, report) <= {compare.TARGET_S:g} s"
    if not d:
        return [_not_measured(target, cmd)]
    shortened = f", the mission cut to {d['flown_s']:g} s" if d["shortened"] else ""
    return [_row(target, cmd, f"{d['median_s']:.2f} s ({d['min_s']:.2f}..{d['max_s']:.2f}, {d['repeats']} repeat"
                              f"{'s' if d['repeats'] != 1 else ''}{shortened})",
                 f"`gcs check` on the same file {d['check_median_s']:.2f} s: {d['compare_over_check']:.1f}x",
                 "not judged: a shortened mission" if d["shortened"] else _met(d["median_s"] <= d["target_s"]))]


def _emulator_target(doc: dict) -> list[str]:
    from gcs.bench import emulator

    rows = doc.get("emulator") or []
    cmd = "`gcs bench --only emulator`"
    n = emulator.TARGET_VEHICLES
    target = f"emulator: {n} vehicles at 1 kHz faster than real time"
    at = [r for r in rows if r["vehicles"] == n]
    if not at:
        sizes = ", ".join(str(r["vehicles"]) for r in rows)
        return [_not_measured(target, cmd, f"not measured at N = {n} (N = {sizes} only)" if rows else NOT_MEASURED)]
    r = at[0]
    return [_row(target, cmd, f"{r['emulator_median_us']:.0f} us per {r['step_us']:.0f} us step "
                              f"({r['emulator_min_us']:.0f}..{r['emulator_max_us']:.0f}, {r['repeats']} blocks)",
                 f"dynamics alone {r['dynamics_median_us']:.0f} us: {r['emulator_over_dynamics']:.1f}x",
                 _met(r["emulator_median_us"] < r["step_us"]))]


def _on(m: dict) -> str:
    load = m.get("load_average_1min")
    return (f"{m['cpus']} CPUs of `{m['cpu']}`, Python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, "
            f"osqp {m['osqp']}, pymavlink {m['pymavlink']}; load average "
            + (f"{load:.1f}" if load is not None else "unknown") + " at the start")


def _machine(doc: dict) -> str:
    text = (f"From `gcs bench --json` (the document is `docs/bench.json`): {_on(doc['machine'])}"
            + ("; `--quick`: a smoke test, not figures to quote" if doc.get("quick") else "") + ".")
    for parts, merged in _merged_groups(doc):
        names = ", ".join(f"`{p}`" for p in parts)
        only = ",".join(dict.fromkeys(ONLY_PART.get(p, p) for p in parts))
        text += (f"  Measured apart by `gcs bench --only {only}` ({names}): {_on(merged['machine'])}"
                 + ("; `--quick`" if merged.get("quick") else "") + ".")
    return text


ONLY_PART = {"control_step": "control", "robust_filter": "control", "robust_targets": "control",
             "lockstep_jsbsim": "lockstep"}
"""The ``gcs bench --only`` part that writes each key of the document, where the two names differ."""


def _merged_groups(doc: dict) -> list[tuple[list[str], dict]]:
    """The parts merged in from other documents (``--merge``), grouped by the document they came from."""
    groups: list[tuple[list[str], dict]] = []
    for part, merged in (doc.get("merged") or {}).items():
        for parts, other in groups:
            if other == merged:
                parts.append(part)
                break
        else:
            groups.append(([part], merged))
    return groups


def _control_grid(rows: list[dict]) -> list[str]:
    out = ["| N | M | ours, median (ms) | p10..p90 (ms) | per vehicle (us) | QP rows | naive (ms) | naive / ours | "
           "our safety filter (ms) | naive / our filter |", "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in sorted(rows, key=lambda r: (r["obstacles"], r["vehicles"])):
        star = "*" if r["naive_scaled_by"] != 1 else ""
        out.append(f"| {r['vehicles']} | {r['obstacles']} | {r['ours_median_ms']:.3f} | {r['ours_p10_ms']:.2f}.."
                   f"{r['ours_p90_ms']:.2f} | {r['ours_per_vehicle_us']:.1f} | {r['qp_rows_median']:g} | "
                   f"{_ms(r['naive_median_ms'])}{star} | {_ratio(r['naive_over_ours'])} | "
                   f"{r['ours_safety_median_ms']:.3f} | {_ratio(r['naive_over_ours_safety'])} |")
    if any(r["naive_scaled_by"] != 1 for r in rows):
        out += ["", "\\* The naive baseline solves an even sample of the vehicles per step and is scaled by N over "
                    "the sample."]
    return out


def _robust_grid(rows: list[dict]) -> list[str]:
    out = ["| N | M | velocity filter (ms) | robust filter (ms) | p10..p90 (ms) | robust / velocity | controller "
           "step, cbf / robust (ms) | barrier rows / QP rows | robust: OSQP set-ups / updates | velocity: set-ups / "
           "updates | robust status |", "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in sorted(rows, key=lambda r: (r["obstacles"], r["vehicles"])):
        status = ", ".join(f"{k} {v}" for k, v in sorted(r["robust_status"].items()))
        out.append(f"| {r['vehicles']} | {r['obstacles']} | {r['velocity_filter_median_ms']:.2f} | "
                   f"{r['robust_filter_median_ms']:.2f} | {r['robust_filter_p10_ms']:.2f}.."
                   f"{r['robust_filter_p90_ms']:.2f} | {r['robust_over_velocity_filter']:.2f}x | "
                   f"{r['cbf_step_median_ms']:.1f} / {r['robust_step_median_ms']:.1f} | "
                   f"{r['robust_barrier_rows_median']:g} / {r['robust_qp_rows_median']:g} | "
                   f"{r['robust_osqp_setups']} / {r['robust_osqp_updates']} | "
                   f"{r['velocity_filter_osqp_setups']} / {r['velocity_filter_osqp_updates']} | {status} |")
    return out


def _compare_grid(d: dict) -> list[str]:
    walls = ", ".join(f"{w:.2f}" for w in d["wall_s"])
    checks = ", ".join(f"{w:.2f}" for w in d["check_wall_s"])
    return [f"`gcs compare {d['mission']}`: {len(d['configurations'])} configurations "
            f"({', '.join(d['configurations'])}), {d['flown_s']:g} s each"
            + (" (the mission cut short)" if d["shortened"] else "") + ", each command in a fresh interpreter.", "",
            "| | median (s) | min..max (s) | every repeat (s) |", "|---|---:|---:|---|",
            f"| `gcs compare` | {d['median_s']:.2f} | {d['min_s']:.2f}..{d['max_s']:.2f} | {walls} |",
            f"| `gcs check` on the same file (baseline) | {d['check_median_s']:.2f} | {min(d['check_wall_s']):.2f}.."
            f"{max(d['check_wall_s']):.2f} | {checks} |"]


def _emulator_grid(rows: list[dict]) -> list[str]:
    out = ["| N | emulator step (us), median (min..max) | dynamics alone (us) | endpoints + telemetry (us) | "
           "emulator / dynamics | packets per step | blocks |", "|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r['vehicles']} | {r['emulator_median_us']:.0f} ({r['emulator_min_us']:.0f}.."
                   f"{r['emulator_max_us']:.0f}) | {r['dynamics_median_us']:.0f} | "
                   f"{r['endpoints_and_telemetry_us']:.0f} | {r['emulator_over_dynamics']:.1f} | "
                   f"{r['packets_per_step']:.1f} | {r['repeats']} x {r['steps_per_block']} steps |")
    return out


def _lockstep_grid(doc: dict) -> list[str]:
    out = ["| lockstep | N | flown (s) | over MAVLink (s) | factor | without the wire (s) | factor | "
           "a profiled tick (ms): ground station's link / emulator's MAVLink / plant / control and runner | "
           "MAVLink I/O share of a tick |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    keys = ("ground_station_link", "emulator_mavlink", "plant_dynamics", "control_and_runner")
    for name, d in doc.items():
        profile = d.get("profile", {})
        share = profile.get("mavlink_io_share")
        split = " / ".join(f"{profile[k + '_ms_per_tick']:.2f}" for k in keys) if profile else ""
        repeats = f"{d['repeats']} repeat" + ("s" if d["repeats"] != 1 else "")
        out.append(f"| {d.get('mission', name)} ({repeats}) | {d['vehicles']} | {d['flown_s']:g} | "
                   f"{d['mavlink_median_s']:.3f} | {d['mavlink_realtime_factor']:.1f}x | {d['direct_median_s']:.3f} | "
                   f"{d['direct_realtime_factor']:.1f}x | {split} | {'' if share is None else f'{share:.0%}'} |")
    return out


def _wire_grid(doc: dict) -> list[str]:
    out = ["| wire, per set-point | ours (us) | ours per s | raw pymavlink (us) | pymavlink / ours |",
           "|---|---:|---:|---:|---:|"]
    for d in doc.values():
        for op in ("encode", "decode"):
            per_s = f"{d[f'{op}_ours_per_s']:,.0f}".replace(",", " ")
            out.append(f"| {op}, N = {d['vehicles']} | {d[f'{op}_ours_us']:.2f} | {per_s} | "
                       f"{d[f'{op}_pymavlink_us']:.2f} | {d[f'{op}_pymavlink_over_ours']:.2f} |")
    return out


def _realtime_grid(d: dict) -> list[str]:
    empty = d.get("empty_loop") or {}

    empty_on_time = f"{empty['on_time_fraction']:.1%}" if empty else "-"

    def three(p):
        return " / ".join(f"{p[k]:.2f}" for k in ("p50", "p99", "max")) if p else "-"
    return [f"Real time over UDP: `plant-sim` with {d['vehicles']} vehicles in one process, the ground station in "
            f"another, {d['rate_hz']:g} Hz, {d['flown_s']:.0f} s, the empty loop in a third.", "",
            "| | ground station | empty loop (baseline) |", "|---|---:|---:|",
            f"| ticks / wakes | {d['ticks']} | {empty.get('wakes', '-')} |",
            f"| samples skipped | {d['samples_skipped']} | |",
            f"| on time | {d['on_time_fraction']:.1%} | {empty_on_time} |",
            f"| tick latency / wake lateness, p50 / p99 / max (ms) | {three(d.get('tick_latency_ms'))} | "
            f"{three(empty.get('late_ms'))} |",
            f"| set-point delay, p50 / p99 / max (ms) | {three(d.get('setpoint_delay_ms'))} | |",
            f"| CPU | {d['gcs_cpu_ms_per_tick']:.2f} ms per tick; plant-sim {d['plant_sim_cpu_share']:.0%} of a core "
            "| |"]


def tables(doc: dict) -> str:
    """The markdown that goes between the page's markers."""
    lines = [_machine(doc), "", "### The targets", "",
             "| target | command | measured: median (spread) | baseline, ratio | met? |", "|---|---|---|---|---|"]
    lines += _control_targets(doc.get("control_step", []))
    lines += _robust_targets(doc)
    lines += _lockstep_target(doc)
    lines += _realtime_targets(doc)
    lines += _campaign_target(doc)
    lines += _compare_target(doc)
    lines += _emulator_target(doc)
    for part, heading in SECTIONS.items():
        if doc.get(part):
            lines += ["", heading, ""] + GRIDS[part](doc[part])
    return "\n".join(lines) + "\n"


SECTIONS = {"control_step": "### The control step, every N and M",
            "robust_filter": "### The robust filter beside the velocity filter", "lockstep": "### Lockstep",
            "wire": "### The wire", "realtime": "### Real time", "compare": "### gcs compare",
            "emulator": "### The emulator"}
"""The section :func:`tables` writes for each part of a document that has one, in this order."""
GRIDS = {"control_step": _control_grid, "robust_filter": _robust_grid, "lockstep": _lockstep_grid,
         "wire": _wire_grid, "realtime": _realtime_grid, "compare": _compare_grid, "emulator": _emulator_grid}
"""The table of each section's part."""


def merge(doc: dict, other: dict) -> dict:
    """``doc`` with the parts of ``other`` (another ``gcs bench --json`` document) in place of its own; each
    merged part keeps ``other``'s machine and ``--quick`` under ``merged``, which the page names."""
    parts = [k for k in other if k not in ("machine", "quick", "merged")]
    if not parts:
        raise ValueError("the document to merge holds no part")
    out = {**doc, **{k: other[k] for k in parts}}
    out["merged"] = {**{k: v for k, v in (doc.get("merged") or {}).items() if k not in parts},
                     **{k: {"machine": other["machine"], "quick": bool(other.get("quick"))} for k in parts}}
    if "control_step" in parts:  # robust_filter and robust_targets come with it
        out["merged"].update({k: out["merged"]["control_step"] for k in ("robust_filter", "robust_targets")
                              if k in other})
    return out


def render(page_text: str, doc: dict) -> str:
    """``page_text`` with the block between the markers replaced by :func:`tables`."""
    head, sep, rest = page_text.partition(BEGIN)
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise ValueError(f"the page has no {BEGIN} ... {END} block")
    header = f"\n<!-- Written by `{COMMAND}` from docs/bench.json; do not edit by hand. -->\n\n"
    return head + BEGIN + header + tables(doc) + "\n" + END + tail


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=COMMAND, description="Write docs/performance.md's tables from gcs bench --json.")
    p.add_argument("bench", nargs="?", type=Path, default=BENCH, help=f"a gcs bench --json document (default {BENCH})")
    p.add_argument("--page", type=Path, default=PAGE, help=f"the page to rewrite (default {PAGE})")
    p.add_argument("--merge", type=Path, metavar="PARTS.json",
                   help="first replace BENCH's parts by those of this gcs bench --json document (gcs bench --only "
                        "compare,emulator --json), and write BENCH back")
    args = p.parse_args(argv)
    try:
        doc = json.loads(args.bench.read_text(encoding="utf-8"))
        if args.merge is not None:
            doc = merge(doc, json.loads(args.merge.read_text(encoding="utf-8")))
        text = render(args.page.read_text(encoding="utf-8"), doc)
    except (OSError, ValueError, KeyError) as exc:
        print(f"{COMMAND}: {exc}", file=sys.stderr)
        return 1
    if args.merge is not None:
        args.bench.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        print(args.bench)
    args.page.write_text(text, encoding="utf-8")
    print(args.page)
    return 0


if __name__ == "__main__":
    sys.exit(main())
