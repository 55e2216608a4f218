"""Tests of gcs.control.model: the point-mass model (5)-(7), allocation (47) and limits.

Reference values are computed here from the paper's equations, not from the
module: (5) is written out below and differentiated numerically, and the
printed (7) is typed in from the paper for comparison.
"""

import numpy as np
import pytest

from gcs.control import model

G = model.GRAVITY


def e_v(chi, gamma):
    """Velocity direction of (5): [cos g cos c, cos g sin c, sin g], shape (..., 3)."""
    return np.stack([np.cos(gamma) * np.cos(chi), np.cos(gamma) * np.sin(chi), np.sin(gamma)], axis=-1)


def corrected_g(chi, gamma, g=G):
    """g [e_V, e_chi, e_gamma] of docs/scheme.md's corrected (7), shape (N, 3, 3)."""
    e_chi = np.stack([-np.sin(chi), np.cos(chi), 0 * chi], axis=-1)
    e_gamma = np.stack([-np.sin(gamma) * np.cos(chi), -np.sin(gamma) * np.sin(chi), np.cos(gamma)], axis=-1)
    return g * np.stack([e_v(chi, gamma), e_chi, e_gamma], axis=-1)


def rhs5(state, thrust, lift, bank, mass, g=G):
    """Right-hand side of the paper's (5) for state (x, y, z, V, chi, gamma), shape (N, 6)."""
    _, _, _, v, chi, gamma = state.T
    return np.stack([
        v * np.cos(gamma) * np.cos(chi),
        v * np.cos(gamma) * np.sin(chi),
        v * np.sin(gamma),
        (thrust - mass * g * np.sin(gamma)) / mass,
        lift * np.sin(bank) / (mass * v * np.cos(gamma)),
        (lift * np.cos(bank) - mass * g * np.cos(gamma)) / (mass * v),
    ], axis=1)


def printed_g7(chi, gamma, g=G):
    """The input matrix (7) exactly as printed in the paper."""
    cc, sc, cg, sg = np.cos(chi), np.sin(chi), np.cos(gamma), np.sin(gamma)
    return g * np.array([
        [cg * cc, -sg, -cg * sc],
        [sg * cc, cg, -sg * sc],
        [sg, 0.0, cg],
    ])


@pytest.fixture
def rng():
    return np.random.default_rng(20260105)


def random_states(rng, n):
    state = np.zeros((n, 6))
    state[:, :3] = rng.uniform(-100, 100, (n, 3))
    state[:, 3] = rng.uniform(5.0, 60.0, n)
    state[:, 4] = rng.uniform(-np.pi, np.pi, n)
    state[:, 5] = rng.uniform(-1.3, 1.3, n)
    mass = rng.uniform(0.5, 20.0, n)
    thrust = rng.uniform(-2.0, 3.0, n) * mass * G
    lift = rng.uniform(-3.0, 6.0, n) * mass * G
    bank = rng.uniform(-np.pi, np.pi, n)
    return state, mass, thrust, lift, bank


