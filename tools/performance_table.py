"""Write the measured tables of docs/performance.md from a ``gcs bench --json`` document.

    gcs bench --json > docs/bench.json
    python -m tools.performance_table                       # docs/bench.json -> docs/performance.md
    python -m tools.performance_table BENCH.json --page P   # another document or page

The tables replace what stands between the page's ``<!-- bench:begin -->`` and ``<!-- bench:end -->``
lines: the machine, one row per target (the command, the median and spread, the baseline and the ratio
against it, met or not), and the control-step, robust-filter, lockstep, wire and real-time tables.
``tests/test_docs_reference.py`` fails when the page differs from what this writes from docs/bench.json.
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


def _met(ok: bool) -> str:
    return "met" if ok else "**not met**"


def _ms(x: float) -> str:
    return f"{x:.3f}" if x < 10 else f"{x:.1f}" if x < 1000 else f"{x:,.0f}".replace(",", " ")


def _ratio(x: float) -> str:
    return f"{x:.1f}x" if x < 100 else f"{x:,.0f}x".replace(",", " ")


def _rows_at(rows: list[dict], n: int | None = None, m: int | None = None) -> list[dict]:
    return [r for r in rows if (n is None or r["vehicles"] == n) and (m is None or r["obstacles"] == m)]


def _control_targets(rows: list[dict]) -> list[str]:
    out = []
    cmd = "`gcs bench --only control`"
    for r in _rows_at(rows, 100, 20):
        out.append(f"| control step <= {CONTROL_MS_AT_100:g} ms at N = 100, M = 20 | {cmd} | "
                   f"{_ms(r['ours_median_ms'])} ms (p10..p90 {r['ours_p10_ms']:.2f}..{r['ours_p90_ms']:.2f}) | "
                   f"naive {_ms(r['naive_median_ms'])} ms: {_ratio(r['naive_over_ours'])} | "
                   f"{_met(r['ours_median_ms'] <= CONTROL_MS_AT_100)} |")
    if rows:
        low = sorted({r["vehicles"] for r in rows if r["naive_over_ours"] < NAIVE_RATIO})
        ratios = ", ".join(f"N = {n}: {_ratio(min(r['naive_over_ours'] for r in _rows_at(rows, n)))}"
                           + (f"..{_ratio(max(r['naive_over_ours'] for r in _rows_at(rows, n)))}"
                              if len(_rows_at(rows, n)) > 1 else "")
                           for n in sorted({r["vehicles"] for r in rows}))
        verdict = "met" if not low else f"**not met** at N = {', '.join(map(str, low))}"
        out.append(f"| >= {NAIVE_RATIO:g}x the naive baseline | {cmd} | {ratios} | a fresh OSQP problem per vehicle "
                   f"per step, every obstacle and vehicle a row | {verdict} |")
    big = _rows_at(rows, 1000)
    if big:
        times = " / ".join(_ms(r["ours_median_ms"]) for r in big)
        ms = " / ".join(str(r["obstacles"]) for r in big)
        out.append(f"| <= {CONTROL_MS_AT_1000:g} ms at N = 1000 | {cmd} | {times} ms (M = {ms}) | naive "
                   f"{' / '.join(_ratio(r['naive_over_ours']) for r in big)} | "
                   f"{_met(all(r['ours_median_ms'] <= CONTROL_MS_AT_1000 for r in big))} |")
    growth = []
    for m in sorted({r["obstacles"] for r in rows}):
        small, large = _rows_at(rows, 10, m), _rows_at(rows, 1000, m)
        if small and large:
            growth.append((m, small[0]["ours_per_vehicle_us"], large[0]["ours_per_vehicle_us"]))
    if growth:
        text = ", ".join(f"{a:.1f} -> {b:.1f} us (M = {m})" for m, a, b in growth)
        out.append(f"| per-vehicle cost grows <= {PER_VEHICLE_GROWTH:g}x from N = 10 to 1000 | {cmd} | {text} | | "
                   f"{_met(all(b <= PER_VEHICLE_GROWTH * a for _, a, b in growth))} |")
    return out


def _robust_targets(doc: dict) -> list[str]:
    from gcs.bench import robust_step

    rows = {(r["vehicles"], r["obstacles"]): r for r in doc.get("robust_filter", [])}
    out = []
    for t in sorted(doc.get("robust_targets", []), key=lambda t: (t["vehicles"], t["obstacles"])):
        r = rows[(t["vehicles"], t["obstacles"])]
        if t["what"] == "robust_over_velocity_filter":
            out.append(f"| robust filter <= {robust_step.TARGET_RATIO:g}x the velocity filter at N = 100, M = 20 | "
                       f"`gcs bench --only control` | {r['robust_filter_median_ms']:.2f} ms | velocity filter "
                       f"{r['velocity_filter_median_ms']:.2f} ms: {t['measured']:.2f}x | {_met(t['met'])} |")
        else:
            out.append(f"| robust filter <= {robust_step.TARGET_MS_AT_1000:g} ms at N = 1000, M = {t['obstacles']} | "
                       f"`gcs bench --only control` | {t['measured']:.2f} ms | velocity filter "
                       f"{r['velocity_filter_median_ms']:.2f} ms: {r['robust_over_velocity_filter']:.2f}x | "
                       f"{_met(t['met'])} |")
    return out


def _lockstep_target(doc: dict) -> list[str]:
    paper = (doc.get("lockstep") or {}).get("paper")
    if not paper:
        return []
    return [f"| lockstep paper mission >= {LOCKSTEP_FACTOR:g}x real time over MAVLink | `gcs bench --only lockstep` | "
            f"{paper['mavlink_realtime_factor']:.1f}x ({paper['mavlink_median_s']:.3f} s for "
            f"{paper['flown_s']:g} s, median of {paper['repeats']}) | without the wire "
            f"{paper['direct_realtime_factor']:.1f}x ({paper['direct_median_s']:.3f} s) | "
            f"{_met(paper['mavlink_realtime_factor'] >= LOCKSTEP_FACTOR)} |"]


def _realtime_targets(doc: dict) -> list[str]:
    d = doc.get("realtime")
    if not d:
        return []
    empty = d.get("empty_loop") or {}
    lat = d.get("tick_latency_ms") or {}
    late = empty.get("late_ms") or {}
    cmd = "`gcs bench --only realtime`"
    rows = [f"| real time, {d['vehicles']} vehicles at {d['rate_hz']:g} Hz: >= {ON_TIME:.0%} of ticks on time | {cmd} | "
            f"{d['on_time_fraction']:.1%} ({d['ticks']} ticks, {d['samples_skipped']} samples skipped) | "
            f"the empty loop beside it: {empty['on_time_fraction']:.1%} | {_met(d['on_time_fraction'] >= ON_TIME)} |"
            if empty else ""]
    if lat:
        rows.append(f"| real time: p99 tick latency <= {TICK_P99_MS:g} ms | {cmd} | p50 {lat['p50']:.2f}, p99 "
                    f"{lat['p99']:.2f}, max {lat['max']:.1f} ms | the empty loop's wake lateness: p99 "
                    f"{late.get('p99', float('nan')):.1f} ms | {_met(lat['p99'] <= TICK_P99_MS)} |")
    return [r for r in rows if r]


def _campaign_target(doc: dict) -> list[str]:
    c = doc.get("campaign")
    if not c:
        return []
    lo, hi = c["batch_spread"]
    target = c["target_flight_s_per_wall_s_two_cores"]
    return [f"| campaign: >= {target:g} flight-s per wall-s ({c['campaign']}, two cores) | `gcs bench --only campaign` "
            f"(one core) | a batch of {c['batch_flights']} flights on one core: {c['batch_flight_s_per_wall_s']:.1f} "
            f"({lo:.1f}..{hi:.1f}, {c['repeats']} repeats); two cores at most "
            f"{c['two_cores_flight_s_per_wall_s_at_most']:.0f} | {c['alone_flights']} flights alone through `gcs run`'s "
            f"path: {c['alone_flight_s_per_wall_s']:.2f}: {c['batch_over_alone']:.1f}x | the two-core sweep: "
            f"[Campaigns](campaigns.md) |"]


def _machine(doc: dict) -> str:
    m = doc["machine"]
    load = m.get("load_average_1min")
    return (f"From `gcs bench --json` (the document is `docs/bench.json`): {m['cpus']} CPUs of "
            f"`{m['cpu']}`, Python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, osqp {m['osqp']}, "
            f"pymavlink {m['pymavlink']}; load average {load:.1f} at the start"
            + ("; `--quick`: a smoke test, not figures to quote" if doc.get("quick") else "") + ".")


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
    out = ["| N | M | velocity filter (ms) | robust filter (ms) | robust / velocity | controller step, cbf / robust "
           "(ms) | barrier rows / QP rows | OSQP set-ups / updates |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in sorted(rows, key=lambda r: (r["obstacles"], r["vehicles"])):
        out.append(f"| {r['vehicles']} | {r['obstacles']} | {r['velocity_filter_median_ms']:.2f} | "
                   f"{r['robust_filter_median_ms']:.2f} | {r['robust_over_velocity_filter']:.2f}x | "
                   f"{r['cbf_step_median_ms']:.1f} / {r['robust_step_median_ms']:.1f} | "
                   f"{r['robust_barrier_rows_median']:g} / {r['robust_qp_rows_median']:g} | "
                   f"{r['robust_osqp_setups']} / {r['robust_osqp_updates']} |")
    return out


def _lockstep_grid(doc: dict) -> list[str]:
    out = ["| lockstep | N | flown (s) | over MAVLink (s) | factor | without the wire (s) | factor | "
           "MAVLink I/O share of a tick |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, d in doc.items():
        share = d.get("profile", {}).get("mavlink_io_share")
        repeats = f"{d['repeats']} repeat" + ("s" if d["repeats"] != 1 else "")
        out.append(f"| {d.get('mission', name)} ({repeats}) | {d['vehicles']} | {d['flown_s']:g} | "
                   f"{d['mavlink_median_s']:.3f} | {d['mavlink_realtime_factor']:.1f}x | {d['direct_median_s']:.3f} | "
                   f"{d['direct_realtime_factor']:.1f}x | {'' if share is None else f'{share:.0%}'} |")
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
    if doc.get("control_step"):
        lines += ["", "### The control step, every N and M", ""] + _control_grid(doc["control_step"])
    if doc.get("robust_filter"):
        lines += ["", "### The robust filter beside the velocity filter", ""] + _robust_grid(doc["robust_filter"])
    if doc.get("lockstep"):
        lines += ["", "### Lockstep", ""] + _lockstep_grid(doc["lockstep"])
    if doc.get("wire"):
        lines += ["", "### The wire", ""] + _wire_grid(doc["wire"])
    if doc.get("realtime"):
        lines += ["", "### Real time", ""] + _realtime_grid(doc["realtime"])
    return "\n".join(lines) + "\n"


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
    args = p.parse_args(argv)
    try:
        doc = json.loads(args.bench.read_text(encoding="utf-8"))
        text = render(args.page.read_text(encoding="utf-8"), doc)
    except (OSError, ValueError, KeyError) as exc:
        print(f"{COMMAND}: {exc}", file=sys.stderr)
        return 1
    args.page.write_text(text, encoding="utf-8")
    print(args.page)
    return 0


if __name__ == "__main__":
    sys.exit(main())
