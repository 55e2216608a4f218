"""The bad-mission corpus through every command that takes a mission: `gcs check`, `gcs run`, `gcs compare`
and `plant-sim`.

Each file in ``corpus/`` is a small complete mission with one thing broken,
and says so in its first two lines (``# BROKEN:`` what, ``# EXPECT:`` the key
path).  Files that cannot be committed as text (empty, binary, not UTF-8, a
directory, a missing file) are made by :func:`generated`.  For every file,
every command must exit 1 with exactly the expected problem lines (key path,
message fragments and line), print no traceback and nothing on stdout, and
leave nothing in the folder around ``--out``.  In-process for the whole
corpus; a sample runs the real commands as subprocesses.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from gcs import cli as gcs_cli
from plant_sim import cli as plant_cli

from .support import Expect, Result, assert_problems

CORPUS = Path(__file__).resolve().parent / "corpus"
SYNTAX = "YAML syntax error at column"

EXPECTED: dict[str, list[Expect]] = {
    "01-syntax-mapping-value.yaml": [Expect(None, [f"{SYNTAX} 67", "mapping values are not allowed"], 4)],
    "02-syntax-tab-indent.yaml": [Expect(None, [f"{SYNTAX} 1", "'\\t'"], 12)],
    "03-syntax-unclosed-bracket.yaml": [Expect(None, [SYNTAX, "flow sequence that starts on line 12, column 11"], 13)],
    "04-syntax-unterminated-quote.yaml": [Expect(None, [SYNTAX, "quoted scalar that starts on line 3, column 7"])],
    "05-syntax-duplicate-key.yaml": [Expect("formation.pinned", ["repeated key (first on line 12)"], 13)],
    "06-type-mass-string.yaml": [Expect("vehicles[1].mass_kg", ["valid number", "'heavy'"], 9)],
    "07-type-vector-string.yaml": [Expect("vehicles[0].position_m", ["valid list", "'0, 3, 10'"], 8)],
    "08-type-boolean-number.yaml": [Expect("run.duration_s", ["must be a number, got the boolean true"], 4)],
    "09-type-fractional-id.yaml": [Expect("vehicles[0].id", ["valid integer", "1.5"], 8)],
    "10-type-top-level-list.yaml": [Expect(None, ["top level must be a mapping", "got list"])],
    "11-missing-duration.yaml": [Expect("run.duration_s", ["required key is missing"], 4)],
    "12-missing-observer.yaml": [Expect("observer", ["required key is missing"])],
    "13-missing-reference-kind.yaml": [Expect("leader.reference", ["required key kind is missing",
                                                                   "polynomial, straight or min_jerk"], 6)],
    "14-unknown-top-key.yaml": [Expect("colour", ["unknown key"], 29)],
    "15-unknown-nested-key.yaml": [Expect("safety.cbf.gain", ["unknown key"], 29)],
    "16-unknown-misspelt-unit.yaml": [Expect("vehicles[1].offset_m", ["required key is missing"], 9),
                                      Expect("vehicles[1].offset", ["unknown key"], 9)],
    "17-impossible-negative-radius.yaml": [Expect("obstacles[0].radius_m", ["greater than 0", "(got -5)"], 27)],
    "18-impossible-zero-rate.yaml": [Expect("run.control_rate_hz", ["greater than 0", "(got 0)"], 4)],
    "19-impossible-substep.yaml": [Expect("run.plant_substep_s", ["0.05 s exceeds the control period", "0.02 s"], 4)],
    "20-impossible-short-vector.yaml": [Expect("vehicles[1].position_m", ["at least 3", "not 2"], 9)],
    "21-impossible-load-factor-order.yaml": [Expect("vehicle_defaults.limits",
                                                    ["load_factor_min must be below load_factor_max"], 29)],
    "22-impossible-amplitude.yaml": [Expect("disturbance.input.amplitude", ["3", "beyond input_bound 2"], 19)],
    "23-impossible-latitude.yaml": [Expect("home.latitude_deg", ["less than or equal to 90", "(got 95)"], 29)],
    "24-nonfinite-nan-position.yaml": [Expect("vehicles[0].position_m[0]", ["must be a finite number", "nan"], 8)],
    "25-nonfinite-inf-gain.yaml": [Expect("formation.position_gain[1]", ["must be a finite number", "inf"], 13)],
    "26-nonfinite-minus-inf-matrix.yaml": [Expect("disturbance.A[1][0]", ["must be a finite number", "-inf"], 16)],
    "27-nonfinite-nan-string.yaml": [Expect("obstacles[0].radius_m", ["must be a finite number", "'NaN'"], 27)],
    "28-graph-no-spanning-tree.yaml": [Expect("formation.edges", ["no directed spanning tree", "UAV2"], 11)],
    "29-graph-edge-unknown-vehicle.yaml": [Expect("formation.edges[1]", ["to vehicle 9 is not in vehicles"], 11)],
    "30-graph-self-loop.yaml": [Expect("formation.edges[1]", ["self-loop on vehicle 2"], 11)],
    "31-graph-pinned-unknown.yaml": [Expect("formation.pinned[0]", ["vehicle 7 is not in vehicles"], 12)],
    "32-graph-duplicate-id.yaml": [Expect("vehicles", ["ids must be unique", "[1]"], 7)],
    "33-ido-not-metzler.yaml": [Expect("observer.ido", ["invalid IDO design", "not Metzler", "H[0,1] = -3.636"], 24)],
    "34-ido-not-hurwitz.yaml": [Expect("observer.ido", ["invalid IDO design", "H is not Hurwitz", "1.0"], 24)],
    "35-ido-complex-eigenvalues.yaml": [Expect("observer.ido", ["complex rightmost eigenvalues", "no W"], 24)],
    "36-start-inside-obstacle.yaml": [Expect("vehicles[0].position_m", ["UAV1 starts 2.00 m", "obstacles[0] (Rock)",
                                                                        "safety radius 6.00 m"], 8)],
    "37-start-on-top-of-each-other.yaml": [Expect("vehicles[1].position_m", ["UAV2 starts 0.00 m from UAV1",
                                                                             "safety.min_separation_m 2.00 m"], 9)],
    "38-start-system-id-too-big.yaml": [Expect("vehicles[1].id", ["300 is not a MAVLink system id (1..255)"], 9)],
    "39-faults-loss-above-one.yaml": [Expect("link_faults.loss", ["less than 1", "(got 1.5)"], 28)],
    "40-faults-negative-latency.yaml": [Expect("link_faults.latency_ms", ["greater than or equal to 0", "(got -5)"],
                                               28)],
    "41-faults-outage-unknown-vehicle.yaml": [Expect("link_faults.outages[0].vehicle",
                                                     ["vehicle 9 is not in vehicles"], 28)],
    "42-faults-outage-direction.yaml": [Expect("link_faults.outages[0].direction",
                                               ["'both', 'uplink' or 'downlink'", "'sideways'"], 28)],
    "43-faults-nan-jitter.yaml": [Expect("link_faults.jitter_ms", ["must be a finite number", "nan"], 28)],
    "44-faults-unknown-key.yaml": [Expect("link_faults.drop", ["unknown key"], 28)],
    "45-only-comments.yaml": [Expect(None, ["the file is empty"])],
}

GCS_ONLY = {"28-graph-no-spanning-tree.yaml", "33-ido-not-metzler.yaml", "34-ido-not-hurwitz.yaml",
            "35-ido-complex-eigenvalues.yaml"}
"""What the ground station's maths rejects (`gcs check`'s graph and IDO design); an aircraft can fly it."""

LATIN_1 = "# BROKEN: caf\u00e9 in latin-1\n"
PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x00\x01"
GENERATED: dict[str, list[Expect]] = {
    "empty.yaml": [Expect(None, ["the file is empty"])],
    "picture.yaml": [Expect(None, ["is a binary file, not YAML text"])],
    "nul-in-text.yaml": [Expect(None, ["is a binary file, not YAML text"])],
    "latin-1.yaml": [Expect(None, ["is not UTF-8 text", f"bad byte at offset {LATIN_1.index(chr(0xe9))}"])],
    "a-folder.yaml": [Expect(None, ["is a directory, not a mission file"])],
    "nowhere.yaml": [Expect(None, ["no such file"])],
}


def generated(folder: Path, name: str) -> Path:
    """Write the generated corpus file ``name`` into ``folder`` (a missing one is not written)."""
    path = folder / name
    text = (CORPUS / "06-type-mass-string.yaml").read_bytes()
    content = {"empty.yaml": b"", "picture.yaml": PNG, "nul-in-text.yaml": text.replace(b"corpus", b"cor\x00pus"),
               "latin-1.yaml": LATIN_1.encode("latin-1") + text}.get(name)
    if name == "a-folder.yaml":
        path.mkdir()
    elif content is not None:
        path.write_bytes(content)
    return path


CASES = [pytest.param(name, id=name.removesuffix(".yaml")) for name in [*EXPECTED, *GENERATED]]


@pytest.fixture
def corpus_file(tmp_path):
    """``corpus_file(name)``: the path of a committed or generated corpus file, and its expected problems."""
    made = tmp_path / "generated"
    made.mkdir()

    def _get(name: str) -> tuple[Path, list[Expect]]:
        if name in EXPECTED:
            return CORPUS / name, EXPECTED[name]
        return generated(made, name), GENERATED[name]

    return _get


@pytest.fixture
def run_main(capsys):
    """``run_main(main, *args)`` runs a command's ``main(argv)`` in-process and returns its status and output."""

    def _run(main, *args) -> Result:
        capsys.readouterr()
        code = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return Result(code, out, err)

    return _run


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def tree(folder: Path) -> list[str]:
    """Every path under ``folder``, hidden ones included."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


# -- the corpus itself --------------------------------------------------------------------------------------
def test_the_corpus_is_the_table():
    files = sorted(p.name for p in CORPUS.iterdir())
    assert files == sorted(EXPECTED), "every corpus file needs a row in EXPECTED, and every row a file"
    assert len(files) + len(GENERATED) >= 30
    assert GCS_ONLY <= set(EXPECTED)


@pytest.mark.parametrize("name", list(EXPECTED))
def test_each_file_says_what_is_broken_and_where(name):
    broken, expect = (CORPUS / name).read_text(encoding="utf-8").splitlines()[:2]
    assert broken.startswith("# BROKEN: ") and len(broken) > len("# BROKEN: ") + 5, broken
    keys = [e.key or "(the whole file)" for e in EXPECTED[name]]
    assert expect == f"# EXPECT: {', '.join(keys)}", f"{name}: the header and the table disagree"


# -- every command, in-process --------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CASES)
def test_gcs_check(corpus_file, run_main, name):
    path, expected = corpus_file(name)
    assert_problems(run_main(gcs_cli.main, "check", path), path, expected)


@pytest.mark.parametrize("command", ["run", "compare"])
@pytest.mark.parametrize("name", CASES)
def test_gcs_run_and_compare_write_nothing(corpus_file, run_main, tmp_path, name, command):
    path, expected = corpus_file(name)
    runs = tmp_path / "runs"
    runs.mkdir()
    before = tree(tmp_path)
    result = run_main(gcs_cli.main, command, path, "--out", runs / "out")
    assert_problems(result, path, expected)
    assert tree(tmp_path) == before, "a rejected mission left something behind"


@pytest.mark.parametrize("name", [n for n in CASES if n.values[0] not in GCS_ONLY])
def test_plant_sim(corpus_file, run_main, name):
    path, expected = corpus_file(name)
    assert_problems(run_main(plant_cli.main, path, "--duration", 0, "--base-port", free_udp_port()), path, expected)


@pytest.mark.parametrize("name", sorted(GCS_ONLY))
def test_plant_sim_flies_what_only_the_ground_station_rejects(run_main, name):
    """A graph or an observer design is the ground station's business; the aircraft still fly."""
    result = run_main(plant_cli.main, CORPUS / name, "--duration", 0, "--base-port", free_udp_port())
    assert result.code == 0, result.err
    assert result.err.startswith(f"{CORPUS / name}: 2 vehicles, 1 obstacles")


