"""The figure driver renders in forked processes and gives the same files, in the same order, as one by one."""

from pathlib import Path

import matplotlib.pyplot as plt
import pytest

from gcs.results import report


def small_figure(path: Path, k: int) -> Path:
    fig, ax = plt.subplots(figsize=(2, 1.5))
    ax.plot([0, 1, 2], [k, k * k, -k], label=f"k={k}")
    ax.legend()
    return report._save(fig, path)


def failing_figure(path: Path) -> Path:
    raise ValueError(f"cannot draw {path.name}")


def test_parallel_figures_equal_serial_ones_in_order(tmp_path):
    serial = [(small_figure, tmp_path / "s" / f"f{k}.png", k) for k in range(5)]
    parallel = [(small_figure, tmp_path / "p" / f"f{k}.png", k) for k in range(5)]
    for jobs in (serial, parallel):
        jobs[0][1].parent.mkdir()
    assert report._render(serial, workers=1) == [job[1] for job in serial]
    assert report._render(parallel, workers=2) == [job[1] for job in parallel]
    for a, b in zip(serial, parallel):
        assert a[1].read_bytes() == b[1].read_bytes()


def test_a_failing_figure_fails_the_parallel_render(tmp_path):
    jobs = [(small_figure, tmp_path / "a.png", 1), (failing_figure, tmp_path / "b.png")]
    with pytest.raises(ValueError, match="cannot draw b.png"):
        report._render(jobs, workers=2)
