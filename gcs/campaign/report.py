"""A campaign's summary, report and figures, and the mission files of its worst flights.

Written into the results folder: ``summary.json``, ``report.md`` (and the same as ``report.html``),
``figures/*.png`` and ``worst/NN.yaml``.  The failure rate comes with its
95 % Wilson score interval; with no failure in n flights the report gives
the interval's upper end as a bound on the rate, never "safe".
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from mission.campaign import LoadedCampaign

from .. import __version__
from ..results.output import write_atomic, write_json
from ..ui import report_html
from .flight import FAILURE, HEADLINE, REASONS, failure_reasons
from .results import FLIGHTS, columns_doc

Z95 = 1.959963984540054
"""Standard normal quantile of 97.5 %: the two-sided 95 % interval."""
WORST = 5
MARGINS = ("barrier_m", "min_clearance_m", "min_separation_m", "min_barrier_m")
AGAINST = ("barrier_m", "min_separation_m", "final_slot_error_max_m")
"""The metrics plotted against each varied parameter."""
PER_FIGURE = 6
"""Parameters per figure of metrics against parameters."""


def wilson(failures: int, flights: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, (low, high); (nan, nan) for no flights.

    p = k/n, centre (p + z^2/2n) / (1 + z^2/n), half-width z sqrt(p(1-p)/n + z^2/4n^2) / (1 + z^2/n).
    """
    if flights == 0:
        return math.nan, math.nan
    n, p = flights, failures / flights
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def failure_statement(failures: int, flights: int) -> str:
    """The failure rate in words, with its 95 % Wilson interval; zero failures give an upper bound."""
    if flights == 0:
        return "no flight was flown, so nothing is known about the failure rate"
    low, high = wilson(failures, flights)
    if failures == 0:
        return (f"0 of {flights} flights failed: the failure rate is at most {high:.2%} (upper end of the 95 % "
                f"Wilson interval). This bounds the rate over the sampled conditions; it does not show the "
                f"scheme is safe")
    return (f"{failures} of {flights} flights failed: {failures / flights:.2%}, 95 % Wilson interval "
            f"{low:.2%} to {high:.2%}")


def _flown(rows: dict[int, dict]) -> list[dict]:
    return [rows[i] for i in sorted(rows) if rows[i]["status"] == "flown"]


def _num(x) -> float:
    return math.nan if x is None else float(x)


def worst(rows: dict[int, dict], count: int = WORST) -> list[dict]:
    """The flown flights with the smallest barrier value (NaN last; ties: lower index first)."""
    flown = _flown(rows)
    return sorted(flown, key=lambda r: (not math.isfinite(_num(r["barrier_m"])), _num(r["barrier_m"]),
                                        r["flight"]))[:count]


def _stats(values: list[float]) -> dict | None:
    x = np.array([v for v in values if v is not None and math.isfinite(v)])
    if not len(x):
        return None
    return {"min": float(x.min()), "median": float(np.median(x)), "max": float(x.max()), "flights": len(x)}


