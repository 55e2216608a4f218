"""The live page of a paced emulator flight, in headless Chromium: markers, table, stale links, HOLD."""

from __future__ import annotations

import json
import re
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.flight import assemble
from gcs.flight.flights import fly_all
from gcs.link.enums import MAIN_AUTO, SUB_LOITER
from gcs.ui import report_html
from gcs.ui.command import serving
from gcs.ui.server import PageServer
from gcs.ui.snapshot import Publisher, scene
from mission import load_mission
from tests.conftest import MISSIONS, mission_variant, tlog_messages
from tests.ui.conftest import Gcs

FLIGHT_S = 7.0
OUTAGE_START_S, OUTAGE_S = 1.5, 3.0
"""Past the 3 s without a heartbeat after which the ground station counts a vehicle lost, and back in time for
PX4's HOLD on the lost link and the ground station's OFFBOARD afterwards to show (near 6 s)."""
NUMERIC = ("speed", "bank", "n", "barrier", "ido")
"""The table's columns of numbers (data-col of their cells)."""
SILENCED = 2
SAMPLE_JS = """() => ({
  t: parseFloat((document.getElementById('clock').textContent.match(/[-\\d.]+/) || ['NaN'])[0]),
  status: document.getElementById('status').textContent,
  markers: [...document.querySelectorAll('#top g.vehicle')].map(g => [+g.dataset.id, +g.dataset.x, +g.dataset.y]),
  rows: [...document.querySelectorAll('#vehicles tbody tr')].map(r => ({
    id: +r.dataset.id, stale: r.classList.contains('stale'),
    mode: r.querySelector('td.mode').textContent, armed: r.querySelector('td.armed').textContent,
    cells: Object.fromEntries([...r.querySelectorAll('td[data-col]')].map(td => [td.dataset.col, td.textContent]))})),
  events: [...document.querySelectorAll('#events li')].map(li => li.textContent),
})"""


def _listened(browser):
    """A new page, the URLs it requests and its console errors and uncaught exceptions, as they come."""
    page = browser.new_page()
    requests, errors = [], []
    page.on("request", lambda r: requests.append(r.url))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    return page, requests, errors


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
    page, requests, errors = _listened(browser)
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
        ended = page.evaluate(SAMPLE_JS)  # gcs has written its results and exited; the page stays open
    finally:
        page.close()
        gcs.stop()
    return {"samples": [s for s in samples if np.isfinite(s["t"])], "code": code, "refused": refused,
            "out": tmp / "out", "shot": shot, "stderr": gcs.stderr, "url": url, "requests": requests,
            "errors": errors, "ended": ended}


def test_the_flight_completes_with_the_page_open(watched):
    assert watched["code"] == 0, watched["stderr"]
    assert "loop work per tick" in watched["stderr"]


def test_metrics_json_holds_the_tick_timing_gcs_printed(watched):
    """The run's link.ui: the loop's work per tick with the page open and closed, the numbers of the line on stderr."""
    run = json.loads((watched["out"] / "metrics.json").read_text())["runs"]["cbf_ido"]
    ui = run["link"]["ui"]
    assert ui["pace"] == 1.0 and ui["snapshots"] >= 10 * FLIGHT_S
    work = ui["tick_work_ms"]
    assert work["page_open"]["ticks"] + work["page_closed"]["ticks"] == run["samples"] - 1  # all but the first
    assert work["page_open"]["ticks"] > 0.8 * run["samples"]  # the page opened as the flight began
    line = re.search(r"loop work per tick, median: ([\d.]+) ms with the page open \((\d+) ticks\)", watched["stderr"])
    assert line, watched["stderr"]
    assert work["page_open"]["p50"] == pytest.approx(float(line.group(1)), abs=0.006)
    assert work["page_open"]["ticks"] == int(line.group(2))
    assert 0 < work["page_open"]["p50"] <= work["page_open"]["p99"] <= work["page_open"]["max"]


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
    """Within 3.5 s of mission time, as the page's clock shows it (paced at real time, it is the wall clock's
    unless the machine is too slow to keep up)."""
    samples = watched["samples"]
    stale = [s for s in samples if any(r["stale"] for r in s["rows"])]
    assert stale, "no row turned stale"
    assert {r["id"] for s in stale for r in s["rows"] if r["stale"]} == {SILENCED}
    assert OUTAGE_START_S < stale[0]["t"] < OUTAGE_START_S + 3.5
    assert not any(r["stale"] for r in samples[-1]["rows"])  # back after the outage