class TestModelEquation:
    def test_finite_difference_of_eq5_equals_f_plus_g_u(self, rng):
        """d(V e_V)/dt along the flow of (5) equals F + G u at 1000 random states."""
        n = 1000
        state, mass, thrust, lift, bank = random_states(rng, n)
        f = rhs5(state, thrust, lift, bank, mass)
        h = 1e-5

        def velocity(s):
            return s[:, 3:4] * e_v(s[:, 4], s[:, 5])

        numeric = (velocity(state + h * f) - velocity(state - h * f)) / (2 * h)
        u = np.stack([thrust, lift * np.sin(bank), lift * np.cos(bank)], axis=1) / (mass * G)[:, None]
        accel = model.acceleration(u, state[:, 4], state[:, 5])
        scale = np.linalg.norm(numeric, axis=1, keepdims=True)
        np.testing.assert_allclose(accel / scale, numeric / scale, rtol=0, atol=1e-6)
        # The position rows of (5) are the velocity V e_V.
        np.testing.assert_allclose(f[:, :3], velocity(state), rtol=1e-12)

    def test_finite_difference_with_drag(self, rng):
        """With quadratic drag (dV/dt gains -k V^2), F = [0, 0, -g] - k |v| v reproduces (5)."""
        n = 300
        state, mass, thrust, lift, bank = random_states(rng, n)
        k = rng.uniform(0.0, 0.05, n)
        f = rhs5(state, thrust, lift, bank, mass)
        f[:, 3] -= k * state[:, 3] ** 2
        h = 1e-5

        def velocity(s):
            return s[:, 3:4] * e_v(s[:, 4], s[:, 5])

        numeric = (velocity(state + h * f) - velocity(state - h * f)) / (2 * h)
        u = np.stack([thrust, lift * np.sin(bank), lift * np.cos(bank)], axis=1) / (mass * G)[:, None]
        drift = model.drift(velocity(state), G, k)
        np.testing.assert_allclose(drift, [0, 0, -G] - (k * state[:, 3])[:, None] * velocity(state), rtol=1e-14)
        accel = model.acceleration(u, state[:, 4], state[:, 5], G, drift)
        scale = np.linalg.norm(numeric, axis=1, keepdims=True)
        np.testing.assert_allclose(accel / scale, numeric / scale, rtol=0, atol=1e-6)
        np.testing.assert_allclose(model.equivalent_input(accel, state[:, 4], state[:, 5], G, drift), u, atol=1e-10)

    def test_drift_term_is_gravity(self):
        """F of (6) is [0, 0, -g]: zero equivalent input gives free fall."""
        np.testing.assert_allclose(model.gravity_vector(), [0.0, 0.0, -G])
        a = model.acceleration(np.zeros((2, 3)), np.array([0.3, -2.0]), np.array([0.1, -0.4]))
        np.testing.assert_allclose(a, [[0, 0, -G], [0, 0, -G]])

    def test_level_trim_input_holds_speed_and_height(self):
        """u = (sin gamma, 0, cos gamma) cancels gravity: zero acceleration in any direction."""
        chi = np.array([0.0, 1.0, -2.5, 3.0])
        gamma = np.array([0.0, 0.3, -0.6, 1.2])
        u = np.stack([np.sin(gamma), np.zeros(4), np.cos(gamma)], axis=1)
        np.testing.assert_allclose(model.acceleration(u, chi, gamma), 0.0, atol=1e-12)


