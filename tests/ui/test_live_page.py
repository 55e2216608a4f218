"""The live page of a paced emulator flight, in headless Chromium: markers, table, stale links, HOLD."""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.link.enums import MAIN_AUTO, SUB_LOITER
from tests.conftest import mission_variant, tlog_messages
from tests.ui.conftest import Gcs

FLIGHT_S = 6.0
OUTAGE_START_S, OUTAGE_S = 2.0, 2.5
SILENCED = 2
SAMPLE_JS = """() => ({
  t: parseFloat((document.getElementById('clock').textContent.match(/[-\\d.]+/) || ['NaN'])[0]),
  status: document.getElementById('status').textContent,
  markers: [...document.querySelectorAll('#top g.vehicle')].map(g => [+g.dataset.id, +g.dataset.x, +g.dataset.y]),
  rows: [...document.querySelectorAll('#vehicles tbody tr')].map(r => ({
    id: +r.dataset.id, stale: r.classList.contains('stale'),
    mode: r.querySelector('td.mode').textContent, armed: r.querySelector('td.armed').textContent})),
  events: [...document.querySelectorAll('#events li')].map(li => li.textContent),
  errors: window.__errors || [],
})"""


def _post(url: str, body: dict) -> int:
    req = urllib.request.Request(url, data=json.dumps(body).encode(), headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


@pytest.fixture(scope="module")
def watched(browser, tmp_path_factory):
    """A paced, view-only flight with vehicle 2's link cut for a while, sampled from the page every 100 ms."""
    tmp = tmp_path_factory.mktemp("live")
    path = mission_variant(tmp, "paper.yaml", run={"duration_s": FLIGHT_S})
    gcs = Gcs("run", str(path), "--avoidance", "cbf", "--out", str(tmp / "out"), "--ui", "127.0.0.1:0",
              "--pace", "1", "--outage", f"{SILENCED}:{OUTAGE_START_S}:{OUTAGE_S}", cwd=tmp)
    page = browser.new_page()
    try:
        url = gcs.url()
        refused = _post(url + "api/hold", {"vehicle": "all"})
        page.goto(url)
        samples, shot = [], None
        deadline = time.monotonic() + 60
        while gcs.proc.poll() is None and time.monotonic() < deadline:
            s = page.evaluate(SAMPLE_JS)
            s["wall"] = time.monotonic()
            samples.append(s)
            if shot is None and s["t"] >= OUTAGE_START_S + 1.5:
                shot = tmp / "live.png"
                page.screenshot(path=str(shot))
            time.sleep(0.1)
        code = gcs.wait()
    finally:
        page.close()
        gcs.stop()
    return {"samples": [s for s in samples if np.isfinite(s["t"])], "code": code, "refused": refused,
            "out": tmp / "out", "shot": shot, "stderr": gcs.stderr}


def test_the_flight_completes_with_the_page_open(watched):
    assert watched["code"] == 0, watched["stderr"]
    assert "loop work per tick" in watched["stderr"]


def test_one_marker_per_vehicle_and_they_move(watched):
    flying = [s for s in watched["samples"] if s["markers"]]
    assert len(flying) > 20
    assert all(sorted(m[0] for m in s["markers"]) == [1, 2, 3, 4] for s in flying)
    first = {m[0]: np.array(m[1:]) for m in flying[0]["markers"]}
    last = {m[0]: np.array(m[1:]) for m in flying[-1]["markers"]}
    for sysid in (1, 3, 4):
        assert np.linalg.norm(last[sysid] - first[sysid]) > 1.0
    distinct_times = {s["t"] for s in flying}
    assert len(distinct_times) > 3 * FLIGHT_S  # updated several times a second


def test_the_table_shows_offboard_and_armed(watched):
    engaged = [s for s in watched["samples"] if s["rows"] and 0.5 < s["t"] < OUTAGE_START_S]
    assert engaged
    for s in engaged:
        assert [r["mode"] for r in s["rows"]] == ["OFFBOARD"] * 4
        assert [r["armed"] for r in s["rows"]] == ["armed"] * 4


def test_a_silenced_vehicle_turns_stale_within_3_5_s(watched):
    samples = watched["samples"]
    cut = next(s["wall"] for s in samples if s["t"] >= OUTAGE_START_S)
    stale = [s for s in samples if any(r["stale"] for r in s["rows"])]
    assert stale, "no row turned stale"
    assert {r["id"] for s in stale for r in s["rows"] if r["stale"]} == {SILENCED}
    assert stale[0]["wall"] - cut < 3.5
    assert not any(r["stale"] for r in samples[-1]["rows"])  # back after the outage


def test_a_view_only_page_refuses_hold(watched):
    assert watched["refused"] == 403
    assert not any("operator" in line for line in watched["samples"][-1]["events"])


def test_the_screenshot_shows_the_page(watched):
    assert watched["shot"] is not None and watched["shot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_hold_all_holds_every_vehicle(browser, tmp_path):
    path = mission_variant(tmp_path, "paper.yaml", run={"duration_s": 10.0})
    gcs = Gcs("run", str(path), "--avoidance", "cbf", "--out", str(tmp_path / "out"), "--ui", "127.0.0.1:0",
              "--pace", "1", "--ui-control", cwd=tmp_path)
    page = browser.new_page()
    try:
        page.on("dialog", lambda dialog: dialog.accept())
        page.goto(gcs.url())
        page.wait_for_function("document.querySelectorAll('#top g.vehicle').length === 4", timeout=20_000)
        page.wait_for_function("parseFloat(document.getElementById('clock').textContent.slice(4)) > 1", timeout=20_000)
        page.click("#hold-all")
        code = gcs.wait(timeout_s=60)
    finally:
        page.close()
        gcs.stop()
    assert code == 130, gcs.stderr  # the flight ends as on Ctrl-C
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert doc["complete"] is False
    held, pending = set(), set()  # every vehicle was sent HOLD, and accepted it (read back from the tlog)
    for m in tlog_messages(tmp_path / "out" / "cbf_ido.tlog"):
        if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_DO_SET_MODE \
                and (m.param2, m.param3) == (MAIN_AUTO, SUB_LOITER):
            pending.add(m.target_system)
        elif m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_DO_SET_MODE \
                and m.get_srcSystem() in pending and m.result == mavlink.MAV_RESULT_ACCEPTED:
            held.add(m.get_srcSystem())
    assert held == {1, 2, 3, 4}
    assert any("operator: HOLD all from the page" in e for e in doc["runs"]["cbf_ido"]["events"])