def summary(campaign: LoadedCampaign, outcome, worst_files: list[str]) -> dict:
    rows = outcome.rows
    flown = _flown(rows)
    failures = sum(bool(r["failed"]) for r in flown)
    low, high = wilson(failures, len(flown))
    spec = campaign.spec
    doc = {
        "campaign": spec.name, "file": campaign.file, "mission": campaign.mission_file,
        "generated_by": __version__, "sampler": spec.sampler.model_dump(), "seed": spec.seed,
        "configuration": f"{spec.avoidance}_{spec.observer}",
        "complete": outcome.complete, "planned": outcome.planned,
        "flights": {"written": len(rows), "flown": len(flown),
                    "invalid": sum(r["status"] == "invalid" for r in rows.values()),
                    "error": sum(r["status"] == "error" for r in rows.values()),
                    "lost_tasks": outcome.lost_tasks},
        "failure": {"definition": FAILURE, "failures": failures, "flown": len(flown),
                    "by_reason": {reason: sum(reason in failure_reasons({k: _num(r[k]) for k in HEADLINE})
                                              for r in flown) for reason in REASONS},
                    "rate": failures / len(flown) if flown else None,
                    "wilson95": [low, high] if flown else None,
                    "statement": failure_statement(failures, len(flown))},
        "metrics": {k: _stats([_num(r[k]) for r in flown]) for k in (*HEADLINE, "barrier_m")},
        "worst": [{"flight": r["flight"], "seed": r["seed"], "barrier_m": r["barrier_m"], "failed": r["failed"],
                   "file": f, "parameters": {c: r[c] for c in campaign.columns}}
                  for r, f in zip(worst(rows), worst_files)],
        "this_sweep": {"flown": outcome.flown_now, "flight_s": outcome.flight_s_now, "wall_s": outcome.wall_s,
                       "flight_s_per_wall_s": outcome.flight_s_now / outcome.wall_s if outcome.wall_s else None},
        "columns": columns_doc(campaign),
    }
    if outcome.history:
        doc["falsifier"] = {"generations": [{"generation": h["generation"], "best_m": h["best"],
                                             "best_so_far_m": h["best_so_far"]} for h in outcome.history]}
    return _finite(doc)