class TestInputMatrix:
    def test_inverse_is_transpose_over_g_squared(self, rng):
        """G^-1 = G^T / g^2 and det G = g^3 at random angles."""
        chi = rng.uniform(-np.pi, np.pi, 200)
        gamma = rng.uniform(-np.pi / 2, np.pi / 2, 200)
        g_mat = model.input_matrix(chi, gamma)
        np.testing.assert_allclose(np.linalg.det(g_mat), G**3, rtol=1e-12)
        np.testing.assert_allclose(model.input_matrix_inverse(chi, gamma), np.linalg.inv(g_mat), atol=1e-12)
        np.testing.assert_allclose(np.swapaxes(g_mat, 1, 2) / G**2, np.linalg.inv(g_mat), atol=1e-12)

    def test_columns_are_the_wind_axes(self, rng):
        """G = g [e_V, e_chi, e_gamma] with e_chi = [-sin c, cos c, 0] and e_gamma = d e_V / d gamma."""
        chi = rng.uniform(-np.pi, np.pi, 50)
        gamma = rng.uniform(-1.5, 1.5, 50)
        r = model.wind_axes(chi, gamma)
        np.testing.assert_allclose(model.input_matrix(chi, gamma), corrected_g(chi, gamma), atol=1e-14)
        np.testing.assert_allclose(r[:, :, 0], e_v(chi, gamma), atol=1e-15)
        np.testing.assert_allclose(r[:, :, 1], np.stack([-np.sin(chi), np.cos(chi), 0 * chi], axis=1), atol=1e-15)
        h = 1e-6
        de_dgamma = (e_v(chi, gamma + h) - e_v(chi, gamma - h)) / (2 * h)
        np.testing.assert_allclose(r[:, :, 2], de_dgamma, atol=1e-9)

    def test_equivalent_input_inverts_acceleration(self, rng):
        """equivalent_input(F + G u) returns u."""
        chi = rng.uniform(-np.pi, np.pi, 30)
        gamma = rng.uniform(-1.5, 1.5, 30)
        u = rng.normal(size=(30, 3))
        accel = np.einsum("nij,nj->ni", corrected_g(chi, gamma), u) + [0.0, 0.0, -G]
        np.testing.assert_allclose(model.equivalent_input(accel, chi, gamma), u, atol=1e-12)

    def test_written_out_forms_equal_the_matrix_forms(self, rng):
        """acceleration and equivalent_input (summed out) equal G u + F and G^-1 (a - F) with the matrices."""
        chi, gamma = rng.uniform(-np.pi, np.pi, 40), rng.uniform(-1.5, 1.5, 40)
        u, v = rng.normal(size=(40, 3)), rng.normal(scale=20.0, size=(40, 3))
        for k in (0.0, 0.003, rng.uniform(0, 0.01, 40)):
            f = model.drift(v, G, k)
            np.testing.assert_allclose(f, [0.0, 0.0, -G] - np.reshape(k, (-1, 1)) * np.linalg.norm(v, axis=1,
                                                                                                 keepdims=True) * v)
            a = model.acceleration(u, chi, gamma, G, f)
            np.testing.assert_allclose(a, np.einsum("nij,nj->ni", model.input_matrix(chi, gamma, G), u) + f,
                                       rtol=1e-13, atol=1e-12)
            np.testing.assert_allclose(model.equivalent_input(a, chi, gamma, G, f),
                                       np.einsum("nij,nj->ni", model.input_matrix_inverse(chi, gamma, G), a - f),
                                       rtol=1e-12, atol=1e-12)

    @pytest.mark.parametrize("sign", [1.0, -1.0])
    def test_printed_g7_is_singular_at_90_degrees(self, rng, sign):
        """The printed (7) is singular at chi - gamma = +-90 deg; the corrected G is not."""
        for gamma in rng.uniform(-1.4, 1.4, 10):
            chi = gamma + sign * np.pi / 2
            printed = printed_g7(chi, gamma)
            assert np.linalg.svd(printed, compute_uv=False).min() < 1e-12 * G
            corrected = model.input_matrix(np.array([chi]), np.array([gamma]))[0]
            np.testing.assert_allclose(np.linalg.svd(corrected, compute_uv=False), G, rtol=1e-12)

    def test_printed_g7_matches_only_when_chi_equals_gamma(self, rng):
        """The printed (7) equals the corrected G when chi == gamma and differs in four entries otherwise."""
        for angle in rng.uniform(-1.5, 1.5, 20):
            corrected = model.input_matrix(np.array([angle]), np.array([angle]))[0]
            np.testing.assert_allclose(printed_g7(angle, angle), corrected, atol=1e-12)
        wrong = {(0, 1), (0, 2), (1, 0), (1, 1)}
        for chi, gamma in zip(rng.uniform(-np.pi, np.pi, 20), rng.uniform(-1.5, 1.5, 20)):
            corrected = model.input_matrix(np.array([chi]), np.array([gamma]))[0]
            differs = np.abs(printed_g7(chi, gamma) - corrected) > 1e-6
            assert {tuple(ij) for ij in np.argwhere(differs)} == wrong


