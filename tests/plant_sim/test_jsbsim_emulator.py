"""The JSBSim plant behind the emulator's MAVLink face: ``--plant jsbsim`` for ``gcs run`` and ``plant-sim``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from gcs import cli as gcs_cli
from gcs.flight import assemble
from gcs.flight.embedded import lockstep_pair
from gcs.flight.runner import fly
from mission import load_mission
from plant_sim import cli as plant_cli
from plant_sim.emulator import Emulator
from plant_sim.jsbsim.frames import LBF
from plant_sim.jsbsim.plant import JSBSimPlant
from tests.conftest import mission_variant, tlog_messages
from tests.interop.conftest import free_udp_ports, plant_sim_process
from tests.px4_support import MISSIONS

SIX_DOF = MISSIONS / "cruise-6dof.yaml"


@pytest.fixture(scope="module")
def mission():
    return load_mission(SIX_DOF)


def still(plant: JSBSimPlant) -> None:
    """No exosystem: delta = 0 and held there."""
    plant.A[:], plant.B[:], plant.delta[:] = 0.0, 0.0, 0.0
    plant._force_of(plant.delta)


def test_the_exosystem_acts_as_a_force_m_d_at_the_centre_of_gravity(mission):
    """Held delta (A = B = 0): over 0.1 s the velocity departs from the undisturbed aircraft's by C delta t
    (from JSBSim's next step on; later the aircraft's own response to its changed path takes a part)."""
    calm, gusty = JSBSimPlant(mission), JSBSimPlant(mission)
    still(calm)
    still(gusty)
    gusty.delta[:] = [[0.8, -0.5, 0.6]] * gusty.size
    gusty._force_of(gusty.delta)
    calm.advance(0.1)
    gusty.advance(0.1)
    change = (gusty.velocity - calm.velocity) / (0.1 - gusty.jsbsim.jsbsim_dt)
    np.testing.assert_allclose(change, gusty.disturbance(), atol=0.05)
    np.testing.assert_allclose(gusty.disturbance(), [[0.8, -0.5, 0.6]] * gusty.size)


def test_the_throttle_means_the_missions_thrust_law(mission):
    """The vehicle's motor controller: throttle delta gives delta T_static (1 - V / V_prop) from JSBSim's propeller."""
    plant = JSBSimPlant(mission)
    still(plant)
    a = mission.vehicle_defaults.aircraft
    plant.set_attitude_setpoint(plant.roll_set, plant.pitch_set, np.full(plant.size, 0.3))
    plant.advance(1.0)  # the motor lag (0.1 s) has settled
    speed = np.linalg.norm(plant.velocity, axis=1)
    thrust = plant.jsbsim.property("forces/fbx-external-lbs") * LBF  # the thrust is the only external force here
    np.testing.assert_allclose(thrust, 0.3 * a.static_thrust_n * (1 - speed / a.propeller_speed_mps), rtol=0.02)
    np.testing.assert_allclose(plant.throttle, 0.3, atol=1e-3)


def test_disarmed_vehicles_stand_still(mission):
    """Only vehicle 0 is armed: the others keep their position and exosystem state (the emulator's rule)."""
    emulator = Emulator(mission, plant="jsbsim")
    f = emulator.fleet
    start, delta = f.position.copy(), f.delta.copy()
    emulator._armed[0] = True
    for _ in range(25):
        emulator.advance(0.02)
    assert np.linalg.norm(f.position[0] - start[0]) > 10.0
    np.testing.assert_array_equal(f.position[1:], start[1:])
    np.testing.assert_array_equal(f.jsbsim.position[1:], start[1:])  # JSBSim itself, not a copy put back
    np.testing.assert_array_equal(f.jsbsim.velocity[1:], f.velocity[1:])
    np.testing.assert_array_equal(f.delta[1:], delta[1:])
    assert not np.array_equal(f.delta[0], delta[0])


def test_a_lockstep_flight_over_mavlink_flies_on_jsbsim(mission):
    """2 s of cruise-6dof in lockstep: what the ground station receives is JSBSim's state and its disturbance."""
    short = mission.model_copy(update={"run": mission.run.model_copy(update={"duration_s": 2.0})})
    transport, emulator = lockstep_pair(short, plant="jsbsim")
    assert isinstance(emulator.fleet, JSBSimPlant)
    rec = fly(short, assemble.Configuration(), transport)
    transport.close()
    assert rec.complete and len(rec.time) >= 100
    jsb = emulator.fleet.jsbsim
    np.testing.assert_allclose(rec.position[-1], jsb.position, atol=0.01)  # float32 on the wire
    np.testing.assert_allclose(rec.velocity[-1], jsb.velocity, atol=1e-3)
    np.testing.assert_allclose(rec.disturbance[-1], emulator.fleet.disturbance(), atol=1e-5)  # DEBUG_VECT DIST
    assert np.linalg.norm(jsb.position[0] - np.array(short.vehicles[0].position_m)) > 40  # it flew, 2 s at 25 m/s
    assert set(emulator.mode(i) for i in range(4)) == {"HOLD"}  # the flight ends in HOLD, as on the point mass


def test_gcs_run_plant_jsbsim_flies_and_writes_results(tmp_path, capsys):
    short = mission_variant(tmp_path, "cruise-6dof.yaml", run={"duration_s": 1.0})
    out = tmp_path / "out"
    assert gcs_cli.main(["run", str(short), "--plant", "jsbsim", "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["complete"] is True and doc["runs"]["robust_ido"]["summary"]["collisions"] == 0
    kinds = {m.get_type() for m in tlog_messages(out / "robust_ido.tlog")}
    assert {"SET_ATTITUDE_TARGET", "LOCAL_POSITION_NED", "ATTITUDE", "DEBUG_VECT"} <= kinds


def test_a_mission_jsbsim_cannot_fly_is_one_clear_error_per_problem(tmp_path, capsys):
    assert gcs_cli.main(["run", str(MISSIONS / "paper.yaml"), "--plant", "jsbsim", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "paper.yaml" in err[0] and "vehicle_defaults.setpoint_profile" in err[0]
    assert "px4" in err[0] and not (tmp_path / "o").exists()

    assert plant_cli.main([str(MISSIONS / "cruise.yaml"), "--plant", "jsbsim", "--duration", "0"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all("cruise.yaml:" in line for line in err), err
    keys = ("vehicle_defaults.mass_kg", "vehicle_defaults.aircraft.wing_area_m2",
            "vehicle_defaults.aircraft.air_density_kgpm3")
    assert all(any(key in line for line in err) for key in keys), err
    assert "13.5 kg" in err[0] and "Traceback" not in "".join(err)


def test_a_start_speed_without_trim_names_the_vehicle(tmp_path, capsys):
    vehicles = yaml.safe_load(SIX_DOF.read_text())["vehicles"]
    vehicles[0]["velocity_mps"] = [9.0, 9.0, 0.0]  # 12.7 m/s: below the slowest level flight (15.1 m/s)
    slow = mission_variant(tmp_path, "cruise-6dof.yaml", vehicles=vehicles)
    assert plant_cli.main([str(slow), "--plant", "jsbsim", "--duration", "0"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "vehicles[0].velocity_mps" in err[0] and "no level trim" in err[0], err


def test_plant_is_for_the_embedded_emulator_only(capsys):
    with pytest.raises(SystemExit) as exit_:
        gcs_cli.main(["run", str(SIX_DOF), "--plant", "jsbsim", "--connect", "udpin:127.0.0.1:14540"])
    assert exit_.value.code == 2 and "--plant is for the embedded emulator" in capsys.readouterr().err


FLIGHT_S = 5.0


def test_plant_sim_serves_jsbsim_vehicles_to_a_real_time_flight(tmp_path):
    """``plant-sim --plant jsbsim`` in one process, ``gcs run --connect`` in another, 5 s over UDP."""
    short = mission_variant(tmp_path, "cruise-6dof.yaml", run={"duration_s": FLIGHT_S})
    base = free_udp_ports(4)
    out = tmp_path / "out"
    urls = [arg for i in range(4) for arg in ("--connect", f"udpin:127.0.0.1:{base + i}")]
    log = tmp_path / "plant.log"
    with plant_sim_process(log, "--base-port", base, "--plant", "jsbsim", mission=short):
        gcs = subprocess.run([sys.executable, "-m", "gcs.cli", "run", str(short), "--out", str(out), *urls],
                             capture_output=True, text=True, timeout=90)
    assert gcs.returncode == 0, gcs.stderr
    assert "plant jsbsim" in log.read_text()
    doc = json.loads((out / "metrics.json").read_text())
    run = doc["runs"]["robust_ido"]
    assert doc["complete"] is True and run["summary"]["collisions"] == 0, (doc["complete"], run["summary"])
    assert run["link"]["mode"] == "real time" and run["link"]["vehicles_lost"] == []
    counts: dict[str, int] = {}
    for m in tlog_messages(out / "robust_ido.tlog"):
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts["LOCAL_POSITION_NED"] >= 4 * 50 * (FLIGHT_S - 1.0)
    assert counts["SET_ATTITUDE_TARGET"] >= 4 * 50 * FLIGHT_S
