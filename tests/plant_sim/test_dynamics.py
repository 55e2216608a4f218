"""Tests of plant_sim.dynamics: the fleet integrates (5) in Cartesian form, with limits and the exosystem.

References: the paper's (5) in (x, y, z, V, chi, gamma) form integrated
with scipy's DOP853 at tight tolerances, and the closed-form solution of
the linear exosystem (8) by matrix exponential.
"""

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from plant_sim.dynamics import ConstantInput, FixedWingFleet, RandomInput, SineInput, VehicleLimits

G = 9.81
A = np.array([[0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
B = np.array([[0], [2], [0]], float)
C = np.eye(3)


def eq5(t, y, thrust, lift, bank, mass, drag=0.0):
    """(5), with an optional quadratic drag -k V^2 on dV/dt (k = 0: the paper's model)."""
    x = y.reshape(-1, 6)
    v, chi, gamma = x[:, 3], x[:, 4], x[:, 5]
    return np.stack([
        v * np.cos(gamma) * np.cos(chi),
        v * np.cos(gamma) * np.sin(chi),
        v * np.sin(gamma),
        (thrust - mass * G * np.sin(gamma)) / mass - drag * v * v,
        lift * np.sin(bank) / (mass * v * np.cos(gamma)),
        (lift * np.cos(bank) - mass * G * np.cos(gamma)) / (mass * v),
    ], axis=1).ravel()


@pytest.fixture(scope="module")
def scenario():
    """Five aircraft in flight (V >= 5) with constant (T, L, mu), and (5) integrated by DOP853 for 2 s."""
    rng = np.random.default_rng(99)
    n = 5
    mass = rng.uniform(1.0, 5.0, n)
    speed = rng.uniform(8.0, 25.0, n)
    chi = rng.uniform(-np.pi, np.pi, n)
    gamma = rng.uniform(-0.4, 0.4, n)
    position = rng.uniform(-50, 50, (n, 3))
    thrust = rng.uniform(0.0, 0.5, n) * mass * G
    lift = rng.uniform(0.7, 1.5, n) * mass * G
    bank = rng.uniform(-0.6, 0.6, n)
    y0 = np.column_stack([position, speed, chi, gamma]).ravel()
    sol = solve_ivp(eq5, (0.0, 2.0), y0, method="DOP853", rtol=1e-12, atol=1e-12, args=(thrust, lift, bank, mass))
    final = sol.y[:, -1].reshape(n, 6)
    assert final[:, 3].min() > 5.0
    e_v = np.column_stack([np.cos(gamma) * np.cos(chi), np.cos(gamma) * np.sin(chi), np.sin(gamma)])
    return dict(n=n, mass=mass, position=position, velocity=speed[:, None] * e_v, thrust=thrust, lift=lift,
                bank=bank, final=final)


def make_fleet(sc, limits=None, delta0=None, w=None, v_floor=1.0, heading=(0.0, 0.0), velocity=None):
    n = sc["n"]
    return FixedWingFleet(sc["mass"], limits or [VehicleLimits()] * n, sc["position"],
                          sc["velocity"] if velocity is None else velocity, A, B, C,
                          np.zeros((n, 3)) if delta0 is None else delta0,
                          ConstantInput(n, 0.0) if w is None else w, g=G, v_floor=v_floor, heading=heading)


def flown(sc, substep, duration=2.0):
    fleet = make_fleet(sc)
    fleet.set_command(sc["thrust"], sc["lift"], sc["bank"])
    fleet.advance(duration, substep)
    return fleet


class TestAgainstEq5:
    def test_positions_match_eq5(self, scenario):
        """Positions and (V, chi, gamma) agree with (5) to 1e-6 after 2 s at a 1 ms substep."""
        fleet = flown(scenario, 1e-3)
        final = scenario["final"]
        np.testing.assert_allclose(fleet.position, final[:, :3], atol=1e-6)
        assert fleet.time == pytest.approx(2.0)
        speed, chi, gamma = fleet.flight_path()
        np.testing.assert_allclose(speed, final[:, 3], atol=1e-8)
        np.testing.assert_allclose(np.angle(np.exp(1j * (chi - final[:, 4]))), 0.0, atol=1e-8)
        np.testing.assert_allclose(gamma, final[:, 5], atol=1e-8)

    def test_drag_matches_eq5_with_drag(self, scenario):
        """drag_per_m = k adds -k V^2 to dV/dt of (5) (a drag force along -e_V)."""
        n = scenario["n"]
        k = np.linspace(0.005, 0.03, n)
        fleet = FixedWingFleet(scenario["mass"], [VehicleLimits()] * n, scenario["position"], scenario["velocity"],
                               A, B, C, np.zeros((n, 3)), ConstantInput(n, 0.0), g=G, drag_per_m=k)
        fleet.set_command(scenario["thrust"], scenario["lift"], scenario["bank"])
        fleet.advance(2.0, 1e-3)
        speed0 = np.linalg.norm(scenario["velocity"], axis=1)
        chi0 = np.arctan2(scenario["velocity"][:, 1], scenario["velocity"][:, 0])
        gamma0 = np.arcsin(scenario["velocity"][:, 2] / speed0)
        y0 = np.column_stack([scenario["position"], speed0, chi0, gamma0]).ravel()
        sol = solve_ivp(eq5, (0.0, 2.0), y0, method="DOP853", rtol=1e-12, atol=1e-12,
                        args=(scenario["thrust"], scenario["lift"], scenario["bank"], scenario["mass"], k))
        final = sol.y[:, -1].reshape(n, 6)
        np.testing.assert_allclose(fleet.position, final[:, :3], atol=1e-6)
        assert np.abs(final[:, :3] - scenario["final"][:, :3]).max() > 0.1  # the drag matters

    def test_rk4_is_fourth_order(self, scenario):
        """Halving the substep shrinks the position error about 16 times."""
        final = scenario["final"][:, :3]
        errors = [np.abs(flown(scenario, h).position - final).max() for h in (0.1, 0.05, 0.025)]
        assert errors[-1] > 1e-9  # still well above the reference's own error
        for coarse, fine in zip(errors[:-1], errors[1:]):
            assert 12.0 < coarse / fine < 20.0

    def test_advance_splits_into_equal_substeps(self, scenario):
        """advance(0.05, 0.02) takes three equal steps: the same as advance(0.05, 0.05/3)."""
        a = make_fleet(scenario)
        b = make_fleet(scenario)
        a.advance(0.05, 0.02)
        b.advance(0.05, 0.05 / 3)
        np.testing.assert_allclose(a.position, b.position, atol=1e-14)
        assert a.time == pytest.approx(0.05)


class TestSaturation:
    def test_commands_are_clipped_and_flagged(self, scenario):
        """Thrust, bank and load factor are clipped to each vehicle's limits; .saturated says which vehicles."""
        n = scenario["n"]
        mass = scenario["mass"]
        lim = VehicleLimits(thrust_max_n=10.0, reverse_thrust=False, bank_max_rad=0.5, load_factor_min=-1.0,
                            load_factor_max=3.0)
        fleet = make_fleet(scenario, limits=[lim] * (n - 1) + [VehicleLimits()])
        thrust = np.array([12.0, -1.0, 5.0, 5.0, 50.0])
        bank = np.array([0.1, 0.1, 0.7, -0.2, 2.0])
        n_load = np.array([1.0, 1.0, 1.0, 4.0, 9.0])
        flags = fleet.set_command(thrust, n_load * mass * G, bank)
        np.testing.assert_array_equal(flags, [True, True, True, True, False])
        np.testing.assert_array_equal(fleet.saturated, flags)
        np.testing.assert_allclose(fleet.thrust, [10.0, 0.0, 5.0, 5.0, 50.0])
        np.testing.assert_allclose(fleet.bank, [0.1, 0.1, 0.5, -0.2, 2.0])
        np.testing.assert_allclose(fleet.lift / (mass * G), [1.0, 1.0, 1.0, 3.0, 9.0])
        # Within limits again: the flags clear.
        np.testing.assert_array_equal(fleet.set_command(np.ones(n), mass * G, np.zeros(n)), False)

    def test_clipped_command_is_what_is_flown(self, scenario):
        """A clipped command flies exactly like the limit value commanded directly."""
        n = scenario["n"]
        lim = [VehicleLimits(thrust_max_n=5.0, bank_max_rad=0.3, load_factor_max=1.2)] * n
        a, b = make_fleet(scenario, limits=lim), make_fleet(scenario, limits=lim)
        mg = scenario["mass"] * G
        a.set_command(np.full(n, 100.0), 3 * mg, np.full(n, 1.0))
        b.set_command(np.full(n, 5.0), 1.2 * mg, np.full(n, 0.3))
        a.advance(0.5, 0.01)
        b.advance(0.5, 0.01)
        np.testing.assert_array_equal(a.position, b.position)
        assert a.saturated.all() and not b.saturated.any()

    def test_reverse_thrust(self, scenario):
        n = scenario["n"]
        fleet = make_fleet(scenario, limits=[VehicleLimits(thrust_max_n=4.0, reverse_thrust=True)] * n)
        flags = fleet.set_command(np.array([-3.0, -5.0, 5.0, 0.0, 4.0]), scenario["mass"] * G, np.zeros(n))
        np.testing.assert_allclose(fleet.thrust, [-3.0, -4.0, 4.0, 0.0, 4.0])
        np.testing.assert_array_equal(flags, [False, True, True, False, False])

    @pytest.mark.filterwarnings("error::RuntimeWarning")
    def test_non_finite_command_keeps_previous(self, scenario):
        n = scenario["n"]
        fleet = make_fleet(scenario)
        fleet.set_command(np.ones(n), np.full(n, 20.0), np.full(n, 0.1))
        fleet.set_command(np.array([2.0, np.nan, 2.0, 2.0, np.inf]), np.full(n, 30.0), np.full(n, 0.2))
        np.testing.assert_allclose(fleet.thrust, [2.0, 1.0, 2.0, 2.0, 1.0])
        np.testing.assert_allclose(fleet.lift, [30.0, 20.0, 30.0, 30.0, 20.0])
        np.testing.assert_allclose(fleet.bank, [0.2, 0.1, 0.2, 0.2, 0.1])

    def test_stall_flag(self, scenario):
        n = scenario["n"]
        fleet = make_fleet(scenario, limits=[VehicleLimits(stall_speed_mps=12.0)] * n)
        np.testing.assert_array_equal(fleet.stalled(), np.linalg.norm(scenario["velocity"], axis=1) < 12.0)


class TestExosystem:
    def test_free_response_is_matrix_exponential(self, scenario):
        """With w = 0, delta(t) = expm(A t) delta0 and d = C delta."""
        rng = np.random.default_rng(3)
        delta0 = rng.uniform(-1, 1, (scenario["n"], 3))
        fleet = make_fleet(scenario, delta0=delta0)
        fleet.advance(2.0, 1e-3)
        expected = delta0 @ sla.expm(A * 2.0).T
        np.testing.assert_allclose(fleet.delta, expected, atol=1e-11)
        np.testing.assert_allclose(fleet.disturbance(), expected @ C.T, atol=1e-11)

    def test_constant_input_response(self, scenario):
        """With constant w, delta(t) = expm(A t) delta0 + int_0^t expm(A s) ds B w."""
        n = scenario["n"]
        delta0 = np.full((n, 3), 0.3)
        fleet = make_fleet(scenario, delta0=delta0, w=ConstantInput(n, 1.5))
        fleet.advance(1.5, 1e-3)
        big = np.zeros((4, 4))
        big[:3, :3], big[:3, 3:] = A, B
        e = sla.expm(big * 1.5)
        expected = delta0 @ e[:3, :3].T + 1.5 * e[:3, 3]
        np.testing.assert_allclose(fleet.delta, expected, atol=1e-11)

    def test_disturbance_enters_acceleration(self, scenario):
        """A constant d = C delta (A = 0) adds d t^2 / 2 to the position of an undisturbed flight."""
        n = scenario["n"]
        d = np.array([0.5, -0.3, 0.2])
        kwargs = dict(mass=scenario["mass"], limits=[VehicleLimits()] * n, position=np.zeros((n, 3)),
                      velocity=np.zeros((n, 3)), A=np.zeros((3, 3)), B=B, C=C, disturbance_input=ConstantInput(n, 0.0))
        calm = FixedWingFleet(delta0=np.zeros((n, 3)), **kwargs)
        windy = FixedWingFleet(delta0=np.tile(d, (n, 1)), **kwargs)
        for fleet in (calm, windy):
            fleet.advance(1.0, 1e-2)
        np.testing.assert_allclose(windy.position - calm.position, np.tile(d / 2, (n, 1)), atol=1e-12)

    def test_inputs(self):
        """SineInput, ConstantInput and RandomInput give the documented signals."""
        np.testing.assert_allclose(SineInput(2, [1.0], 0.5 * np.pi)(1.0), [1.0])
        np.testing.assert_allclose(ConstantInput(3, 2.0)(7.0), np.full((3, 1), 2.0))
        r = RandomInput(4, [2.0], hold_s=0.1, seed=5)
        assert r(0.01).shape == (4, 1) and np.all(np.abs(r(0.33)) <= 2.0)
        np.testing.assert_array_equal(r(0.01), r(0.09))
        assert not np.array_equal(r(0.05), r(0.15))


class TestLowSpeed:
    def test_from_rest_flies_the_commanded_direction(self, scenario):
        """From rest, u = G^-1 (a e_V - F) for the commanded (chi, gamma) accelerates along e_V without NaN."""
        n = scenario["n"]
        chi = np.linspace(-2.5, 2.5, n)
        gamma = np.linspace(-0.5, 0.7, n)
        e_v = np.column_stack([np.cos(gamma) * np.cos(chi), np.cos(gamma) * np.sin(chi), np.sin(gamma)])
        accel = 2.0
        mass = scenario["mass"]
        fleet = make_fleet(scenario, velocity=np.zeros((n, 3)), v_floor=1.0)
        start = fleet.position.copy()
        fleet.set_command(mass * (accel + G * np.sin(gamma)), mass * G * np.cos(gamma), np.zeros(n), chi, gamma)
        for _ in range(20):  # through v_floor = 1 m/s at t = 0.5 s
            fleet.advance(0.05, 0.01)
            assert np.all(np.isfinite(fleet.position)) and np.all(np.isfinite(fleet.velocity))
        t = fleet.time
        np.testing.assert_allclose(fleet.velocity, accel * t * e_v, atol=1e-9)
        np.testing.assert_allclose(fleet.position - start, 0.5 * accel * t * t * e_v, atol=1e-9)

    def test_the_axes_freeze_where_the_speed_falls_to_v_floor(self, scenario):
        """Reverse thrust held from 3 m/s along +x: the speed falls through v_floor = 1 m/s, the wind axes
        freeze in the velocity's direction of that instant, and the vehicle goes on accelerating along -x
        without a turn, whatever direction was commanded (the axes switching to it, or back to the velocity's
        once above v_floor again, would turn the acceleration within the held command)."""
        n = scenario["n"]
        mass = scenario["mass"]
        fleet = make_fleet(scenario, velocity=np.tile([3.0, 0.0, 0.0], (n, 1)), v_floor=1.0)
        fleet.set_command(-2.0 * mass, mass * G, np.zeros(n), np.full(n, 1.0), np.zeros(n))
        for _ in range(60):  # 3 s: through 1 m/s at 1 s, through rest at 1.5 s, back to 3 m/s along -x
            fleet.advance(0.05, 0.01)
            expected = np.tile([3.0 - 2.0 * fleet.time, 0.0, 0.0], (n, 1))
            np.testing.assert_allclose(fleet.velocity, expected, atol=1e-9)
        assert fleet.fixed.all()
        np.testing.assert_allclose(fleet.flight_path()[1], 0.0, atol=1e-12)  # the frozen course, not the command's

    def test_below_v_floor_the_commanded_axes_hold_until_the_next_command(self, scenario):
        """From rest with thrust and a sideways lift in the commanded axes (course 0): the acceleration keeps
        its direction past v_floor for as long as that command holds; the next command, above v_floor, puts
        the vehicle on its velocity's axes."""
        n = scenario["n"]
        mass = scenario["mass"]
        fleet = make_fleet(scenario, velocity=np.zeros((n, 3)), v_floor=1.0)
        bank = np.full(n, np.arctan2(1.0, G))  # L sin(mu) = 1 m/s^2 sideways, L cos(mu) = g
        fleet.set_command(np.full(n, 2.0 * mass), mass * np.hypot(G, 1.0) * np.ones(n), bank, np.zeros(n), np.zeros(n))
        fleet.advance(1.0, 0.01)  # past 1 m/s at 0.45 s
        np.testing.assert_allclose(fleet.velocity, np.tile([2.0, 1.0, 0.0], (n, 1)), atol=1e-9)
        assert fleet.fixed.all()
        fleet.set_command(np.full(n, 2.0 * mass), mass * G * np.ones(n), np.zeros(n), np.zeros(n), np.zeros(n))
        assert not fleet.fixed.any()
        np.testing.assert_allclose(fleet.flight_path()[1], np.arctan2(1.0, 2.0))

    def test_at_rest_uses_commanded_direction(self, scenario):
        """At exactly zero speed the reported course and flight-path angle are the commanded ones."""
        n = scenario["n"]
        fleet = make_fleet(scenario, velocity=np.zeros((n, 3)), heading=(0.7, 0.2))
        speed, chi, gamma = fleet.flight_path()
        np.testing.assert_array_equal(speed, 0.0)
        np.testing.assert_allclose(chi, 0.7)
        np.testing.assert_allclose(gamma, 0.2)

    def test_default_command_holds_rest(self, scenario):
        """Before any command (T = 0, L = m g, wings level, heading level) a resting aircraft stays at rest."""
        n = scenario["n"]
        fleet = make_fleet(scenario, velocity=np.zeros((n, 3)), heading=(1.0, 0.0))
        fleet.advance(1.0, 0.01)
        np.testing.assert_allclose(fleet.velocity, 0.0, atol=1e-14)
        np.testing.assert_allclose(fleet.position, scenario["position"], atol=1e-14)

    def test_vertical_climb_above_floor_has_no_nan(self, scenario):
        """Straight up (zero horizontal speed, above v_floor) is regular."""
        n = scenario["n"]
        fleet = make_fleet(scenario, velocity=np.tile([0.0, 0.0, 10.0], (n, 1)))
        fleet.set_command(scenario["mass"] * G * 1.5, np.zeros(n), np.zeros(n))
        fleet.advance(0.5, 0.01)
        np.testing.assert_allclose(fleet.velocity[:, 2], 10.0 + 0.5 * G * 0.5, rtol=1e-12)
        np.testing.assert_allclose(fleet.velocity[:, :2], 0.0, atol=1e-12)