class TestAllocation:
    def test_round_trip_random(self, rng):
        """deallocate(allocate(u)) == u, with and without negative lift."""
        u = rng.normal(scale=2.0, size=(500, 3))
        mass = rng.uniform(0.5, 10.0, 500)
        for negative_lift in (False, True):
            alloc = model.allocate(u, mass, negative_lift=negative_lift)
            np.testing.assert_allclose(model.deallocate(alloc, mass), u, atol=1e-12)
            np.testing.assert_allclose(alloc.thrust, u[:, 0] * mass * G, rtol=1e-14)
            np.testing.assert_allclose(np.abs(alloc.lift), mass * G * np.hypot(u[:, 1], u[:, 2]), rtol=1e-13)

    def test_positive_lift_uses_atan2(self, rng):
        """Without negative lift: mu = atan2(u_y, u_z) and L = m g sqrt(u_y^2 + u_z^2) >= 0."""
        u = rng.normal(size=(300, 3))
        u[:100, 2] = -np.abs(u[:100, 2])  # pushing over
        mass = np.full(300, 2.0)
        alloc = model.allocate(u, mass, negative_lift=False)
        assert np.all(alloc.lift >= 0)
        np.testing.assert_allclose(alloc.bank, np.arctan2(u[:, 1], u[:, 2]), atol=1e-15)
        np.testing.assert_allclose(alloc.lift, 2.0 * G * np.hypot(u[:, 1], u[:, 2]), rtol=1e-14)
        assert np.all(np.abs(alloc.bank[:100]) > np.pi / 2)

    def test_negative_lift_keeps_bank_within_90_degrees(self, rng):
        """With negative lift and u_z < 0: L < 0, |mu| <= 90 deg and the same (u_y, u_z) is produced."""
        u = rng.normal(size=(300, 3))
        u[:, 2] = -np.abs(u[:, 2]) - 1e-3
        mass = np.full(300, 3.0)
        alloc = model.allocate(u, mass, negative_lift=True)
        assert np.all(alloc.lift < 0)
        assert np.all(np.abs(alloc.bank) <= np.pi / 2)
        np.testing.assert_allclose(alloc.bank, np.arctan2(-u[:, 1], -u[:, 2]), atol=1e-15)
        np.testing.assert_allclose(alloc.lift * np.sin(alloc.bank), 3.0 * G * u[:, 1], atol=1e-12)
        np.testing.assert_allclose(alloc.lift * np.cos(alloc.bank), 3.0 * G * u[:, 2], atol=1e-12)

    def test_zero_lift_has_the_bank_it_is_given(self):
        """Lift within the QP's tolerance of zero: on the lift floor a u_z of -3e-9 gives atan2 180 degrees, a
        roll set-point of inverted flight; zero lift gets the bank given (wings level without one)."""
        u = np.array([[0.68, 8.9e-17, -3.1e-9], [0.5, -4e-17, 2e-10], [0.3, 0.2, 1.0]])
        alloc = model.allocate(u, np.ones(3), negative_lift=False)
        np.testing.assert_array_equal(alloc.bank[:2], 0.0)
        assert alloc.bank[2] == np.arctan2(0.2, 1.0)
        held = model.allocate(u, np.ones(3), negative_lift=False, zero_lift_bank=np.array([0.3, -0.2, 0.9]))
        np.testing.assert_array_equal(held.bank, [0.3, -0.2, np.arctan2(0.2, 1.0)])
        np.testing.assert_allclose(model.deallocate(held, np.ones(3)), u, atol=1e-8)

    def test_near_the_sectors_apex_the_bank_is_the_one_given(self):
        """Within the tolerance of the upright sector's apex (u_z a rounding error below 0, u_y one beside it) atan2
        gives a bank of 150 degrees; allocate() gives it the bank passed for zero lift, and saturate() gives a
        command it moves onto the apex that bank too."""
        lim = model.FleetLimits.of([model.InputLimits(thrust_max_n=20.0, reverse_thrust=False,
                                                      bank_max_rad=np.radians(45), load_factor_min=0.0,
                                                      load_factor_max=3.0)] * 2)
        mass, hold = np.full(2, 3.0), np.array([0.2, -0.1])
        u = np.array([[0.5, 5e-7, -9e-7], [0.5, 0.3, 1.0]])
        assert np.degrees(np.arctan2(u[0, 1], u[0, 2])) > 149
        alloc = model.allocate(u, mass, G, negative_lift=False, zero_lift_bank=hold)
        assert alloc.bank[0] == 0.2 and alloc.bank[1] == np.arctan2(0.3, 1.0)
        out, sat = model.saturate(alloc, mass, lim, G, zero_lift_bank=hold)
        assert out.bank[0] == 0.2 and not sat.any[0]
        below = model.allocate(np.array([[0.5, 0.0, -1e-3], [0.5, 0.0, -1e-3]]), mass, G, negative_lift=False)
        assert np.degrees(below.bank[0]) == 180.0
        out, _ = model.saturate(below, mass, lim, G, zero_lift_bank=hold)
        np.testing.assert_array_equal(out.bank, hold)
        assert np.all(np.abs(out.lift) < 1e-9)

    def test_negative_lift_is_per_vehicle(self):
        """negative_lift may differ by vehicle; u_z >= 0 always gives L >= 0."""
        u = np.array([[0.0, 0.5, -1.0], [0.0, 0.5, -1.0], [0.0, 0.5, 1.0]])
        alloc = model.allocate(u, np.ones(3), negative_lift=np.array([True, False, True]))
        assert alloc.lift[0] < 0 and alloc.lift[1] > 0 and alloc.lift[2] > 0
        np.testing.assert_allclose(alloc.bank, [np.arctan2(-0.5, 1.0), np.arctan2(0.5, -1.0), np.arctan2(0.5, 1.0)])

    def test_wings_level_is_regular(self):
        """u_y = 0 gives mu = 0 and L = m g u_z, where the printed (47) L = u_y m g / sin(mu) is 0/0."""
        u = np.array([[0.2, 0.0, 1.0], [0.0, 0.0, 2.5], [0.1, 0.0, 0.0]])
        mass = np.array([1.0, 2.0, 4.0])
        alloc = model.allocate(u, mass, negative_lift=False)
        np.testing.assert_array_equal(alloc.bank, 0.0)
        np.testing.assert_allclose(alloc.lift, mass * G * u[:, 2])
        assert np.all(np.isfinite(alloc.lift))
        np.testing.assert_allclose(model.deallocate(alloc, mass), u, atol=1e-15)
        with np.errstate(invalid="ignore", divide="ignore"):
            printed_mu = np.arctan(u[:, 1] / u[:, 2])
            printed_lift = u[:, 1] * mass * G / np.sin(printed_mu)
        assert np.all(np.isnan(printed_lift))


