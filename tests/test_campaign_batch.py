"""Campaign flights flown as one vectorised fleet (gcs.flight.batch) are the flights flown alone over MAVLink.

Flights share nothing in a batch: two flights at the same coordinates, their vehicles on top of each other,
each give the row they give alone; and each batched flight's record is its lone MAVLink record, bit for bit.
"""

import copy

import numpy as np
import pytest

from gcs.campaign.engine import Sweep, sample
from gcs.campaign.flight import fly_flight, fly_flights
from gcs.campaign.results import Store
from gcs.campaign.sampling import points_for
from gcs.control.batch import GroupedCBF, GroupedRobust
from gcs.flight import assemble
from gcs.flight.batch import batch_key, fly_batch
from gcs.flight.embedded import lockstep_transport
from gcs.flight.flights import _fly_one
from mission import Mission, load_mission
from mission.campaign import load_campaign
from tests.campaign.support import ROOT, same_rows, write_campaign
from tests.conftest import mission_variant

ROBUST = assemble.Configuration("robust", "ido")


def _paper_mc(flights: int, duration_s: float, name: str = "paper-mc") -> tuple[list[dict], list[Mission]]:
    campaign = load_campaign(ROOT / "campaign" / f"{name}.yaml")
    points = points_for(campaign)
    datas = []
    for i in range(flights):
        _, data = sample(campaign, i, points.point(i))
        data["run"]["duration_s"] = duration_s
        datas.append(data)
    return datas, [Mission.model_validate(d) for d in datas]


def _overlapping(tmp_path) -> list[dict]:
    """Two paper flights from the same start positions: the second with its own disturbance and an extra
    obstacle 8 m ahead of its first vehicle, which the first flight does not have."""
    base = load_mission(mission_variant(tmp_path, "paper.yaml", run={"duration_s": 4.0})).model_dump(mode="json")
    other = copy.deepcopy(base)
    other["disturbance"]["input"]["amplitude"] = [1.9]
    other["disturbance"]["initial_state"] = [-0.8, 0.4, 0.9]
    other["obstacles"].append({"name": "ahead", "center_m": [6.0, 4.0, 4.0], "radius_m": 2.0})
    return [base, other]


def test_two_flights_at_the_same_coordinates_each_fly_as_alone(tmp_path):
    datas = _overlapping(tmp_path)
    missions = [Mission.model_validate(d) for d in datas]
    assert batch_key(missions[0], ROBUST) == batch_key(missions[1], ROBUST) is not None
    start = [np.array([v.position_m for v in m.vehicles]) for m in missions]
    assert np.array_equal(*start)  # vehicle i of one flight sits on vehicle i of the other
    together = fly_flights(datas, "robust", "ido")
    alone = [fly_flight(d, "robust", "ido") for d in datas]
    assert same_rows(together, alone)
    # and the flights differ: the second has its own disturbance and obstacle, which the first never saw
    assert together[0]["min_clearance_m"] != together[1]["min_clearance_m"]


def test_no_row_joins_two_flights(tmp_path):
    missions = [Mission.model_validate(d) for d in _overlapping(tmp_path)]
    counts = [len(m.vehicles) for m in missions]
    group = np.repeat([0, 1], counts)
    position = np.concatenate([[v.position_m for v in m.vehicles] for m in missions]).astype(float)
    cbf = GroupedCBF([assemble.safety_filter(m, ROBUST) for m in missions], counts)
    rows = cbf.constraints(position)
    obstacle_group = np.repeat([0, 1], [len(m.obstacles) for m in missions])
    assert len(rows.pairs) and np.all(group[rows.pairs[:, 0]] == group[rows.pairs[:, 1]])
    assert len(rows.vehicles) and np.all(group[rows.vehicles] == obstacle_group[rows.obstacles])
    guard = GroupedRobust([assemble.robust_filter(m) for m in missions], counts)
    velocity = -5.0 * (position - position.mean(axis=0))  # closing in: pair and obstacle rows are needed
    veh, obs, pairs = guard._candidates(position, velocity, np.full(len(position), 30.0), 0.2)
    assert len(pairs) and np.all(group[pairs[:, 0]] == group[pairs[:, 1]])
    assert len(veh) and np.all(group[veh] == obstacle_group[obs])
    # the vehicles of the two flights are 0 m apart: a shared pair row could only be crossed
    assert np.linalg.norm(position[0] - position[counts[0]]) == 0.0