def test_the_table_shows_numbers(watched):
    """Speed, bank, load factor, barrier distance and IDO width are finite numbers in every row, the silenced
    vehicle's too (the ground station keeps its last state while it hears nothing)."""
    flying = [s for s in watched["samples"] if s["rows"] and s["t"] > 0.5]
    assert len(flying) > 20
    for s in flying:
        for r in s["rows"]:
            values = [float(r["cells"][c]) for c in NUMERIC]  # "–" (no value) fails here
            assert np.isfinite(values).all(), (s["t"], r)


def test_the_event_log_shows_a_vehicle_lost_and_back_and_its_modes(watched):
    events = watched["ended"]["events"]
    lost = [e for e in events if f"(sysid {SILENCED}) lost: no heartbeat" in e]
    back = [e for e in events if f"(sysid {SILENCED}) is back: heartbeat received" in e]
    assert lost and back and events.index(lost[0]) < events.index(back[0]), events
    at = float(lost[0].split("s:")[0].removeprefix("t="))
    assert OUTAGE_START_S + 2.0 < at < OUTAGE_START_S + OUTAGE_S, events  # 3 s after its last heartbeat
    modes = [e.split("s: ", 1)[1] for e in events if f"UAV{SILENCED} mode " in e]
    assert modes[-2:] == [f"UAV{SILENCED} mode HOLD", f"UAV{SILENCED} mode OFFBOARD"], events


def test_a_view_only_page_refuses_hold(watched):
    assert watched["refused"] == 403
    assert not any("operator" in line for line in watched["samples"][-1]["events"])


def test_the_live_page_loads_nothing_from_elsewhere(watched):
    """Offline: every request the page made (its HTML, scripts, styles, the API and the WebSocket) went to the
    ground station's own server."""
    origin = watched["url"].rstrip("/")
    assert watched["requests"] and any(u.endswith(".js") for u in watched["requests"])
    assert all(u.startswith((origin, origin.replace("http://", "ws://"))) for u in watched["requests"]), \
        watched["requests"]


def test_the_page_says_the_flight_is_over_and_logs_no_error(watched):
    """The page is sent the last snapshot before its server stops, so it shows the flight over and does not try to
    reconnect to a server that is gone; nothing it loads fails and no script throws."""
    assert watched["ended"]["status"] == "flight over"
    assert watched["errors"] == []


