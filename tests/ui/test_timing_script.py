"""benchmarks/ui_timing.py, which docs/ui.md's table of the loop's work with the page open and closed comes from."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from tests.conftest import mission_variant
from tests.ui.conftest import ROOT


def test_the_timing_script_reports_the_page_open_and_closed(chromium, tmp_path):
    """One short paced flight, its page opened for 0.6 s in every 0.9 s: the medians printed are gcs's own."""
    mission = mission_variant(tmp_path, "paper.yaml", run={"duration_s": 2.5})
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "ui_timing.py"), "--flights", "1", "--open", "0.6",
                          "--closed", "0.3", "--mission", str(mission)], cwd=tmp_path, capture_output=True, text=True,
                         timeout=180, env=dict(os.environ, GCS_CHROMIUM=chromium))
    assert run.returncode == 0, run.stderr
    gcs = re.search(r"gcs: loop work per tick, median: ([\d.]+) ms with the page open \((\d+) ticks\); "
                    r"([\d.]+) ms with the page closed \((\d+) ticks\)", run.stdout)
    assert gcs, run.stdout
    line = re.search(r"flight 1: open ([\d.]+) ms median, ([\d.]+) p99 \((\d+) ticks\); "
                     r"closed ([\d.]+) ms median, ([\d.]+) p99 \((\d+) ticks\)", run.stdout)
    assert line, run.stdout
    open_ms, _, open_ticks, closed_ms, _, closed_ticks = line.groups()
    assert (open_ticks, closed_ticks) == (gcs.group(2), gcs.group(4))
    assert int(open_ticks) > 10 and int(closed_ticks) > 10  # of 125
    assert abs(float(open_ms) - float(gcs.group(1))) <= 0.006 and abs(float(closed_ms) - float(gcs.group(3))) <= 0.006
    assert f"| open (Chromium drawing it) | {open_ms} ms |" in run.stdout
    assert f"| closed | {closed_ms} ms |" in run.stdout
