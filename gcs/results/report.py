"""Figures, tables, telemetry and the reproduction report of one or more flights.

Figures follow the paper's Figs 4-11; the tables put our Tables 3/4 beside
the printed ones.  Degrees appear here, at the edge, and nowhere in the math.
"""

from __future__ import annotations

import csv
import io
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..flight.runner import Record  # noqa: E402
from .metrics import DEFINITIONS, avoidance_window  # noqa: E402
from .output import WORKERS, can_fork, write_atomic  # noqa: E402

PRINTED_MAE = {"cbf": [1.00, 3.19, 4.71, 3.07, 4.40, 5.74], "apf": [4.15, 6.23, 8.41, 2.74, 3.73, 11.92]}
"""Table 3 of the paper: MAE of e3x, e3y, e3z, e4x, e4y, e4z (m)."""
PRINTED_RMSE = {"cbf": [1.40, 3.19, 4.71, 3.89, 4.67, 5.76], "apf": [5.29, 6.27, 8.89, 7.69, 4.54, 12.81]}
"""Table 4 of the paper: RMSE of the same errors (m)."""
RUN_LABELS = {"robust_ido": "robust filter + IDO (default)", "cbf_ido": "CBF + IDO (proposed)", "apf_ido": "APF + IDO", "cbf_eso": "CBF + ESO", "cbf_none": "CBF, no observer"}
COLORS = {"cbf": "tab:orange", "apf": "tab:blue", "ref": "black", "eso": "tab:blue", "ido": "tab:orange"}
AXES = "xyz"
LARGE_FLEET = 20
"""Above this many followers a legend per vehicle is unreadable: figures draw thin tracks without one, and the
swarm figure (fig14) is added."""
DISTURBANCE_PANELS = 6
"""Followers drawn in the disturbance grids (figs 4, 5); a larger fleet shows this many, spread over its ids."""


# -- telemetry ------------------------------------------------------------------------
_VECTORS = [("position", "pos", "m"), ("velocity", "vel", "mps"), ("slot", "slot", "m"),
            ("disturbance", "d_true", "mps2"), ("ido_lower", "ido_lo", "mps2"), ("ido_upper", "ido_hi", "mps2"),
            ("eso", "eso", "mps2"), ("estimate", "d_hat", "mps2"), ("virtual_velocity", "s_d", "mps"),
            ("safe_velocity", "s_c", "mps"), ("requested_input", "u_req", "g")]
TELEMETRY_COLUMNS = (["run", "t_s", "vehicle"] + [f"{short}_{a}_{unit}" for _, short, unit in _VECTORS for a in AXES]
                     + ["thrust_n", "lift_n", "bank_deg", "load_factor", "speed_mps", "course_deg", "flight_path_deg",
                        "qp_active", "saturated"])
"""The columns of ``telemetry.csv`` and of the live telemetry table (gcs.results.live)."""
_ROW_FORMAT = "%s,%.4f,%s," + ",".join(["%.6g"] * (len(TELEMETRY_COLUMNS) - 3)) + "\n"
_CHUNK_ROWS = 4096


def _steps(count: int) -> str:
    """'1 step', 'n steps'."""
    return f"{count} step" if count == 1 else f"{count} steps"


def _csv_field(text: str) -> str:
    """One CSV field as csv.writer quotes it (a name with a comma or a quote)."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="").writerow([text])
    return buf.getvalue()


def telemetry_header() -> str:
    return ",".join(TELEMETRY_COLUMNS) + "\n"


def telemetry_rows(name: str, rec: Record) -> str:
    """The CSV rows of one run, one per (sample, vehicle), without the header."""
    k, n = rec.position.shape[:2]
    blocks = [np.repeat(rec.time, n)[:, None]]
    blocks += [getattr(rec, attr).reshape(k * n, 3) for attr, _, _ in _VECTORS]
    blocks += [x.reshape(k * n, 1) for x in (
        rec.thrust, rec.lift, np.degrees(rec.bank), rec.load_factor, rec.speed, np.degrees(rec.course),
        np.degrees(rec.flight_path_angle), rec.qp_active, rec.saturated.astype(int))]
    table = np.hstack(blocks)
    fields = np.empty((k * n, table.shape[1] + 2), dtype=object)
    fields[:, 0] = _csv_field(name)
    fields[:, 1] = table[:, 0]
    fields[:, 2] = np.tile(np.array([_csv_field(v) for v in rec.names], dtype=object), k)
    fields[:, 3:] = table[:, 1:]
    # one % over many rows formats about three times faster than an f-string per value, to the same text
    out = []
    for lo in range(0, k * n, _CHUNK_ROWS):
        chunk = fields[lo: lo + _CHUNK_ROWS]
        out.append((_ROW_FORMAT * len(chunk)) % tuple(chunk.ravel().tolist()))
    return "".join(out)


def telemetry_csv(records: dict[str, Record]) -> str:
    """All runs' time series in one CSV: one row per (run, sample, vehicle)."""
    return telemetry_header() + "".join(telemetry_rows(name, rec) for name, rec in records.items())