@pytest.mark.parametrize("avoidance, noise, campaign", [("robust", False, "paper-mc"), ("cbf", False, "paper-mc"),
                                                       ("robust", True, "paper-mc"), ("robust", False, "falsify-cruise")],
                         ids=["robust", "cbf", "robust-noisy", "robust-px4"])
def test_a_batched_flight_is_its_lone_mavlink_flight_bit_for_bit(avoidance, noise, campaign):
    datas, missions = _paper_mc(3, 3.0, campaign)
    assert all(m.px4_profile == (campaign == "falsify-cruise") for m in missions)
    if noise:  # each flight's telemetry noise is its own emulator's draw, from its seed
        for d in datas:
            d["run"]["telemetry_noise"] = {"position_m": [0.02] * 3, "velocity_mps": [0.02] * 3}
            d["observer"]["ido"]["velocity_noise_mps"] = [0.02] * 3
        missions = [Mission.model_validate(d) for d in datas]
        assert len({m.run.seed for m in missions}) == 3
    config = assemble.Configuration(avoidance, "ido")
    batched = fly_batch(missions, config)
    for mission, rec in zip(missions, batched):
        alone = _fly_one(mission, config, lockstep_transport(mission), None, None)  # gcs run's path
        for name in ("time", "position", "velocity", "disturbance", "thrust", "lift", "bank", "ido_lower",
                     "ido_upper", "requested_input", "safe_velocity", "qp_status", "qp_rows", "qp_active",
                     "guard_status", "substep_time", "substep_position"):
            np.testing.assert_array_equal(getattr(rec, name), getattr(alone, name), err_msg=name)
        assert rec.guard_causes == alone.guard_causes and rec.complete and alone.complete


def test_flights_that_cannot_share_a_batch_have_other_keys_or_none(tmp_path):
    base = load_mission(mission_variant(tmp_path, "paper.yaml"))
    key = batch_key(base, ROBUST)
    data = base.model_dump(mode="json")
    faster = Mission.model_validate({**data, "run": {**data["run"], "control_rate_hz": 100}})
    longer = Mission.model_validate({**data, "run": {**data["run"], "duration_s": 40.0}})
    assert len({key, batch_key(faster, ROBUST), batch_key(longer, ROBUST),
                batch_key(base, assemble.Configuration("cbf", "ido"))}) == 4
    lossy = load_mission(mission_variant(tmp_path, "paper.yaml", link_faults={"loss": 0.1}))
    assert batch_key(lossy, ROBUST) is None
    px4 = load_mission(ROOT / "mission" / "cruise.yaml")  # the px4 profile batches, with its own kind
    assert batch_key(px4, ROBUST) not in (None, key)
    assert batch_key(base, assemble.Configuration("apf", "ido")) is None


def test_a_sweep_gives_the_same_rows_whatever_the_batches(tmp_path, client):
    campaign = load_campaign(write_campaign(tmp_path, flights=6))
    outs = {}
    for batch in (1, 2, 6):
        sweep = Sweep(campaign, Store(tmp_path / f"b{batch}", campaign, False), 6, client, batch=batch)
        sweep.batches_per_worker = 1  # batches of up to `batch` flights, however few flights there are
        if batch > 1:
            tasks = sweep._tasks([(r, d, m) for r, d, m in _planned(campaign, 6)])
            assert max(len(t) for t in tasks) > 1  # these sweeps do fly batches
        outs[batch] = sweep.run()
    first = [outs[1].rows[i] for i in range(6)]
    assert any(r["status"] == "flown" for r in first)
    for batch in (2, 6):
        assert same_rows([outs[batch].rows[i] for i in range(6)], first)


def _planned(campaign, flights):
    from gcs.campaign.engine import _sample
    points = points_for(campaign)
    out = [_sample(campaign, i, points.point(i)) for i in range(flights)]
    return [x for x in out if x[2] is not None]
