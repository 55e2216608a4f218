"""The ground station's work per tick with the live page open in a browser and closed, in the same flights.

    python benchmarks/ui_timing.py [--flights 3] [--open 2] [--closed 2] [--mission mission/paper.yaml]

Each flight is ``gcs run MISSION --avoidance cbf --ui 127.0.0.1:0 --pace 1`` (the embedded emulator,
paced at real time), in a process of its own.  A headless Chromium, driven by Playwright (its
executable from GCS_CHROMIUM, else ``chromium`` on PATH), opens the flight's page for --open seconds
in every --open + --closed, so that the machine's other load falls alike on the ticks with the page
and on those without.  The figures are each run's ``metrics.json`` ``link.ui.tick_work_ms``: the
loop's own work per tick (read, compute, send, advance and the page's snapshot; not the pacing
wait), median and p99, with the page open and closed.  docs/ui.md's table comes from this script.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from gcs.ui.chromium import FLAGS, executable

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "mission" / "paper.yaml"
START_TIMEOUT_S = 60.0


def chromium() -> str:
    path = executable()
    if not Path(path).exists():
        sys.exit("ui_timing: no chromium (apt-get install chromium, or GCS_CHROMIUM=PATH)")
    return path


def flight(browser, mission: Path, folder: Path, open_s: float, closed_s: float) -> dict:
    """One paced flight with its page opened and closed in turn; its metrics.json run."""
    from playwright.sync_api import Error as PlaywrightError

    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    proc = subprocess.Popen([sys.executable, "-m", "gcs.cli", "run", str(mission), "--avoidance", "cbf",
                             "--out", str(folder / "out"), "--ui", "127.0.0.1:0", "--pace", "1"],
                            cwd=folder, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        url = None
        while url is None and proc.poll() is None and time.monotonic() < deadline:
            found = re.search(r"page is at (http://\S+)", "".join(lines))
            url = found.group(1) if found else None
            time.sleep(0.05)
        if url is None:
            raise RuntimeError("gcs printed no page URL:\n" + "".join(lines))
        deadline = time.monotonic() + 600.0
        while proc.poll() is None and time.monotonic() < deadline:
            page = browser.new_page()
            try:
                try:
                    page.goto(url)
                except PlaywrightError:  # the flight is over and its page's server gone
                    break
                until = time.monotonic() + open_s
                while proc.poll() is None and time.monotonic() < until:
                    time.sleep(0.05)
            finally:
                page.close()
            until = time.monotonic() + closed_s
            while proc.poll() is None and time.monotonic() < until:
                time.sleep(0.05)
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        reader.join(timeout=5)
    if code != 0:
        raise RuntimeError(f"gcs exited with status {code}:\n" + "".join(lines))
    (run,) = json.loads((folder / "out" / "metrics.json").read_text())["runs"].values()
    run["stderr_line"] = next((line.strip() for line in lines if "loop work per tick" in line), None)
    return run


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--flights", type=int, default=3)
    p.add_argument("--open", type=float, default=2.0, help="seconds the page is open in each turn (default 2)")
    p.add_argument("--closed", type=float, default=2.0, help="seconds it is closed in each turn (default 2)")
    p.add_argument("--mission", type=Path, default=PAPER)
    args = p.parse_args(argv)
    from playwright.sync_api import sync_playwright

    print(f"# {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; {args.mission.name}, "
          f"--avoidance cbf --pace 1; the page open {args.open:g} s in every {args.open + args.closed:g} s; "
          f"load average {os.getloadavg()[0]:.2f} at the start", flush=True)
    rows = []
    with sync_playwright() as pw, tempfile.TemporaryDirectory(prefix="ui-timing-") as tmp:
        browser = pw.chromium.launch(executable_path=chromium(), headless=True, args=FLAGS)
        try:
            for k in range(args.flights):
                folder = Path(tmp) / f"flight{k + 1}"
                folder.mkdir()
                run = flight(browser, args.mission, folder, args.open, args.closed)
                work = run["link"]["ui"]["tick_work_ms"]
                rows.append(work)
                print(f"  {run['stderr_line']}", flush=True)
                o, c = work["page_open"], work["page_closed"]
                print(f"flight {k + 1}: open {o['p50']:.2f} ms median, {o['p99']:.2f} p99 ({o['ticks']} ticks); "
                      f"closed {c['p50']:.2f} ms median, {c['p99']:.2f} p99 ({c['ticks']} ticks); "
                      f"open/closed {o['p50'] / c['p50']:.2f}", flush=True)
        finally:
            browser.close()
    print(f"# load average {os.getloadavg()[0]:.2f} at the end")
    print("\n| page | median tick work | p99 |\n|---|---|---|")
    for key, what in (("page_open", "open (Chromium drawing it)"), ("page_closed", "closed")):
        medians = ", ".join(f"{r[key]['p50']:.2f}" for r in rows)
        p99s = ", ".join(f"{r[key]['p99']:.2f}" for r in rows)
        print(f"| {what} | {medians} ms | {p99s} ms |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