# -- figures ------------------------------------------------------------------------------
def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_atomic(path, buf.getvalue())
    return path


def _sphere(ax, center, radius, color="gray", alpha=0.25):
    u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
    ax.plot_surface(center[0] + radius * np.cos(u) * np.sin(v), center[1] + radius * np.sin(u) * np.sin(v),
                    center[2] + radius * np.cos(v), color=color, alpha=alpha, linewidth=0)


def _disturbance_grid(rec: Record, path: Path, title: str, series, pad_fraction: float) -> Path:
    """A follower x axis grid of disturbance panels; ``series`` is [(data (K, N, 3), style, colour, label)]."""
    n = len(rec.names)
    shown = np.unique(np.linspace(0, n - 1, min(n, DISTURBANCE_PANELS)).round().astype(int))
    if len(shown) < n:
        title += f" ({len(shown)} of {n} followers)"
    fig, axes = plt.subplots(len(shown), 3, figsize=(12, 2.2 * len(shown) + 0.6), sharex=True, squeeze=False)
    for row, i in enumerate(shown):
        name = rec.names[i]
        for a in range(3):
            ax = axes[row, a]
            for data, style, colour, label in series:
                ax.plot(rec.time, data[:, i, a], style, color=colour, lw=1.1, label=label)
            truth = rec.disturbance[:, i, a]
            if np.isfinite(truth).any():  # scale to the truth; a vehicle without DIST leaves the default
                lo, hi = np.nanmin(truth), np.nanmax(truth)
                pad = max(1.0, pad_fraction * (hi - lo))
                ax.set_ylim(lo - pad, hi + pad)
            ax.set_ylabel(f"{name} d_{AXES[a]} (m/s²)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def fig_ido_bounds(rec: Record, path: Path) -> Path:
    return _disturbance_grid(rec, path, "Fig. 4: IDO bounds against the true disturbance (contained on every sample "
                             "from t = 0)", [(rec.disturbance, "-", "black", "true d"),
                                             (rec.ido_upper, "--", "tab:orange", "IDO upper"),
                                             (rec.ido_lower, "--", "tab:green", "IDO lower")], 1.0)


def fig_ido_vs_eso(rec: Record, path: Path, bandwidth: float) -> Path:
    mid = 0.5 * (rec.ido_lower + rec.ido_upper)
    return _disturbance_grid(rec, path, "Fig. 5: disturbance estimates, IDO midpoint against ESO",
                             [(rec.disturbance, "--", "black", "true d"),
                              (rec.eso, "-", "tab:blue", f"ESO ({bandwidth:g} rad/s)"),
                              (mid, "-", "tab:orange", "IDO midpoint")], 0.5)


def fig_3d(rec: Record, path: Path, title: str) -> Path:
    if len(rec.names) > LARGE_FLEET:
        return _fig_3d_swarm(rec, path, title)
    m = rec.mission
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    for o in m.obstacles:
        _sphere(ax, o.center_m, o.radius_m)
    ax.plot(*rec.leader.T, "--", color="black", lw=1, label="leader reference (virtual)")
    for i, name in enumerate(rec.names):
        ax.plot(*rec.position[:, i].T, lw=1.3, label=name)
        ax.scatter(*rec.position[0, i], s=12)
    _label_3d(ax, title)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_box_aspect((1, 1, 1))
    lo, hi = np.nanmin(rec.position, axis=(0, 1)), np.nanmax(rec.position, axis=(0, 1))
    span = (hi - lo).max() / 2
    mid = (hi + lo) / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid):
        setter(c - span, c + span)
    fig.tight_layout()
    return _save(fig, path)


def _label_3d(ax, title: str) -> None:
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z up (m)")
    ax.set_title(title)


