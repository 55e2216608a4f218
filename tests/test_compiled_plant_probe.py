"""benchmarks/compiled_plant.py: the compiled-plant measurement needs numba, which formation-gcs does not install."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "compiled_plant.py"


def test_without_numba_it_says_so_in_one_line():
    hide = f"import runpy, sys; sys.modules['numba'] = None; runpy.run_path({str(SCRIPT)!r}, run_name='__main__')"
    run = subprocess.run([sys.executable, "-c", hide], capture_output=True, text=True, timeout=60)
    assert run.returncode == 1
    assert run.stderr.strip() == ("benchmarks/compiled_plant.py: needs numba (pip install numba); formation-gcs "
                                  "does not depend on it")