def test_the_screenshot_shows_the_page(watched):
    assert watched["shot"] is not None and watched["shot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_hold_one_then_hold_all(browser, tmp_path):
    """With --ui-control: HOLD on one vehicle leaves it in HOLD while the others fly on; HOLD all then ends the
    flight as Ctrl-C does, every vehicle sent HOLD and accepting it."""
    mission = load_mission(mission_variant(tmp_path, "paper.yaml", run={"duration_s": 12.0}))
    flown, asked = {}, []
    with serving(mission, "cbf_ido", "127.0.0.1:0", pace=1.0, control=True) as live:
        flight = threading.Thread(target=lambda: flown.update(fly_all(
            mission, [assemble.Configuration("cbf", "ido")], tlog_dir=tmp_path, watch=live.watch)))
        flight.start()
        page = browser.new_page()
        try:
            page.on("dialog", lambda dialog: (asked.append((dialog.type, dialog.message)), dialog.accept()))
            page.goto(live.url)
            page.wait_for_function("document.querySelectorAll('#top g.vehicle').length === 4", timeout=20_000)
            clock = "parseFloat(document.getElementById('clock').textContent.slice(4))"
            page.wait_for_function(f"{clock} > 1", timeout=20_000)
            # a person's click: the button is pressed for a while, across several updates of the table
            box = page.locator("#vehicles tr[data-id='4'] button.hold-one").bounding_box()
            page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
            page.mouse.down()
            time.sleep(0.3)
            page.mouse.up()
            modes = "[...document.querySelectorAll('#vehicles td.mode')].map(td => td.textContent)"
            page.wait_for_function(f"{modes}[3] === 'HOLD'", timeout=10_000)
            held_at = page.evaluate(clock)
            # several re-engage intervals and heartbeats: a held vehicle is not asked back into OFFBOARD
            page.wait_for_function(f"{clock} > {held_at + 3.0}", timeout=20_000)
            after_one = page.evaluate(modes)
            page.click("#hold-all")
            flight.join(timeout=30)
        finally:
            page.close()
    assert not flight.is_alive()
    assert asked == [("confirm", "Send UAV4 (sysid 4) to HOLD?"),  # each HOLD was confirmed first
                     ("confirm", "Send every vehicle to HOLD and end the flight?")]
    assert after_one == ["OFFBOARD", "OFFBOARD", "OFFBOARD", "HOLD"]
    record = flown["cbf_ido"]
    assert not record.complete and record.time[-1] < 11.0  # ended there, as on Ctrl-C
    assert any("operator: HOLD all from the page" in e for e in record.events)
    assert any("operator: HOLD UAV4 (sysid 4) from the page" in e for e in record.events)
    held, pending = set(), set()  # every vehicle was sent HOLD, and accepted it (read back from the tlog)
    for m in tlog_messages(tmp_path / "cbf_ido.tlog"):
        if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_DO_SET_MODE \
                and (m.param2, m.param3) == (MAIN_AUTO, SUB_LOITER):
            pending.add(m.target_system)
        elif m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_DO_SET_MODE \
                and m.get_srcSystem() in pending and m.result == mavlink.MAV_RESULT_ACCEPTED:
            held.add(m.get_srcSystem())
    assert held == {1, 2, 3, 4}


def test_report_html_is_self_contained_and_interactive(watched, browser):
    """report.html opens offline: no request but its own file, no console error; the 3-D view rotates and toggles."""
    report = watched["out"] / "report.html"
    page, requests, errors = _listened(browser)
    try:
        page.goto(report.as_uri())
        page.wait_for_load_state("load")
        figures = page.evaluate("[...document.images].map(i => [i.src.slice(0, 22), i.naturalWidth])")
        tables = page.evaluate("document.querySelectorAll('table').length")
        canvas = "document.getElementById('view3d').toDataURL()"
        before = page.evaluate(canvas)
        box = page.locator("#view3d").bounding_box()
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.mouse.down()
        page.mouse.move(box["x"] + box["width"] / 2 + 120, box["y"] + box["height"] / 2 + 40, steps=5)
        page.mouse.up()
        rotated = page.evaluate(canvas)
        page.mouse.wheel(0, -300)  # zoom in
        zoomed = page.evaluate(canvas)
        page.screenshot(path=str(watched["out"].parent / "report.png"), full_page=False)
        page.locator("#runs3d input").first.uncheck()
        hidden = page.evaluate(canvas)
    finally:
        page.close()
    assert errors == []
    assert requests == [report.as_uri()]
    assert figures and all(src.startswith("data:image/png;base64") and width > 0 for src, width in figures)
    markdown = (watched["out"] / "report.md").read_text()
    assert tables == markdown.count("\n|---")
    assert len({before, rotated, zoomed, hidden}) == 4


PIXELS = """(rgb) => {  // pixels of the 3-D view within a small distance of the colour rgb
  const c = document.getElementById('view3d'), d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  let n = 0;
  for (let i = 0; i < d.length; i += 4)
    if (d[i + 3] > 0 && Math.abs(d[i] - rgb[0]) + Math.abs(d[i + 1] - rgb[1]) + Math.abs(d[i + 2] - rgb[2]) < 40) n++;
  return n;
}"""
FIRST_RUN, SECOND_RUN, BARRIER = (30, 136, 229), (67, 160, 71), (229, 57, 53)
"""view3d.js's colours of the first two runs, and of the barrier rings, which no run shares."""


def test_report_html_toggles_one_run_of_two(browser, tmp_path):
    """A report of two runs: hiding either leaves the other drawn."""
    mission = load_mission(mission_variant(tmp_path, "paper.yaml", run={"duration_s": 4.0}))
    records = fly_all(mission, [assemble.Configuration("cbf", "ido"), assemble.Configuration("apf", "ido")])
    report = tmp_path / "report.html"
    report.write_text(report_html.document("# Two runs\n\n| run |\n|---|\n| cbf_ido |\n| apf_ido |\n", tmp_path,
                                           "two runs", report_html.trajectories(records, mission)))
    page = browser.new_page()
    try:
        page.goto(report.as_uri())
        page.wait_for_load_state("load")
        boxes = page.locator("#runs3d input")
        assert [boxes.nth(i).get_attribute("data-run") for i in range(boxes.count())] == ["cbf_ido", "apf_ido"]
        look = lambda: [page.evaluate(PIXELS, list(rgb)) for rgb in (FIRST_RUN, SECOND_RUN)]  # noqa: E731
        both = look()
        rings = page.evaluate(PIXELS, list(BARRIER))
        boxes.nth(0).uncheck()
        second_only = look()
        boxes.nth(1).uncheck()
        neither = look()
        boxes.nth(0).check()
        first_only = look()
    finally:
        page.close()
    # the first run's colour only while it is shown (the second, drawn over it, hides most of it when both are)
    assert neither[0] == 0 and second_only[0] == 0 and both[0] > 0 and first_only[0] > 0
    # the second run alone is still drawn, about as many pixels as the first alone; without it its colour is gone
    assert second_only[1] > 0.5 * first_only[0] and neither == [0, 0] and first_only[1] == 0
    assert rings > 0  # the barrier rings are drawn, in a colour of their own


def test_replay_shows_the_recorded_flight_with_pause_and_seek(watched, browser, tmp_path):
    mission = next(watched["out"].parent.glob("*.yaml"))
    gcs = Gcs("replay", str(watched["out"] / "cbf_ido.tlog"), "--mission", str(mission), "--ui", "127.0.0.1:0",
              "--speed", "2", cwd=tmp_path)
    page = browser.new_page()
    try:
        page.goto(gcs.url())
        page.wait_for_function("document.querySelectorAll('#top g.vehicle').length === 4", timeout=20_000)
        clock = "parseFloat(document.getElementById('clock').textContent.slice(4))"
        page.wait_for_function(f"{clock} > 0.5", timeout=10_000)
        drawn = page.evaluate("['circle.obstacle', 'circle.barrier', 'circle.slot', 'rect.leader']"
                              ".map(q => document.querySelectorAll('#top ' + q).length)")
        page.click("#play")  # pause
        page.wait_for_function("document.getElementById('play').textContent === 'Play'", timeout=5_000)
        paused = page.evaluate(clock)
        time.sleep(0.5)
        assert page.evaluate(clock) == paused
        seek = page.locator("#seek")
        seek.evaluate("(s, t) => { s.value = t; s.dispatchEvent(new Event('change')); }",
                      OUTAGE_START_S + 1.5)
        page.wait_for_function(f"Math.abs({clock} - {OUTAGE_START_S + 1.5}) < 0.06", timeout=5_000)
        stale = page.evaluate("[...document.querySelectorAll('#vehicles tbody tr.stale')].map(r => +r.dataset.id)")
        modes = page.evaluate("[...document.querySelectorAll('#vehicles td.mode')].map(td => td.textContent)")
        page.screenshot(path=str(tmp_path / "replay.png"))
    finally:
        page.close()
        gcs.stop()
    # the mission's obstacles with their barriers, each vehicle's slot and the leader's reference
    assert drawn == [len(load_mission(mission).obstacles)] * 2 + [4, 1]
    assert stale == [SILENCED]  # the outage, read back from the tlog
    assert modes == ["OFFBOARD"] * 4


def _row(sysid: int, pos, **kw) -> dict:
    """A table row as :class:`gcs.ui.snapshot.FlightView` publishes it: an ordinary vehicle unless ``kw`` says."""
    row = {"id": sysid, "name": f"UAV{sysid}", "mode": "OFFBOARD", "armed": True, "lost": False, "link_age_s": 0.02,
           "stale": False, "pos": pos, "slot": [p + 1.0 for p in pos], "heading": 0.8, "speed": 16.0,
           "stalled": False, "bank_deg": 12.0, "load_factor": 1.02, "barrier_m": 20.0, "ido_width": 0.5,
           "relaxed": 0}
    return {**row, **kw}


CRAFTED = {"t": 12.0, "leader": [40.0, 40.0, 40.0], "flying": True, "vehicles": [
    _row(1, [40.0, 43.0, 45.0]),
    _row(2, [40.0, 37.0, 45.0], speed=8.5, stalled=True),
    _row(3, [40.0, 43.0, 35.0], relaxed=3, barrier_m=-0.4),
    _row(4, [38.0, 36.0, 35.0], stale=True, lost=True, link_age_s=3.4, bank_deg=None, load_factor=None,
         ido_width=None),
]}
"""Four vehicles: as they should be, below its stall speed, inside a barrier with relaxed steps, and lost."""
CELL = """([id, col]) => {
  const td = document.querySelector(`#vehicles tr[data-id='${id}'] td[data-col='${col}']`);
  return [td.textContent, td.className, getComputedStyle(td).backgroundColor];
}"""
TOP = """() => ({r: [...document.querySelectorAll('#top circle.obstacle')].map(c => +c.getAttribute('r')),
  markers: [...document.querySelectorAll('#top g.vehicle')].map(g => g.getAttribute('transform'))})"""


@pytest.fixture
def crafted_page(browser):
    """The page over one published state and no flight: what it draws for a state is all that can change."""
    publisher = Publisher(scene(load_mission(MISSIONS / "paper.yaml"), "cbf_ido", control=False))
    publisher.publish(CRAFTED, ["t=12.00s: crafted"])
    server = PageServer(publisher, "127.0.0.1:0")
    page = browser.new_page()
    try:
        page.goto(server.start())
        page.wait_for_function("document.querySelectorAll('#vehicles tbody tr').length === 4", timeout=10_000)
        yield page
    finally:
        page.close()
        server.stop()


def test_the_table_highlights_stall_barrier_relaxed_stale_and_lost(crafted_page):
    cell = lambda sysid, col: crafted_page.evaluate(CELL, [sysid, col])  # noqa: E731
    white = cell(1, "speed")[2]
    assert cell(1, "speed")[:2] == ["16.0", "speed"] and cell(1, "relaxed")[:2] == ["0", "relaxed"]
    assert cell(1, "barrier")[:2] == ["20.0", "barrier"] and cell(2, "relaxed")[2] == white
    assert cell(2, "speed") == ["8.5", "stall", "rgb(255, 171, 145)"]  # red: below the stall speed
    assert cell(3, "barrier") == ["-0.4", "hot", "rgb(255, 245, 157)"]  # yellow: inside a barrier
    assert cell(3, "relaxed") == ["3", "hot", "rgb(255, 245, 157)"]  # yellow: relaxed steps
    assert [cell(4, c)[0] for c in ("bank", "n", "ido")] == ["–"] * 3  # no value: a dash, never NaN
    classes = crafted_page.evaluate("[...document.querySelectorAll('#vehicles tbody tr')].map(r => r.className)")
    assert classes == ["", "", "", "stale lost"]
    assert cell(4, "name")[2] == "rgb(255, 205, 210)"  # pink: lost (orange when only stale)
    assert cell(3, "name")[2] == white
    # on the map a stale vehicle is hollow, outlined in its own colour; the others filled with theirs
    markers = crafted_page.evaluate("[...document.querySelectorAll('#top g.vehicle path')].map(p => "
                                    "[p.getAttribute('fill'), p.getAttribute('stroke')])")
    colours = ["#1e88e5", "#43a047", "#fb8c00", "#8e24aa"]
    assert markers == [[c, "#000"] for c in colours[:3]] + [["#fff", colours[3]]]


def test_the_top_view_zooms_with_the_wheel_and_pans_with_a_drag(crafted_page):
    box = crafted_page.locator("#top").bounding_box()
    crafted_page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    fitted = crafted_page.evaluate(TOP)
    crafted_page.mouse.wheel(0, -300)  # zoom in: the scale grows by exp(0.3)
    crafted_page.wait_for_function(f"+document.querySelector('#top circle.obstacle').getAttribute('r') "
                                   f"> {fitted['r'][0] * 1.2}", timeout=5_000)
    zoomed = crafted_page.evaluate(TOP)
    np.testing.assert_allclose(np.array(zoomed["r"]) / fitted["r"], np.exp(0.3), rtol=1e-3)
    assert all(a != b for a, b in zip(zoomed["markers"], fitted["markers"]))
    crafted_page.mouse.down()
    crafted_page.mouse.move(box["x"] + box["width"] / 2 + 60, box["y"] + box["height"] / 2 + 30, steps=3)
    crafted_page.mouse.up()
    panned = crafted_page.evaluate(TOP)
    assert panned["r"] == zoomed["r"] and all(a != b for a, b in zip(panned["markers"], zoomed["markers"]))
    crafted_page.dblclick("#top")  # fit the whole mission again
    assert crafted_page.evaluate(TOP) == fitted