def _fig_3d_swarm(rec: Record, path: Path, title: str) -> Path:
    """Every track thin, coloured by vehicle index, over shaded obstacles; x compressed to at most 3:1."""
    from matplotlib.lines import Line2D
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    m = rec.mission
    n = len(rec.names)
    lo, hi = np.nanmin(rec.position, axis=(0, 1)), np.nanmax(rec.position, axis=(0, 1))
    span = np.maximum(hi - lo, 1.0)
    across = span[1:].max()
    squeeze = max(1.0, span[0] / (3 * across))  # a true-aspect box of a long flight is a thin stick
    fig = plt.figure(figsize=(13, 7))
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    for o in m.obstacles:
        _sphere(ax, o.center_m, o.radius_m, color="dimgray", alpha=0.6)
    step = max(1, len(rec.time) // 600)  # ~600 points a track draw smoothly at this size
    colours = plt.get_cmap("viridis")(np.linspace(0, 1, n))
    ax.add_collection3d(Line3DCollection([rec.position[::step, i] for i in range(n)], colors=colours,
                                         linewidths=0.5))
    ax.scatter(*rec.position[0].T, s=2, color="black", depthshade=False)
    ax.plot(*rec.leader[::step].T, "--", color="black", lw=1.0)
    _label_3d(ax, f"{title}: {n} followers, {len(m.obstacles)} obstacles")
    if squeeze > 1:
        ax.set_xlabel(f"x east (m; axis compressed {squeeze:.1f}:1)")
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]))
    ax.set_box_aspect((span[0] / squeeze, span[1], span[2]), zoom=1.2)
    ax.view_init(elev=25, azim=-60)
    ax.legend(handles=[Line2D([], [], color=colours[n // 2], lw=1, label=f"{n} tracks (colour: vehicle index)"),
                       Line2D([], [], ls="--", color="black", lw=1, label="leader reference (virtual)"),
                       Line2D([], [], color="dimgray", lw=4, alpha=0.6, label="obstacles")],
              loc="upper left", fontsize=8)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.95)
    return _save(fig, path)


def fig_tracking(records: dict[str, Record], index: int, path: Path, number: int) -> Path:
    cbf, apf = records.get("cbf_ido"), records.get("apf_ido")
    base = cbf or apf
    name = base.names[index]
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    for a in range(3):
        axes[a, 0].plot(base.time, base.slot[:, index, a], "--", color="black", lw=1.2, label="reference slot")
        for key, rec in (("cbf", cbf), ("apf", apf)):
            if rec is None:
                continue
            axes[a, 0].plot(rec.time, rec.position[:, index, a], color=COLORS[key], lw=1.1, label=key.upper())
            axes[a, 1].plot(rec.time, rec.slot_error[:, index, a], color=COLORS[key], lw=1.1, label=key.upper())
        axes[a, 0].set_ylabel(f"{AXES[a]} (m)")
        axes[a, 1].set_ylabel(f"e_{AXES[a]} (m)")
        for ax in axes[a]:
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[0, 1].legend(fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s)")
    fig.suptitle(f"Fig. {number}: tracking of {name} and its error, CBF against APF")
    fig.tight_layout()
    return _save(fig, path)


def fig_positions(rec: Record, path: Path) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    large = len(rec.names) > LARGE_FLEET
    for a in range(3):
        axes[a].plot(rec.time, rec.leader[:, a], "--", color="black", lw=1.2, label="leader (virtual)", zorder=3)
        for i, name in enumerate(rec.names):
            axes[a].plot(rec.time, rec.position[:, i, a], lw=0.5 if large else 1, label=None if large else name)
        axes[a].set_ylabel(f"{AXES[a]} (m)")
        axes[a].grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=3)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Fig. 10: three-axis positions of the formation (CBF + IDO)")
    fig.tight_layout()
    return _save(fig, path)


def fig_flight_path(rec: Record, path: Path) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    course = np.degrees(np.unwrap(rec.course, axis=0))  # no jumps at +-180 deg
    series = ((course, "chi (deg, unwrapped)"), (np.degrees(rec.flight_path_angle), "gamma (deg)"),
              (rec.speed, "V (m/s)"))
    large = len(rec.names) > LARGE_FLEET
    for ax, (data, label) in zip(axes, series):
        for i, name in enumerate(rec.names):
            ax.plot(rec.time, data[:, i], lw=0.5 if large else 1, label=name)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if not large:
        axes[0].legend(fontsize=8, ncol=4)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Fig. 11: course, flight-path angle and speed of the followers (CBF + IDO)")
    fig.tight_layout()
    return _save(fig, path)


