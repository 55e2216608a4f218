"""Campaign files: validated like missions, with FILE:LINE: key.path errors; key paths into the mission."""

from pathlib import Path

import pytest

from gcs.campaign.engine import sample
from gcs.campaign.sampling import points_for
from mission import MissionError
from mission.campaign import apply, load_campaign, resolve
from mission.load import load_mission
from tests.campaign.support import PAPER, write_campaign

SHIPPED = Path(__file__).resolve().parents[2] / "campaign"


@pytest.mark.parametrize("name", ["paper-mc.yaml", "cruise-faults.yaml", "falsify-cruise.yaml"])
def test_shipped_campaigns_load_and_their_samples_pass_gcs_check(name):
    campaign = load_campaign(SHIPPED / name)
    points = points_for(campaign)
    rows = [sample(campaign, i, points.point(i))[0] for i in range(5)]
    assert all("status" not in r for r in rows), [r.get("problem") for r in rows]


def _problem(path: Path) -> str:
    with pytest.raises(MissionError) as info:
        load_campaign(path)
    return str(info.value)


def test_a_key_path_missing_from_the_mission_names_the_campaign_file_and_line(tmp_path):
    path = write_campaign(tmp_path, parameters=[
        {"path": "disturbance.input.amplitude[0]", "distribution": {"kind": "uniform", "low": 0, "high": 1}},
        {"path": "obstacles[7].center_m", "distribution": {"kind": "uniform", "low": 0, "high": 1}}])
    text = path.read_text().splitlines()
    line = next(k for k, t in enumerate(text, 1) if "obstacles[7]" in t)
    assert _problem(path) == (f"{path}:{line}: parameters[1].path: obstacles has 5 entries, so it has no [7]")


@pytest.mark.parametrize("key, message", [
    ("disturbance.gust", "disturbance.gust does not exist in the mission"),
    ("vehicles[*].disturbance_initial_state", "vehicles[0].disturbance_initial_state is null, not a number"),
    ("vehicles.position_m", "vehicles is a list, not a mapping: give an index, as vehicles[0] or vehicles[*]"),
    ("run..seed", "is not a key path"),
])
def test_bad_key_paths_say_what_is_wrong(tmp_path, key, message):
    path = write_campaign(tmp_path, parameters=[{"path": key, "distribution": {"kind": "choice", "values": [1]}}])
    assert message in _problem(path)


def test_schema_errors_have_the_line_of_their_key(tmp_path):
    path = write_campaign(tmp_path, sampler={"kind": "annealing"}, parameters=[
        {"path": "run.control_rate_hz", "distribution": {"kind": "uniform", "low": 60, "high": 40}}])
    text = path.read_text().splitlines()
    problem = _problem(path)
    assert f"{path}:{next(k for k, t in enumerate(text, 1) if 'sampler' in t)}: sampler: " in problem
    line = next(k for k, t in enumerate(text, 1) if "distribution:" in t)
    assert f"{path}:{line}: parameters[0].distribution: low must be below high, got low 60 and high 40" in problem


def test_fixed_paths_are_checked_too(tmp_path):
    path = write_campaign(tmp_path, fixed={"run.duration": 2.0})
    assert "fixed.run.duration: run.duration does not exist in the mission" in _problem(path)


def test_the_base_mission_is_relative_to_the_campaign_file(tmp_path):
    path = write_campaign(tmp_path, mission="paper.yaml")
    assert "mission: " in _problem(path) and "is not a mission file" in _problem(path)
    (tmp_path / "paper.yaml").write_text(PAPER.read_text())
    assert load_campaign(path).mission_file == str(tmp_path / "paper.yaml")


def test_paths_resolve_to_every_number_they_name_and_add_mode_jitters():
    base = load_mission(PAPER).model_dump(mode="json")
    assert resolve(base, "obstacles[2].center_m") == [f"obstacles[2].center_m[{k}]" for k in range(3)]
    assert len(resolve(base, "vehicles[*].position_m")) == 12
    assert resolve(base, "link_faults.loss") == ["link_faults.loss"]  # a default, absent from the file


def test_a_sample_applies_set_and_add_and_the_flight_seed(tmp_path):
    campaign = load_campaign(write_campaign(tmp_path))
    drawn = {c: 0.5 for c in campaign.columns}
    data = apply(campaign, drawn, seed=99)
    base = load_mission(PAPER)
    assert data["run"]["seed"] == 99 and data["run"]["duration_s"] == 2.0
    assert data["disturbance"]["input"]["amplitude"] == [0.5]
    assert data["vehicles"][1]["position_m"] == [x + 0.5 for x in base.vehicles[1].position_m]


def test_a_sample_that_fails_gcs_check_is_reported_with_its_parameters(tmp_path):
    campaign = load_campaign(write_campaign(tmp_path))
    point = [0.99] + [0.5] * 12  # amplitude 2.57 > input_bound 2
    row, _ = sample(campaign, 3, point)
    assert row["status"] == "invalid"
    assert "disturbance.input.amplitude: entry 0 is 2.57" in row["problem"]
    assert row["disturbance.input.amplitude[0]"] == pytest.approx(2.574)


def test_gcs_check_accepts_campaign_files_and_reports_their_problems(tmp_path, capsys):
    from gcs.cli import main
    good = write_campaign(tmp_path)
    assert main(["check", str(good)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{good}: ok (campaign of 4 flights of {PAPER}, 13 draws per flight; ")
    assert "of the first 4 samples fail gcs check" in out
    bad = write_campaign(tmp_path, parameters=[{"path": "run.rate", "distribution": {"kind": "choice", "values": [1]}}])
    assert main(["check", str(bad)]) == 1
    assert "parameters[0].path: run.rate does not exist in the mission" in capsys.readouterr().err