class TestFlightPath:
    @pytest.mark.parametrize("velocity, chi, gamma", [
        ([10.0, 0.0, 0.0], 0.0, 0.0),  # east
        ([0.0, 10.0, 0.0], np.pi / 2, 0.0),  # north
        ([0.0, -10.0, 0.0], -np.pi / 2, 0.0),  # south
        ([10.0, 0.0, 3.0], 0.0, np.arctan2(3.0, 10.0)),  # east, climbing
        ([0.0, 10.0, -4.0], np.pi / 2, -np.arctan2(4.0, 10.0)),  # north, descending
        ([3.0, 3.0, 0.0], np.pi / 4, 0.0),  # north-east
    ])
    def test_headings_in_enu(self, velocity, chi, gamma):
        """chi is measured from +x (east) towards +y (north); gamma is positive when climbing."""
        speed, c, g = model.flight_path(np.array([velocity]))
        np.testing.assert_allclose(speed, np.linalg.norm(velocity))
        np.testing.assert_allclose(c, chi, atol=1e-15)
        np.testing.assert_allclose(g, gamma, atol=1e-15)

    def test_west_is_plus_or_minus_pi(self):
        """Flying west gives |chi| = pi."""
        _, chi, gamma = model.flight_path(np.array([[-10.0, 0.0, 0.0]]))
        np.testing.assert_allclose(np.abs(chi), np.pi)
        np.testing.assert_allclose(gamma, 0.0)

    def test_angles_reconstruct_velocity(self, rng):
        """V e_V(chi, gamma) gives back the velocity vector."""
        v = rng.normal(scale=20.0, size=(200, 3))
        v = v[np.linalg.norm(v, axis=1) > 1.0]
        speed, chi, gamma = model.flight_path(v)
        np.testing.assert_allclose(speed[:, None] * e_v(chi, gamma), v, atol=1e-12)

    def test_fallback_below_floor(self):
        """Below v_floor the fallback direction is returned; at zero velocity nothing is NaN."""
        v = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1], [0.0, -5.0, 0.0], [0.0, 0.0, -0.99]])
        speed, chi, gamma = model.flight_path(v, np.array([0.5, 0.6, 0.7, 0.8]), np.array([0.1, 0.2, 0.3, 0.4]),
                                              v_floor=1.0)
        assert np.all(np.isfinite(speed)) and np.all(np.isfinite(chi)) and np.all(np.isfinite(gamma))
        np.testing.assert_allclose(speed, np.linalg.norm(v, axis=1))
        np.testing.assert_allclose(chi, [0.5, 0.6, -np.pi / 2, 0.8])
        np.testing.assert_allclose(gamma, [0.1, 0.2, 0.0, 0.4])

    def test_scalar_fallback_and_floor_zero(self):
        """A scalar fallback applies to every slow vehicle; v_floor = 0 always uses the velocity."""
        v = np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
        _, chi, gamma = model.flight_path(v, 1.0, -0.2, v_floor=2.0)
        np.testing.assert_allclose(chi, [1.0, 1.0])
        np.testing.assert_allclose(gamma, [-0.2, -0.2])
        _, chi, _ = model.flight_path(v, 1.0, -0.2, v_floor=0.0)
        np.testing.assert_allclose(chi[1], np.pi / 2)


