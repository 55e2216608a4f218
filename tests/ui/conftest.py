"""A headless Chromium for the page's tests: Debian's ``chromium``, driven by Playwright, one per module.

Without the browser (or Playwright) the tests that need it are skipped, and
say why; with ``GCS_REQUIRE_BROWSER=1`` (set by ``.ci/run``) or ``CI`` set
(as CI sets it) they fail instead.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gcs.ui.chromium import FLAGS
from gcs.ui.chromium import executable as chromium_executable

ROOT = Path(__file__).resolve().parents[2]


def _missing(reason: str):
    if os.environ.get("GCS_REQUIRE_BROWSER") == "1" or os.environ.get("CI", "").lower() in ("1", "true"):
        pytest.fail(f"the browser tests must run here (GCS_REQUIRE_BROWSER=1 or CI is set), but {reason}")
    pytest.skip(reason)


def pytest_collection_modifyitems(items):
    """Every test that drives the browser is marked ``browser``: ``-m "not browser"`` leaves them out."""
    for item in items:
        if {"browser", "chromium"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.browser)


@pytest.fixture(scope="module")
def chromium() -> str:
    """The path of the chromium to drive, once it and Playwright are known to be there (skip or fail if not)."""
    path = chromium_executable()
    if not Path(path).exists():
        _missing(f"no browser: {path} is missing (apt-get install chromium, or GCS_CHROMIUM=PATH)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        _missing("the playwright package is not installed (pip install -e '.[test]')")
    return path


@pytest.fixture(scope="module")
def browser(chromium, tmp_path_factory):
    """A Playwright browser context of chromium with a fresh user-data-dir; closed after the module."""
    from playwright.sync_api import sync_playwright

    path = chromium
    pw = sync_playwright().start()
    try:
        context = pw.chromium.launch_persistent_context(str(tmp_path_factory.mktemp("chromium-profile")),
                                                        executable_path=path, headless=True, args=FLAGS,
                                                        viewport={"width": 1400, "height": 900}, timeout=60_000)
    except Exception:
        pw.stop()
        raise
    yield context
    context.close()
    pw.stop()


class Gcs:
    """A ``gcs`` process whose stderr is read in the background; ``url`` is its page's once printed."""

    def __init__(self, *args: str, cwd: Path):
        env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
        self.proc = subprocess.Popen([sys.executable, "-m", "gcs.cli", *args], cwd=cwd, env=env, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line)

    @property
    def stderr(self) -> str:
        return "".join(self.lines)

    def url(self, timeout_s: float = 30.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = re.search(r"page is at (http://\S+)", self.stderr)
            if found:
                return found.group(1)
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"gcs printed no page URL:\n{self.stderr}")

    def wait(self, timeout_s: float = 90.0) -> int:
        try:
            code = self.proc.wait(timeout=timeout_s)
        finally:
            self.stop()
        self._reader.join(timeout=5)
        return code

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)


@pytest.fixture
def gcs_process():
    started = []

    def start(*args, cwd):
        g = Gcs(*args, cwd=cwd)
        started.append(g)
        return g
    yield start
    for g in started:
        g.stop()
