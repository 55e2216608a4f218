"""Plot the robust filter beside the velocity filter from a ``gcs bench --json`` document.

One panel per obstacle count M: the median call of each filter against the
fleet size N (log-log), the bars from p10 to p90, the 15 ms line of the
N = 1000 target.

    gcs bench --only control --json > bench.json
    python benchmarks/robust_plot.py bench.json docs/performance-robust.png
"""

from __future__ import annotations

import argparse
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from gcs.bench.robust_step import TARGET_MS_AT_1000  # noqa: E402


def plot(doc: dict, out: str) -> None:
    rows = doc["robust_filter"]
    counts = sorted({r["obstacles"] for r in rows})
    fig, axes = plt.subplots(1, len(counts), figsize=(4.2 * len(counts), 3.8), sharey=True, squeeze=False)
    for ax, m in zip(axes[0], counts):
        mine = sorted((r for r in rows if r["obstacles"] == m), key=lambda r: r["vehicles"])
        n = [r["vehicles"] for r in mine]
        for key, label, colour in (("velocity_filter", "velocity filter (CBFSafetyFilter)", "tab:blue"),
                                   ("robust_filter", "robust filter on u", "tab:red")):
            med = [r[f"{key}_median_ms"] for r in mine]
            err = [[a - r[f"{key}_p10_ms"] for a, r in zip(med, mine)],
                   [r[f"{key}_p90_ms"] - a for a, r in zip(med, mine)]]
            ax.errorbar(n, med, yerr=err, marker="o", capsize=3, label=label, color=colour)
        ax.axhline(TARGET_MS_AT_1000, color="grey", ls="--", lw=1)
        ax.text(n[0], TARGET_MS_AT_1000 * 1.1, f"{TARGET_MS_AT_1000:g} ms", color="grey", fontsize=8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("vehicles N")
        ax.set_title(f"M = {m} obstacles")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("filter call, ms (median, p10..p90)")
    axes[0][0].legend(fontsize=8, loc="upper left")
    fig.suptitle("One control period in a closed-loop flight among obstacles (gcs bench)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bench_json")
    p.add_argument("png")
    args = p.parse_args(argv)
    try:
        with open(args.bench_json) as fh:
            doc = json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        print(f"{args.bench_json}: {exc}", file=sys.stderr)
        return 2
    if "robust_filter" not in doc:
        print(f"{args.bench_json}: robust_filter: missing (run gcs bench with its control part)", file=sys.stderr)
        return 2
    plot(doc, args.png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