def _finite(x):
    """NaN and inf become None, for JSON."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# -- worst flights' missions ------------------------------------------------------------
def write_worst(out: Path, campaign: LoadedCampaign, rows: dict[int, dict], data: dict[int, dict]) -> list[str]:
    """``worst/NN.yaml``: the full mission of each worst flight, which ``gcs run`` flies exactly as the campaign did."""
    folder = out / "worst"
    folder.mkdir(exist_ok=True)
    for old in folder.glob("*.yaml"):
        old.unlink()
    files: list[str | None] = []
    for rank, row in enumerate(worst(rows), start=1):
        if row["flight"] not in data:  # found on resume, and the sweep stopped before it planned that flight again
            files.append(None)
            continue
        path = folder / f"{rank:02d}.yaml"
        head = (f"# Flight {row['flight']} of campaign {campaign.spec.name} ({campaign.file}), seed {row['seed']}:\n"
                f"# worst {rank} by barrier value ({_num(row['barrier_m']):.4g} m). Every value is explicit; "
                f"`gcs run {path.name} --avoidance {campaign.spec.avoidance} --observer {campaign.spec.observer}` "
                f"flies it again.\n")
        write_atomic(path, head + yaml.safe_dump(data[row["flight"]], sort_keys=False, default_flow_style=None,
                                                 width=120))
        files.append(f"worst/{path.name}")
    return files


def parameter_axes(campaign: LoadedCampaign) -> list[tuple[str, object]]:
    """(axis label, row -> x) per varied parameter: its draw, or for a path of several draws the largest |draw|."""
    out = []
    for k, par in enumerate(campaign.spec.parameters):
        cols = [d.column for d in campaign.dimensions if d.parameter == k]
        if len(cols) == 1:
            out.append((cols[0], lambda r, c=cols[0]: _num(r[c])))
        else:
            what = "offset" if par.mode == "add" else "value"
            out.append((f"largest |{what}| of {par.path}\n({len(cols)} draws)",
                        lambda r, cs=tuple(cols): max(abs(_num(r[c])) for c in cs)))
    return out


# -- figures ----------------------------------------------------------------------------
def _colours(rows: list[dict]) -> list[str]:
    return ["tab:red" if r["failed"] else "tab:blue" for r in rows]


def figures(out: Path, campaign: LoadedCampaign, outcome) -> dict[str, str]:
    """Write the PNGs into ``out/figures``; return caption -> relative path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    folder = out / "figures"
    folder.mkdir(exist_ok=True)
    for old in folder.glob("*.png"):
        old.unlink()
    flown = _flown(outcome.rows)
    made: dict[str, str] = {}

    def save(fig, name: str, caption: str) -> None:
        fig.tight_layout()
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
        made[caption] = f"figures/{name}"

    if flown:
        failed = np.cumsum([bool(r["failed"]) for r in flown])
        n = np.arange(1, len(flown) + 1)
        band = np.array([wilson(int(k), int(m)) for k, m in zip(failed, n)])
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.fill_between(n, band[:, 0], band[:, 1], alpha=0.3, label="95 % Wilson interval")
        ax.plot(n, failed / n, color="k", label="failure rate")
        ax.set(xlabel="flights flown (in flight order)", ylabel="failure rate", ylim=(0, max(0.05, band[:, 1].max())))
        ax.legend()
        k, hi = int(failed[-1]), band[-1, 1]
        ax.set_title(f"{k} of {len(flown)} flights failed: rate " + (f"at most {hi:.1%}" if k == 0 else
                     f"{k / len(flown):.1%} ({band[-1, 0]:.1%} to {hi:.1%})") + " (95 % Wilson)")
        save(fig, "failure_rate.png", "Failure rate and its 95 % Wilson interval as flights accumulate")

        margins = [k for k in MARGINS if any(math.isfinite(_num(r[k])) for r in flown)]
        fig, axes = plt.subplots(2, len(margins), figsize=(3.6 * len(margins), 6), squeeze=False)
        for j, key in enumerate(margins):
            x = np.sort([_num(r[key]) for r in flown if math.isfinite(_num(r[key]))])
            axes[0, j].hist(x, bins=min(30, max(5, len(x) // 3)), color="tab:blue")
            axes[0, j].set(title=key, ylabel="flights" if j == 0 else None)
            axes[1, j].step(x, np.arange(1, len(x) + 1) / len(x), where="post")
            axes[1, j].set(xlabel=f"{key} (m)", ylabel="fraction of flights" if j == 0 else None, ylim=(0, 1))
            for ax in axes[:, j]:
                ax.ticklabel_format(axis="x", useOffset=False)
                if key in ("barrier_m", "min_barrier_m"):
                    ax.axvline(0, color="tab:red", lw=1)
        save(fig, "margins.png", "Margins: histograms (top) and empirical CDFs (bottom); red: a barrier surface")

        axes_x = parameter_axes(campaign)
        for start in range(0, len(axes_x), PER_FIGURE):
            chunk = axes_x[start: start + PER_FIGURE]
            fig, axes = plt.subplots(len(AGAINST), len(chunk), figsize=(3.0 * len(chunk), 2.4 * len(AGAINST)),
                                     squeeze=False)
            for j, (label, x_of) in enumerate(chunk):
                x = [x_of(r) for r in flown]
                for i, key in enumerate(AGAINST):
                    axes[i, j].scatter(x, [_num(r[key]) for r in flown], s=9, c=_colours(flown))
                    axes[i, j].set(xlabel=label if i == len(AGAINST) - 1 else None, ylabel=key if j == 0 else None)
                    axes[i, j].tick_params(labelsize=7)
                axes[-1, j].xaxis.label.set_fontsize(7)
            name = f"parameters_{start // PER_FIGURE + 1:02d}.png"
            save(fig, name, f"Metrics against the varied parameters {start + 1}-{start + len(chunk)} "
                            "(red: failed flights)")

    if outcome.history:
        g = [h["generation"] for h in outcome.history]
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot(g, [h["best"] for h in outcome.history], "o-", label="best of the generation")
        ax.plot(g, [h["best_so_far"] for h in outcome.history], "k--", label="best so far")
        ax.axhline(0, color="tab:red", lw=1)
        ax.set(xlabel="generation", ylabel="smallest barrier value (m)", title="Falsifier convergence")
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        ax.legend()
        save(fig, "falsifier.png", "Falsifier: the smallest barrier value per generation")
    return made


# -- report.md ------------------------------------------------------------------------------
def _fmt(x, digits: int = 4) -> str:
    x = _num(x)
    return "-" if not math.isfinite(x) else f"{x:.{digits}g}"


def _link(path: str | None) -> str:
    return "-" if path is None else f"[{path}]({path})"


def report_md(campaign: LoadedCampaign, doc: dict, figs: dict[str, str], rows: dict[int, dict]) -> str:
    spec = campaign.spec
    f = doc["flights"]
    lines = [f"# Campaign {spec.name}", ""]
    if spec.description:
        lines += [spec.description.strip(), ""]
    if not doc["complete"]:
        lines += [f"**Incomplete:** {f['written']} of {doc['planned']} flights have results; "
                  "`gcs sweep --resume` flies the rest.", ""]
    lines += [f"Base mission `{campaign.mission_file}`, {spec.avoidance}_{spec.observer}, sampler "
              f"{spec.sampler.kind}, seed {spec.seed}: {f['flown']} flown, {f['invalid']} invalid samples "
              f"(not flown), {f['error']} errors.", "",
              "## Failure rate", "", doc["failure"]["statement"] + ".", "",
              "Flights failing for each reason (a flight may have several): "
              + ", ".join(f"{k}: {v}" for k, v in doc["failure"]["by_reason"].items()) + ".", "",
              f"A failure: {FAILURE}.", ""]
    lines += ["## Headline metrics over the flown flights", "", "| metric | min | median | max |", "|---|---|---|---|"]
    for key, st in doc["metrics"].items():
        if st is not None:
            lines.append(f"| {key} | {_fmt(st['min'])} | {_fmt(st['median'])} | {_fmt(st['max'])} |")
    lines += ["", "## The five worst flights (smallest barrier value)", "",
              "| flight | seed | barrier m | collisions | min clear. m | min sep. m | failed | mission |",
              "|---|---|---|---|---|---|---|---|"]
    for w in doc["worst"]:
        r = rows[w["flight"]]
        lines.append(f"| {r['flight']} | {r['seed']} | {_fmt(r['barrier_m'])} | {_fmt(r['collisions'])} | "
                     f"{_fmt(r['min_clearance_m'])} | {_fmt(r['min_separation_m'])} | {r['failed']} | "
                     f"{_link(w['file'])} |")
    lines.append("")
    for w in doc["worst"]:
        params = ", ".join(f"`{c}` = {_fmt(v, 5)}" for c, v in w["parameters"].items())
        lines.append(f"- flight {w['flight']}: {params}")
    invalid = [r for r in rows.values() if r["status"] in ("invalid", "error")]
    if invalid:
        lines += ["", "## Samples not flown, and flight errors", ""]
        for r in sorted(invalid, key=lambda r: r["flight"])[:20]:
            params = ", ".join(f"`{c}` = {_fmt(r[c], 5)}" for c in campaign.columns)
            lines.append(f"- flight {r['flight']} ({r['status']}): {r['problem']} -- {params}")
        if len(invalid) > 20:
            lines.append(f"- ... and {len(invalid) - 20} more (status column of {FLIGHTS})")
    if "falsifier" in doc:
        gens = doc["falsifier"]["generations"]
        lines += ["", "## Falsifier", "", f"{len(gens)} generations of {spec.sampler.population}; best barrier "
                  "value per generation: " + ", ".join(_fmt(g["best_m"]) for g in gens) + " m.", ""]
    t = doc["this_sweep"]
    if t["wall_s"]:
        lines += ["", f"This sweep flew {t['flown']} flights ({_fmt(t['flight_s'])} flight-s) in "
                  f"{_fmt(t['wall_s'])} s: {_fmt(t['flight_s_per_wall_s'], 3)} flight-s per wall-s.", ""]
    lines += ["", "## Figures", ""]
    for caption, path in figs.items():
        lines += [f"![{caption}]({path})", "", f"*{caption}*", ""]
    lines += ["## Columns of flights.parquet", ""]
    lines += [f"- `{k}`: {v}" for k, v in doc["columns"].items()]
    return "\n".join(lines) + "\n"


def write_all(out: Path, campaign: LoadedCampaign, outcome, data: dict[int, dict]) -> dict:
    """summary.json, report.md, figures and worst flights of a sweep; return the summary."""
    files = write_worst(out, campaign, outcome.rows, data)
    doc = summary(campaign, outcome, files)
    figs = figures(out, campaign, outcome)
    write_json(out / "summary.json", doc)
    markdown = report_md(campaign, doc, figs, outcome.rows)
    write_atomic(out / "report.md", markdown)
    write_atomic(out / "report.html", report_html.document(markdown, out, "sweep report"))
    return doc