# -- the real commands, as a user runs them ---------------------------------------------------------------------
SAMPLE = {"run": "04-syntax-unterminated-quote.yaml", "compare": "41-faults-outage-unknown-vehicle.yaml",
          "plant-sim": "24-nonfinite-nan-position.yaml"}
"""One file per command: each process costs a second of start-up on a shared machine."""


def test_subprocesses(tmp_path):
    """`gcs check` of the whole corpus in one process, and run, compare and plant-sim on a sample."""
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "FORCE_COLOR")}
    runs = tmp_path / "runs"
    runs.mkdir()
    gcs, plant = [sys.executable, "-m", "gcs.cli"], [sys.executable, "-m", "plant_sim.cli"]
    jobs = {("check", None): gcs + ["check", *(str(CORPUS / n) for n in EXPECTED)]}
    for command in ("run", "compare"):
        jobs[(command, SAMPLE[command])] = gcs + [command, str(CORPUS / SAMPLE[command]), "--out", str(runs / "out")]
    jobs[("plant-sim", SAMPLE["plant-sim"])] = plant + [str(CORPUS / SAMPLE["plant-sim"]), "--duration", "0",
                                                        "--base-port", str(free_udp_port())]
    procs = {job: subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for job, argv in jobs.items()}
    try:
        results = {job: Result(p.wait(timeout=120), *p.communicate(timeout=10)) for job, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    for (_, name), result in results.items():
        if name is not None:
            assert_problems(result, CORPUS / name, EXPECTED[name])
    check = results[("check", None)]
    assert check.code == 1 and check.out == "" and "Traceback" not in check.err
    expected_lines = [(str(CORPUS / n), e.key) for n in EXPECTED for e in EXPECTED[n]]
    assert len(check.err_lines) == len(expected_lines), check.err
    for line, (path, key) in zip(check.err_lines, expected_lines):
        assert line.startswith(f"{path}:") and (key is None or f": {key}: " in line), line
    assert tree(tmp_path) == ["runs"]