def fig_clearance(records: dict[str, Record], path: Path) -> Path:
    m = next(iter(records.values())).mission
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for name, rec in records.items():
        label = RUN_LABELS.get(name, name)
        if m.obstacles:
            line, = axes[0].plot(rec.time, rec.obstacle_clearance.min(axis=1), lw=1, label=label)
            _mark_closest(axes[0], rec.time, rec.obstacle_clearance.min(axis=1), line.get_color())
        line, = axes[1].plot(rec.time, rec.separation.min(axis=1), lw=1, label=label)
        _mark_closest(axes[1], rec.time, rec.separation.min(axis=1), line.get_color())
    axes[0].axhline(m.safety.margin_m, color="gray", ls="--", lw=1.2, label="barrier (radius + safety margin)")
    axes[0].axhline(0.0, color="black", lw=1.2, label="obstacle surface")
    axes[1].axhline(m.safety.min_separation_m + m.safety.margin_m, color="gray", ls="--", lw=1.2,
                    label="barrier (minimum separation + margin)")
    axes[1].axhline(m.safety.min_separation_m, color="black", lw=1.2, label="minimum separation")
    axes[0].set_ylabel("min clearance to an obstacle surface (m)")
    axes[1].set_ylabel("min vehicle separation (m)")
    axes[0].set_ylim(bottom=-0.5, top=max(10.0, m.safety.margin_m * 4))
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Clearance and separation, every configuration")
    fig.tight_layout()
    return _save(fig, path)


def _mark_closest(ax, time: np.ndarray, series: np.ndarray, color) -> None:
    """A marker where a run came closest, with its value."""
    if not np.isfinite(series).any():
        return
    k = int(np.nanargmin(series))
    ax.plot(time[k], series[k], "v", color=color, ms=7)
    ax.annotate(f"{series[k]:.2f} m", (time[k], series[k]), textcoords="offset points", xytext=(4, -12),
                fontsize=7, color=color)


def fig_swarm(rec: Record, path: Path, title: str) -> Path:
    """Fleet-wide series of a large fleet: nearest-neighbour distance, obstacle clearance and slot error."""
    m = rec.mission
    window = avoidance_window(rec)
    sep = rec.separation
    fig, axes = plt.subplots(3, 1, figsize=(13, 9), sharex=True)
    ax = axes[0]
    ax.fill_between(rec.time, *np.percentile(sep, [10, 90], axis=1), color="tab:blue", alpha=0.2,
                    label="10-90 % of the followers")
    ax.plot(rec.time, np.median(sep, axis=1), color="tab:blue", lw=1, label="median")
    ax.plot(rec.time, sep.min(axis=1), color="black", lw=1.2, label="closest pair")
    ax.axhline(m.safety.min_separation_m + m.safety.margin_m, color="gray", ls=":", label="pair barrier (+ margin)")
    ax.axhline(m.safety.min_separation_m, color="tab:red", lw=1.2, label="minimum separation")
    k = int(np.argmin(sep.min(axis=1)))
    ax.annotate(f"{sep[k].min():.2f} m at t = {rec.time[k]:.1f} s", (rec.time[k], sep[k].min()),
                xytext=(0, -14), textcoords="offset points", ha="center", fontsize=8)
    ax.set_ylim(0, max(np.nanpercentile(sep, 99) * 1.15, 2 * m.safety.min_separation_m))
    ax.set_ylabel("distance to the nearest\nother follower (m)")
    if m.obstacles:
        clear = rec.obstacle_clearance.min(axis=1)
        axes[1].plot(rec.time, clear, color="black", lw=1.2, label="closest follower")
        axes[1].axhline(m.safety.margin_m, color="gray", ls=":", label="barrier (safety margin)")
        axes[1].axhline(0.0, color="tab:red", lw=1.2, label="obstacle surface")
        axes[1].set_ylim(-1.0, max(4 * m.safety.margin_m, 10.0))
    axes[1].set_ylabel("clearance to the nearest\nobstacle surface (m)")
    err = np.linalg.norm(rec.slot_error, axis=2)
    axes[2].plot(rec.time, err.max(axis=1), color="black", lw=1.2, label="largest")
    axes[2].plot(rec.time, err.mean(axis=1), color="tab:blue", lw=1, label="mean")
    axes[2].axhline(m.metrics.convergence_tolerance_m, color="gray", ls=":", label="convergence tolerance")
    axes[2].set_ylabel("slot error (m)")
    for ax in axes:
        if window:
            ax.axvspan(*window, color="tab:orange", alpha=0.08, label="avoidance window")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"{title}: {len(rec.names)} followers")
    fig.tight_layout()
    return _save(fig, path)


def figures(records: dict[str, Record], folder: Path, workers: int | None = None) -> list[Path]:
    """Every figure the records allow, as PNGs in ``folder``.

    They render in up to ``workers`` forked processes (default: one per
    core, at most :data:`FIGURE_WORKERS`), each figure by itself, so the
    files are the same as rendered one after the other.
    """
    folder.mkdir(parents=True, exist_ok=True)
    return _render(_figure_jobs(records, folder), FIGURE_WORKERS if workers is None else workers)


