"""Where the headless Chromium that drives the page is, and how it is started (the browser tests, and
``benchmarks/ui_timing.py``): Debian's ``chromium`` unless ``GCS_CHROMIUM`` names another."""

from __future__ import annotations

import os
import shutil

DEFAULT = "/usr/bin/chromium"
"""Debian's chromium, where ``.ci/run`` installs it."""
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
"""Without these chromium hangs on look-ups on a machine without a network."""


def executable() -> str:
    """``GCS_CHROMIUM``, else ``chromium`` on PATH, else :data:`DEFAULT` (which may not exist: check)."""
    return os.environ.get("GCS_CHROMIUM") or shutil.which("chromium") or DEFAULT