class TestSaturation:
    def _alloc(self, thrust, lift, bank):
        return model.Allocation(thrust=np.asarray(thrust, float), lift=np.asarray(lift, float),
                                bank=np.asarray(bank, float))

    def test_unlimited_changes_nothing(self, rng):
        """Default limits clip nothing and flag nothing."""
        alloc = self._alloc(rng.normal(size=5) * 100, rng.normal(size=5) * 100, rng.uniform(-3, 3, 5))
        out, sat = model.saturate(alloc, np.ones(5), [model.InputLimits()] * 5)
        np.testing.assert_array_equal(out.thrust, alloc.thrust)
        np.testing.assert_allclose(out.lift, alloc.lift, rtol=1e-14)
        np.testing.assert_array_equal(out.bank, alloc.bank)
        assert not sat.any.any()
        assert model.InputLimits().unlimited
        assert not model.InputLimits(bank_max_rad=1.0).unlimited

    def test_thrust_limits(self):
        """Thrust is clipped to [0, T_max], or to [-T_max, T_max] with reverse thrust."""
        lim_fwd = model.InputLimits(thrust_max_n=10.0, reverse_thrust=False)
        lim_rev = model.InputLimits(thrust_max_n=10.0, reverse_thrust=True)
        thrust = [12.0, -3.0, 5.0, 10.0, 12.0, -3.0, -12.0, -10.0]
        limits = [lim_fwd] * 4 + [lim_rev] * 4
        out, sat = model.saturate(self._alloc(thrust, np.full(8, G), np.zeros(8)), np.ones(8), limits)
        np.testing.assert_allclose(out.thrust, [10.0, 0.0, 5.0, 10.0, 10.0, -3.0, -10.0, -10.0])
        np.testing.assert_array_equal(sat.thrust, [True, True, False, False, True, False, True, False])
        assert not sat.bank.any() and not sat.load_factor.any()
        np.testing.assert_array_equal(sat.any, sat.thrust)

    def test_bank_limit(self):
        """A bank beyond +-mu_max goes to the nearest flyable input: the edge of the sector, with the lift
        that is the projection of the asked one onto it (L cos(mu - mu_max)), flagged only where it acted."""
        mu_max = np.radians(45.0)
        bank = np.radians([50.0, -60.0, 45.0, -30.0, 0.0])
        out, sat = model.saturate(self._alloc(np.zeros(5), np.full(5, 2 * G), bank), np.full(5, 2.0),
                                  [model.InputLimits(bank_max_rad=mu_max)] * 5)
        np.testing.assert_allclose(out.bank, [mu_max, -mu_max, mu_max, np.radians(-30.0), 0.0])
        np.testing.assert_array_equal(sat.bank, [True, True, False, False, False])
        np.testing.assert_allclose(out.lift, 2 * G * np.cos(np.radians([5.0, 15.0, 0.0, 0.0, 0.0])))

    def test_push_over_keeps_its_sign(self):
        """Saturation is a projection: a push-over u = (., 0, -0.5) with negative lift disallowed and the bank
        limited is flown as zero lift, (., 0, 0), not as a pull-up (., 0.35, 0.35) as a bank clip with the
        lift held would fly it (docs/scheme.md, "Allocation (47)")."""
        lim = model.InputLimits(bank_max_rad=np.radians(45.0), load_factor_min=0.0, load_factor_max=3.0)
        u = np.array([[0.1, 0.0, -0.5], [0.1, 0.3, -0.5]])
        alloc = model.allocate(u, np.ones(2), G, negative_lift=False)
        out, sat = model.saturate(alloc, np.ones(2), [lim] * 2)
        flown = model.deallocate(out, np.ones(2), G)
        np.testing.assert_allclose(flown[0], [0.1, 0.0, 0.0], atol=1e-12)
        assert flown[1, 2] <= np.abs(flown[1, 1]) + 1e-12 and flown[1, 2] < 0.2  # the sector's edge, near 0
        np.testing.assert_allclose(flown[1], model.project_input(u[1:], np.ones(1), [lim])[0], atol=1e-12)
        assert sat.any.all()

    def test_projection_is_nearest(self, rng):
        """project_input returns a flyable point no farther than any other flyable point tried."""
        lim = model.InputLimits(thrust_max_n=7.0, reverse_thrust=False, bank_max_rad=np.radians(40.0),
                                load_factor_min=-0.5, load_factor_max=2.5)
        u = rng.normal(scale=2.0, size=(200, 3))
        p = model.project_input(u, np.ones(200), [lim] * 200, G)
        # random flyable candidates
        n = rng.uniform(-0.5, 2.5, size=(200, 2000))
        mu = rng.uniform(-np.radians(40), np.radians(40), size=(200, 2000))
        cand_y, cand_z = n * np.sin(mu), n * np.cos(mu)
        best = np.hypot(cand_y - u[:, 1:2], cand_z - u[:, 2:3]).min(axis=1)
        assert np.all(np.hypot(p[:, 1] - u[:, 1], p[:, 2] - u[:, 2]) <= best + 1e-9)
        np.testing.assert_allclose(p[:, 0], np.clip(u[:, 0], 0.0, 7.0 / G))
        again = model.project_input(p, np.ones(200), [lim] * 200, G)
        np.testing.assert_allclose(again, p, atol=1e-12)  # flyable points stay put

    def test_load_factor_limits(self):
        """L / (m g) is clipped to [n_min, n_max] and flagged only where it was outside."""
        lim = model.InputLimits(load_factor_min=-1.0, load_factor_max=4.0)
        mass = np.array([2.0, 2.0, 2.0, 2.0, 3.0])
        n = np.array([5.0, -2.0, 4.0, 0.5, -1.0])
        out, sat = model.saturate(self._alloc(np.zeros(5), n * mass * G, np.zeros(5)), mass, [lim] * 5)
        np.testing.assert_allclose(out.lift / (mass * G), [4.0, -1.0, 4.0, 0.5, -1.0])
        np.testing.assert_array_equal(sat.load_factor, [True, True, False, False, False])

    def test_mixed_vehicles(self):
        """Each vehicle uses its own limits; a limit on one does not affect another."""
        limits = [model.InputLimits(thrust_max_n=5.0, reverse_thrust=False, bank_max_rad=0.5,
                                    load_factor_min=0.0, load_factor_max=2.0), model.InputLimits()]
        alloc = self._alloc([7.0, 7.0], [3 * G, 3 * G], [0.8, 0.8])
        out, sat = model.saturate(alloc, np.ones(2), limits)
        np.testing.assert_allclose(out.thrust, [5.0, 7.0])
        np.testing.assert_allclose(out.bank, [0.5, 0.8])
        np.testing.assert_allclose(out.lift, [2 * G, 3 * G])  # 3 g at 0.8 rad projects to the 2 g arc at 0.5
        np.testing.assert_array_equal(sat.any, [True, False])
        np.testing.assert_array_equal([sat.thrust[0], sat.bank[0], sat.load_factor[0]], [True, True, True])