def _figure_jobs(records: dict[str, Record], folder: Path) -> list[tuple]:
    """(function, arguments) of every figure, in the report's order."""
    main = records.get("cbf_ido") or next(iter(records.values()))
    out = [(fig_ido_bounds, main, folder / "fig04_ido_bounds.png"),
           (fig_ido_vs_eso, main, folder / "fig05_ido_vs_eso.png", main.mission.observer.eso.bandwidth_radps)]
    if "apf_ido" in records:
        out.append((fig_3d, records["apf_ido"], folder / "fig06_3d_apf.png",
                    "Fig. 6: APF formation obstacle avoidance"))
    if "cbf_ido" in records:
        out.append((fig_3d, records["cbf_ido"], folder / "fig07_3d_cbf.png",
                    "Fig. 7: CBF formation obstacle avoidance"))
    if "robust_ido" in records and len(records) > 1:
        out.append((fig_3d, records["robust_ido"], folder / "fig15_3d_robust.png",
                    "Robust barrier filter on the command, with the IDO"))
    if "cbf_ido" in records or "apf_ido" in records:
        n = len(main.names)
        plots = [(number, index) for number, index in ((8, 2), (9, 3)) if index < n]
        trapped = main.mission.metrics.trapped_vehicle
        if trapped is not None and main.mission.index_of(trapped) not in {i for _, i in plots}:
            plots.append((13, main.mission.index_of(trapped)))  # the follower whose slot is beside an obstacle
        for number, index in plots:
            out.append((fig_tracking, records, index, folder / f"fig{number:02d}_{main.names[index]}_tracking.png",
                        number))
    out.append((fig_positions, main, folder / "fig10_positions.png"))
    out.append((fig_flight_path, main, folder / "fig11_chi_gamma_v.png"))
    out.append((fig_clearance, records, folder / "fig12_clearance.png"))
    if len(main.names) > LARGE_FLEET:
        out.append((fig_swarm, main, folder / "fig14_swarm.png", "Fig. 14: separation, clearance and slot error, "
                    f"{RUN_LABELS.get(main.config.name, main.config.name)}"))
    return out


FIGURE_WORKERS = WORKERS
"""Processes that render figures at once."""
_JOBS: list[tuple] = []
"""The figures being rendered, inherited by the forked workers (so the records are not pickled)."""


def _render(jobs: list[tuple], workers: int) -> list[Path]:
    """Run the figure jobs, in forked processes when there are several cores; the paths in job order."""
    global _JOBS
    workers = min(workers, len(jobs))
    if workers < 2 or not can_fork():
        return [job[0](*job[1:]) for job in jobs]
    _JOBS = jobs
    try:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            return list(pool.map(_render_one, range(len(jobs))))
    finally:
        _JOBS = []


def _render_one(index: int) -> Path:
    job = _JOBS[index]
    return job[0](*job[1:])


# -- tables and report --------------------------------------------------------------------
def _is_paper(metrics: dict) -> bool:
    """Only the paper's own scenario is compared with its printed numbers."""
    return metrics["mission"] == "paper"


def _table_vehicles(metrics: dict) -> list[str]:
    names = list(next(iter(metrics["runs"].values()))["followers"])
    return names[2:4] if len(names) >= 4 else names


