"""The injected link faults: each kind behaves as specified, reproducibly by seed."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.flight.embedded import lockstep_pair
from gcs.link.faults import DOWNLINK, UPLINK, FaultSpecError, LinkFaultModel, from_cli
from gcs.link.network import PipeConnection
from mission import load_mission
from mission.schema import LinkFaults
from tests.conftest import MISSIONS


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def model(**spec) -> tuple[LinkFaultModel, Clock]:
    clock = Clock()
    m = LinkFaultModel(LinkFaults(**spec), seed=7, clock=clock)
    m.start(0.0)
    return m, clock


def pump(m: LinkFaultModel, clock: Clock, packets: int, period: float = 0.02, sysid: int = 1,
         direction: str = UPLINK) -> list[tuple[float, int]]:
    """Push packets 0..n-1 one period apart; return (delivery time, packet) in delivery order."""
    out = []
    for k in range(packets):
        clock.t = k * period
        m.push(sysid, direction, k)
        out += [(clock.t, item) for _, item in m.due()]
    for _ in range(1000):
        nxt = m.next_due()
        if nxt is None:
            break
        clock.t = max(clock.t, nxt)
        out += [(clock.t, item) for _, item in m.due()]
    return out


def test_a_clean_spec_delivers_everything_at_once_in_order():
    m, clock = model()
    got = pump(m, clock, 100)
    assert [k for _, k in got] == list(range(100))
    np.testing.assert_allclose([t for t, _ in got], 0.02 * np.arange(100))


def test_nothing_is_touched_before_the_flight_starts():
    clock = Clock()
    m = LinkFaultModel(LinkFaults(loss=0.99), seed=1, clock=clock)
    assert not m.active  # Connection only hands packets over once active


def test_random_loss_rate_matches_the_spec():
    m, clock = model(loss=0.2)
    got = pump(m, clock, 20_000)
    lost = 1 - len(got) / 20_000
    assert abs(lost - 0.2) < 4 * np.sqrt(0.2 * 0.8 / 20_000)
    assert m.counts["uplink dropped (loss)"] == 20_000 - len(got)


def test_bursts_drop_runs_of_the_mean_length():
    m, clock = model(burst_probability=0.01, burst_length=8)
    got = {k for _, k in pump(m, clock, 50_000)}
    runs, run = [], 0
    for k in range(50_000):
        if k in got:
            if run:
                runs.append(run)
            run = 0
        else:
            run += 1
    assert len(runs) > 200
    assert 6.5 < np.mean(runs) < 9.5  # geometric with mean 8
    assert max(runs) > 20


def test_latency_and_jitter_bound_every_delay_and_let_packets_overtake():
    m, clock = model(latency_ms=50, jitter_ms=30)
    got = pump(m, clock, 2000, period=0.01)
    delay = np.array([t - 0.01 * k for t, k in got])
    # a packet leaves at the first due() call at or after its time: pump() calls it every 10 ms
    assert delay.min() >= 0.05 - 1e-9 and delay.max() <= 0.08 + 0.01 + 1e-9
    order = [k for _, k in got]
    assert order != sorted(order)  # a 30 ms jitter at 10 ms spacing reorders some
    assert sorted(order) == list(range(2000))


def test_duplicates_arrive_twice():
    m, clock = model(duplicate=0.1)
    got = [k for _, k in pump(m, clock, 10_000)]
    extra = len(got) - 10_000
    assert abs(extra - 1000) < 4 * np.sqrt(10_000 * 0.1 * 0.9)
    assert set(got) == set(range(10_000))


def overtaken_by_at_most_one(order) -> bool:
    """Whether every packet k arrives after no packet but k + 1 of those sent after it: each arrives no earlier
    than one below the highest packet delivered before it."""
    o = np.asarray(order)
    return bool(np.all(o[1:] >= np.maximum.accumulate(o)[:-1] - 1))


def test_the_late_arrival_rule_rejects_a_packet_overtaken_by_two():
    assert overtaken_by_at_most_one([0, 2, 1, 3, 5, 4, 6])
    assert not overtaken_by_at_most_one([2, 1, 0, 3, 5, 4, 6])  # 0 overtaken by 1 and 2, each pair adjacent
    assert not overtaken_by_at_most_one([1, 2, 0, 3])  # 0 overtaken by 1 and 2
    assert not overtaken_by_at_most_one([0, 3, 1, 2])  # 1 overtaken by 3


def test_a_held_back_packet_arrives_right_after_its_successor():
    """Every packet that arrives out of order is exactly one late: none overtaken by two or more."""
    m, clock = model(reorder=0.2)
    order = [k for _, k in pump(m, clock, 5000)]
    swapped = [(a, b) for a, b in zip(order, order[1:]) if a > b]
    assert len(swapped) > 700
    assert overtaken_by_at_most_one(order)
    assert sorted(order) == list(range(5000))
    assert m.counts["uplink reordered"] >= len(swapped)


def test_an_outage_cuts_one_vehicle_one_way_for_its_window():
    m, clock = model(outages=[{"vehicle": 2, "start_s": 1.0, "duration_s": 0.5, "direction": "uplink"}])
    up2 = {k for _, k in pump(m, clock, 200, sysid=2)}
    assert up2 == set(range(200)) - set(range(50, 75))  # 1.0 <= 0.02 k < 1.5
    assert {k for _, k in pump(m, clock, 200, sysid=2, direction=DOWNLINK)} == set(range(200))
    assert {k for _, k in pump(m, clock, 200, sysid=3)} == set(range(200))


def test_the_seed_reproduces_the_faults_and_vehicles_have_their_own_streams():
    def fates(seed, sysids):
        clock = Clock()
        m = LinkFaultModel(LinkFaults(loss=0.3, seed=seed), seed=0, clock=clock)
        m.start(0.0)
        out = {s: [] for s in sysids}
        for k in range(500):
            for s in sysids:
                m.push(s, UPLINK, (s, k))
            out_now = m.due()
            for _, (s, j) in out_now:
                out[s].append(j)
        return out

    assert fates(3, [1, 2]) == fates(3, [1, 2])
    assert fates(3, [1, 2])[1] != fates(4, [1, 2])[1]
    assert fates(3, [1, 2])[2] == fates(3, [2])[2]  # vehicle 1's traffic does not move vehicle 2's faults


def test_cli_arguments_override_the_mission():
    base = LinkFaults(loss=0.1, latency_ms=20)
    spec = from_cli(base, "latency_ms=50,jitter_ms=20", ["2:10:3", "all:20:0.5:downlink"])
    assert (spec.loss, spec.latency_ms, spec.jitter_ms) == (0.1, 50, 20)
    assert [(o.vehicle, o.start_s, o.duration_s, o.direction) for o in spec.outages] == [
        (2, 10, 3, "both"), (None, 20, 0.5, "downlink")]


@pytest.mark.parametrize("faults, outages, message", [
    ("loss=1.5", [], r"--link-faults: loss: .*less than 1"),
    ("latency=3", [], r"--link-faults 'latency=3': expected KEY=VALUE with KEY one of seed, loss"),
    ("jitter_ms=-1", [], r"jitter_ms: .*greater than or equal to 0"),
    (None, ["1:5"], r"--outage '1:5': expected VEHICLE:START_S:DURATION_S"),
    (None, ["1:5:0"], r"--outage: outages\[0\].duration_s: .*greater than 0"),
    (None, ["1:5:1:sideways"], r"outages\[0\].direction"),
])
def test_bad_cli_arguments_name_the_key(faults, outages, message):
    with pytest.raises(FaultSpecError, match=message):
        from_cli(LinkFaults(), faults, outages)


def test_lockstep_delivers_a_delayed_set_point_at_its_own_time():
    mission = load_mission(MISSIONS / "paper.yaml").model_copy(update={"link_faults": LinkFaults(latency_ms=47)})
    transport, emulator = lockstep_pair(mission)
    from gcs.flight import assemble
    from gcs.flight.runner import fly
    short = mission.model_copy(update={"run": mission.run.model_copy(update={"duration_s": 0.2})})
    fly(short, assemble.Configuration("cbf", "ido"), transport)
    # the last set-point of each vehicle was sent at a tick (a multiple of 20 ms) and arrived 47 ms later
    for vehicle in emulator.vehicles:
        assert vehicle.set_point_us % 20_000 == 7_000
    assert transport.last_delay == pytest.approx((0.047, 0.047))
    transport.close()
    assert isinstance(transport.link.connections[0], PipeConnection)