def tables_md(metrics: dict) -> str:
    names = _table_vehicles(metrics)
    cols = [f"e_{n}{a}" for n in names for a in AXES]
    paper_layout = len(names) == 2 and _is_paper(metrics)
    lines = ["# Tables 3 and 4: tracking error during obstacle avoidance", ""]
    runs = metrics["runs"]
    window = next(iter(runs.values()))["avoidance_window_s"]
    for title, key, printed in (("Table 3. Average MAE of three-axis position (m)", "tracking_mae", PRINTED_MAE),
                                ("Table 4. Average RMSE of three-axis position (m)", "tracking_rmse", PRINTED_RMSE)):
        lines += [f"## {title}", "", "| Method | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
        for method in ("cbf", "apf"):
            run = runs.get(f"{method}_ido")
            if paper_layout:
                lines.append(f"| {method.upper()} (paper, printed) | " + " | ".join(f"{x:.2f}" for x in printed[method]) + " |")
            if run is not None:
                vals = [x for n in names for x in run["followers"][n][key]]
                lines.append(f"| {method.upper()} (ours, {method}_ido) | " + " | ".join(f"{x:.2f}" for x in vals) + " |")
        lines.append("")
    lines += [
        "## Definitions", "",
        f"- Error: `{DEFINITIONS['tracking_mae'].split(';')[1].strip()}`, per axis.",
        f"- Window: {window[0]:.2f} s to {window[1]:.2f} s. {DEFINITIONS['avoidance_window_s']}." if window
        else "- Window: the whole flight (no slot comes near an obstacle).",
        "- MAE is the mean absolute error over the window's samples; RMSE the root mean square.",
        "- Both methods use the IDO (runs `cbf_ido` and `apf_ido`); the paper does not say which observer its tables use.",
        "",
    ]
    return "\n".join(lines)


def _share(x, digits=1) -> str:
    """A fraction as a percentage; 'n/a (no truth)' where the vehicles sent no true disturbance."""
    return "n/a (no truth)" if x is None else f"{x:.{digits}%}"


def _fmt(x, digits=3):
    if x is None:
        return "n/a"
    if isinstance(x, list):
        return ", ".join(_fmt(v, digits) for v in x)
    return f"{x:.{digits}g}" if isinstance(x, float) else str(x)


def _link_lines(runs: dict) -> list[str]:
    out = []
    for name, run in runs.items():
        link = run.get("link")
        if not link:
            continue
        text = f"`{name}` flew over MAVLink, {link['mode']}, on {', '.join(f'`{c}`' for c in link['connections'])}"
        if link.get("packets_logged") is not None:
            text += f"; {link['packets_logged']} packets logged in `{name}.tlog` during the flight"
        delay = link.get("setpoint_delay_ms")
        if delay:
            text += (f"; set-points left {delay['p50']:.2f} ms (median), {delay['p99']:.2f} ms (p99), "
                     f"{delay['max']:.2f} ms (max) after the samples they answer; "
                     f"{link['samples_skipped']} vehicle samples skipped")
        if link.get("vehicles_lost"):
            text += f"; lost: {', '.join(link['vehicles_lost'])}"
        if link.get("signed"):
            text += "; MAVLink 2 signed"
        if link.get("rejected_packets"):
            text += "; refused: " + ", ".join(f"{n} {why}" for why, n in link["rejected_packets"].items())
        out.append(f"- {text}.")
    return (["## The link", ""] + out + [""]) if out else []


def report_md(metrics: dict, figures_: list[Path], tables: str, mission_file: str) -> str:
    runs = metrics["runs"]
    lines = [f"# Reproduction report: `{metrics['mission']}`", "",
             f"Mission file: `{mission_file}`.  Generated by formation-gcs {metrics['generated_by']}.", ""]
    if not metrics.get("complete", True):
        lines += ["**This report is incomplete: the runs were interrupted.**", ""]
    lines += ["## Summary", "",
              "| Run | collisions | min barrier (m) | min clearance (m) | min separation (m) | IDO coverage | converged (s) | final slot error (m) | QP relaxed steps |",
              "|---|---|---|---|---|---|---|---|---|"]
    for name, run in runs.items():
        s = run["summary"]
        qp = run["qp"]
        relaxed = s.get("relaxed_steps", 0) if name.startswith("robust") else (qp["infeasible_steps"] if qp else "n/a (APF)")
        lines.append(f"| {RUN_LABELS.get(name, name)} | {s['collisions']} | {_fmt(s.get('min_barrier_m'))} | "
                     f"{_fmt(s['min_clearance_m'])} | "
                     f"{_fmt(s['min_separation_m'])} | {_share(s['ido_coverage_min'])} | {_fmt(s['formation_converged_s'])} | "
                     f"{_fmt(s['final_slot_error_max_m'])} | {relaxed} |")
    lines.append("")
    lines += _safety_lines(runs)
    lines += _link_lines(runs)
    base = runs.get("cbf_ido") or next(iter(runs.values()))
    lines += ["## Disturbance estimation (same flight, `cbf_ido`)", "",
              "| Follower | IDO coverage x, y, z | IDO midpoint RMSE x, y, z | ESO RMSE x, y, z |", "|---|---|---|---|"]
    for fname, f in base["followers"].items():
        lines.append(f"| {fname} | {_fmt(f['ido_coverage'])} | {_fmt(f['estimator_rmse']['ido'])} | "
                     f"{_fmt(f['estimator_rmse']['eso'])} |")
    lines += ["", "## Input envelope the scheme demands (`cbf_ido`)", "",
              "| Follower | max bank (deg) | load factor min .. max | u_x min .. max | min speed (m/s) | samples saturated | samples below stall |",
              "|---|---|---|---|---|---|---|"]
    for fname, f in base["followers"].items():
        e = f["input_envelope"]
        lines.append(f"| {fname} | {_fmt(e['max_bank_deg'])} | {_fmt(e['min_load_factor'])} .. {_fmt(e['max_load_factor'])} | "
                     f"{_fmt(e['u_x_min'])} .. {_fmt(e['u_x_max'])} | {_fmt(e['min_speed_mps'])} | {e['samples_saturated']} | "
                     f"{e['samples_below_stall']} |")
    trapped = metrics.get("trapped_vehicle")
    if trapped:
        lines += ["", "## Goal non-reachability", "",
                  f"The slot of {trapped['name']} lies next to an obstacle.  Final slot error: "
                  + ", ".join(f"{RUN_LABELS.get(k, k)} {v:.3f} m" for k, v in trapped["final_slot_error_m"].items()) + "."]
    lines += _slot_warning_lines(metrics.get("slot_warnings") or [])
    lines += ["", tables.replace("# Tables 3 and 4", "## Tables 3 and 4", 1).replace("\n## ", "\n### "), "",
              "## Where we differ from the paper, and why", ""]
    lines += differences(metrics)
    lines += ["", "## Figures", ""]
    for p in figures_:
        lines += [f"![{p.stem}](figures/{p.name})", ""]
    events = [(name, e) for name, run in runs.items() for e in run["events"]]
    if events:
        lines += ["## Events", ""] + [f"- `{name}`: {e}" for name, e in events[:50]]
        if len(events) > 50:
            lines.append(f"- ... and {len(events) - 50} more in metrics.json")
    return "\n".join(lines) + "\n"


def _safety_lines(runs: dict) -> list[str]:
    """What the barriers did: the smallest value, where, and whether the guarantee held or why not."""
    out = []
    for name, run in runs.items():
        s = run["summary"]
        value, at = s.get("min_barrier_m"), s.get("min_barrier_at")
        if value is None:
            continue
        where = f" ({at['pair']} at t = {at['time_s']:.2f} s, on the {s['barrier_measured_on']})" if at else ""
        text = f"`{name}`: smallest barrier value {value:.3f} m{where}"
        if name.startswith("robust"):
            if s.get("relaxed_steps"):
                causes = ", ".join(f"{n} {kind}" for kind, n in s["relaxed_by_cause"].items())
                text += (f"; the QP was infeasible on {_steps(s['relaxed_steps'])} ({causes}), which the events "
                         "list one by one: there the guarantee does not hold")
            elif not s.get("departure_steps"):
                text += "; the QP was feasible on every step, so every barrier held by construction"
            else:
                text += "; the QP was feasible on every step"
            if s.get("departure_steps"):
                text += (f"; on {_steps(s['departure_steps'])} the input applied strayed from what the filter took "
                         f"it to be by more than the stated model error (up to {s['departure_max_g']:.3g} g: the "
                         "autopilot's lag): there the guarantee is not underpinned")
            text += f"; disturbance taken as {s['disturbance_bound']}"
        elif value < 0:
            text += f": {s['margin_used_m']:.3f} m inside the barrier, with no guarantee (the paper's chain)"
        out.append(f"- {text}.")
    return (["## Barriers", ""] + out + [""]) if out else []


SLOT_WARNINGS_SHOWN = 20
"""Slot warnings listed in report.md; metrics.json holds them all."""


def _slot_warning_lines(warnings: list[str]) -> list[str]:
    """The report's section on slots inside barriers (``gcs check``'s warnings); nothing without any."""
    if not warnings:
        return []
    lines = ["", "## Slots inside barriers", "",
             "These slots lie inside a barrier (`gcs check` warns about each): the safety filter holds the vehicle "
             "outside, so it could not be at its slot there.", ""]
    lines += [f"- {w}" for w in warnings[:SLOT_WARNINGS_SHOWN]]
    if len(warnings) > SLOT_WARNINGS_SHOWN:
        lines.append(f"- ... and {len(warnings) - SLOT_WARNINGS_SHOWN} more in metrics.json")
    return lines


def differences(metrics: dict) -> list[str]:
    """Plain statements of where our implementation and numbers depart from the paper."""
    runs = metrics["runs"]
    out = [
        "- **Model.** (7) is printed wrongly in four entries; we use `G = g [e_V, e_chi, e_gamma]`, never singular, "
        "and integrate the plant in Cartesian form because the scenario starts at rest, where (5) is singular. "
        "The allocation (47) uses `mu = atan2(u_y, u_z)`, `L = m g sqrt(u_y^2 + u_z^2)`.",
        "- **IDO.** None of the four printed designs (W, Q1..Q4) gives a Metzler H, so none guarantees the interval; "
        "`gcs check` rejects them.  We use Q = [[10,3,0],[1,10,0],[0,1,15]] with W from Lemma 2, `|W^-1 B| w*` in "
        "(15)-(16), and bounds from the parts of W (the printed (19)-(20) use the parts of W^-1, which fail).  "
        "The observer runs at the control period with an exact, order-preserving discretisation.",
        "- **CBF.** (41) as printed (`h_dot >= 0`) forbids approaching any obstacle; we use `h_dot >= -alpha h` "
        "and add the vehicle-pair barriers the paper claims but never writes.  A velocity-level barrier on a "
        "second-order plant leaks a little inside the barrier; the safety margin absorbs it.",
        "- **(43) without its slot pull.** The printed (43) has `-L_l^-1 z_l`, which pulls each vehicle to its slot "
        "whatever the safety filter decided; a slot inside or behind a barrier drags the vehicle through it.  Every "
        "run here flies (43) without it (the cascade still converges); docs/robust-filter.md gives what it changes "
        "on this mission, measured.",
        "- **The robust filter** (`robust_ido`, not in the paper) decides the input after (43) with barriers of "
        "relative degree two, the IDO's interval as the worst-case disturbance, the input limits as rows and a "
        "bound on what happens between samples; where its QP is feasible no barrier is crossed.",
    ]
    cbf, apf = runs.get("cbf_ido"), runs.get("apf_ido")
    if _is_paper(metrics):
        out.append("- **Leader.** The reference passes 3.6 m from obstacle 5's centre (radius 5), so the leader is virtual.")
        names = _table_vehicles(metrics)
        if cbf:
            ours = [x for n in names for x in cbf["followers"][n]["tracking_mae"]]
            ratio = [p / o for p, o in zip(PRINTED_MAE["cbf"], ours) if o > 0]
            out.append(f"- **Tables 3/4 do not reproduce.** Our CBF MAE is {min(ratio):.1f}x to {max(ratio):.1f}x "
                       "smaller than printed.  Several printed RMSE values equal the MAE exactly, which a time series "
                       "with any variation cannot give; we report our own numbers beside the printed ones.")
        if apf and cbf:
            mae = {k: np.mean([x for n in names for x in run["followers"][n]["tracking_mae"]])
                   for k, run in (("cbf", cbf), ("apf", apf))}
            verdict = "smaller" if mae["cbf"] < mae["apf"] else "not smaller"
            out.append(f"- **CBF against APF.** The paper reports clearly smaller errors for CBF.  Here the mean of "
                       f"our Table 3 row is {mae['cbf']:.2f} m for CBF and {mae['apf']:.2f} m for APF ({verdict} "
                       "for CBF); APF's gains are not printed, and ours (in the mission file) are tuned only so that "
                       "APF clears every obstacle.")
        if apf:
            fe = [f["final_slot_error_m"] for f in apf["followers"].values()]
            out.append(f"- **APF goal non-reachability.** With the printed geometry every final slot is far from "
                       f"obstacle 5, and APF ends within {max(fe):.3f} m of every slot; the paper's oscillation near "
                       "the target cannot happen.  `mission/apf-trap.yaml` places an obstacle beside a slot, where "
                       "it does happen.")
    if cbf:
        margin = metrics["safety"]["margin_m"]
        clearance = cbf["summary"]["min_clearance_m"]
        if clearance is not None and clearance < margin:
            out.append(f"- **The barrier leaks.** A velocity-level CBF on a second-order plant does not hold the "
                       f"margin strictly: `cbf_ido` came {margin - clearance:.2f} m inside the {margin:g} m margin "
                       f"(closest {clearance:.2f} m from a surface).")
        envelopes = [f["input_envelope"] for f in cbf["followers"].values()]
        saturated = sum(e["samples_saturated"] for e in envelopes)
        if saturated:
            share = saturated / (cbf["samples"] * len(envelopes))
            out.append(f"- **Saturation.** The vehicles' limits clipped the commands on {share:.0%} of samples in "
                       "`cbf_ido`; the paper's model has no limits.  The observers are fed the clipped input, so "
                       f"the IDO coverage stays {_share(cbf['summary']['ido_coverage_min'], 0)}.")
    trapped = metrics.get("trapped_vehicle")
    if apf and trapped:
        errs = trapped["final_slot_error_m"]
        out.append(f"- **APF goal non-reachability.** {trapped['name']}'s slot lies beside an obstacle: APF ends "
                   f"{errs.get('apf_ido', float('nan')):.2f} m from it, CBF {errs.get('cbf_ido', float('nan')):.3f} m.")
    if apf and apf["summary"]["collisions"]:
        out.append(f"- **APF collides.** {apf['summary']['collisions']} samples in collision, closest "
                   f"{apf['summary']['min_clearance_m']:.2f} m from a surface (negative: inside).  The push only "
                   "acts inside its influence distance and points straight back where a slot runs through an "
                   "obstacle; a vehicle that cannot brake or turn hard enough goes in.")
    return out
