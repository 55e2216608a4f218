"""Point-mass fixed-wing model (5)-(7), the allocation (47) and input limits.

Frames and conventions (docs/scheme.md, "The model (5)-(7)"): local ENU, x east, y north, z up.
The course angle chi is measured from +x towards +y, the flight-path angle
gamma is positive up, and the bank angle mu is positive for a turn that
increases chi.  Everything is SI and radians.

Equivalent input, as in the paper::

    u_x = T / (m g),   u_y = L sin(mu) / (m g),   u_z = L cos(mu) / (m g)

Differentiating the velocity vector ``V e_V`` of (5) gives the corrected
form of (6)/(7) (docs/scheme.md, "The model (5)-(7)")::

    dv/dt = F + G u + d,    F = [0, 0, -g],    G = g [e_V, e_chi, e_gamma]

G is ``g`` times a rotation matrix: ``det G = g**3`` and ``G^-1 = G^T / g**2``.
The printed (7) is wrong in four entries and singular at chi - gamma = +-90 deg.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81
"""Standard gravitational acceleration used by default, m/s^2."""


def speed_floor(stall_speed, margin: float) -> np.ndarray:
    """The speed V_min a vehicle keeps: its stall speed plus ``margin``, or 0 for a vehicle without a stall speed;
    m/s.  The robust filter's speed barrier (docs/robust-filter.md) and the forward-speed rows (S7b) beside the
    velocity CBF's rows of docs/scheme.md (S7) keep this one floor.

    Parameters
    ----------
    stall_speed : array_like, shape (N,)
        m/s; 0: none.
    margin : float
        m/s.

    Returns
    -------
    ndarray, shape (N,)
    """
    stall = np.asarray(stall_speed, dtype=float)
    return np.where(stall > 0, stall + margin, 0.0)


def gravity_vector(g: float = GRAVITY) -> np.ndarray:
    """Drift term F of (6): ``[0, 0, -g]``.

    Parameters
    ----------
    g : float
        Gravitational acceleration, m/s^2.

    Returns
    -------
    ndarray, shape (3,)
        F, m/s^2 (ENU, z up).
    """
    return np.array([0.0, 0.0, -g])


def wind_axes(chi: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """Rotation ``R = [e_V, e_chi, e_gamma]`` (columns) for each vehicle.

    The columns of the corrected (7), divided by g (``G = g [e_V, e_chi, e_gamma]``, from
    differentiating ``V e_V`` of (5): docs/scheme.md, "The model (5)-(7)").

    Parameters
    ----------
    chi, gamma : array_like, shape (N,)
        Course and flight-path angles, rad.

    Returns
    -------
    ndarray, shape (N, 3, 3)
        ``R[i] @ [1, 0, 0]`` is the velocity direction e_V; the second column
        e_chi = d e_V / d chi / cos(gamma) points left in level flight, the
        third column e_gamma = d e_V / d gamma points "up" in the wind frame.
    """
    chi = np.asarray(chi, dtype=float)
    gamma = np.asarray(gamma, dtype=float)
    cc, sc = np.cos(chi), np.sin(chi)
    cg, sg = np.cos(gamma), np.sin(gamma)
    r = np.zeros(chi.shape + (3, 3))
    r[..., 0, 0], r[..., 1, 0], r[..., 2, 0] = cg * cc, cg * sc, sg  # e_V
    r[..., 0, 1], r[..., 1, 1] = -sc, cc  # e_chi
    r[..., 0, 2], r[..., 1, 2], r[..., 2, 2] = -sg * cc, -sg * sc, cg  # e_gamma
    return r


def input_matrix(chi: np.ndarray, gamma: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """Input matrix G of (6), corrected (7): ``G = g [e_V, e_chi, e_gamma]``.

    docs/scheme.md, "The model (5)-(7)": the printed (7) is wrong in four entries (it matches only when
    chi == gamma) and singular at chi - gamma = +-90 deg; the corrected G is g
    times a rotation, so ``det G = g^3``.

    Parameters
    ----------
    chi, gamma : array_like, shape (N,)
        Course and flight-path angles, rad.
    g : float
        Gravitational acceleration, m/s^2.

    Returns
    -------
    ndarray, shape (N, 3, 3)
        G, m/s^2 per unit of the equivalent input u (which is in g).
    """
    return g * wind_axes(chi, gamma)


def input_matrix_inverse(chi: np.ndarray, gamma: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """Inverse of the corrected (7): ``G^-1 = G^T / g^2``; G is never singular.

    Parameters
    ----------
    chi, gamma : array_like, shape (N,)
        Course and flight-path angles, rad.
    g : float
        Gravitational acceleration, m/s^2.

    Returns
    -------
    ndarray, shape (N, 3, 3)
        G^-1, s^2/m.
    """
    return np.swapaxes(wind_axes(chi, gamma), -1, -2) / g


def flight_path(
    velocity: np.ndarray,
    fallback_chi: np.ndarray | float = 0.0,
    fallback_gamma: np.ndarray | float = 0.0,
    v_floor: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Speed V, course chi and flight-path angle gamma from velocity vectors.

    The angles of (5) from ``v = V [cos g cos c, cos g sin c, sin g]``.  (5) is
    singular at V = 0.  Below ``v_floor`` the direction of the velocity is
    meaningless, so the given fallback direction (the reference or the
    commanded direction) is returned instead.  The plant uses the same rule
    with the direction the ground station sent, so both sides agree on G.

    Parameters
    ----------
    velocity : array_like, shape (N, 3)
        ENU velocity, m/s.
    fallback_chi, fallback_gamma : float or array_like, shape (N,)
        Direction used where the speed is below ``v_floor``, rad.
    v_floor : float
        Speed below which the fallback direction is used, m/s.

    Returns
    -------
    speed : ndarray, shape (N,)
        V, m/s.
    chi, gamma : ndarray, shape (N,)
        Course and flight-path angle, rad.
    """
    v = np.asarray(velocity, dtype=float)
    speed = np.linalg.norm(v, axis=-1)
    chi = np.arctan2(v[..., 1], v[..., 0])
    gamma = np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1]))
    slow = speed < v_floor
    chi = np.where(slow, fallback_chi, chi)
    gamma = np.where(slow, fallback_gamma, gamma)
    return speed, chi, gamma


def drift(velocity: np.ndarray, g: float = GRAVITY, drag_per_m=0.0) -> np.ndarray:
    """Drift F of (6): gravity, plus an optional quadratic drag ``-k |v| v``.

    The paper's model has no drag (``k = 0``, ``F = [0, 0, -g]``).  A real
    aircraft's drag, ``D / m = k V^2`` along -e_V, is what lets it slow down
    with thrust limited to ``T >= 0``; ``k`` (1/m) lumps ``rho S C_D / (2 m)``.

    Parameters
    ----------
    velocity : array_like, shape (N, 3)
        ENU velocity, m/s.
    g : float
        Gravitational acceleration, m/s^2.
    drag_per_m : float or array_like, shape (N,)
        Drag coefficient k, 1/m.

    Returns
    -------
    ndarray, shape (N, 3)
        F, m/s^2.
    """
    v = np.asarray(velocity, dtype=float)
    k = np.asarray(drag_per_m, dtype=float).reshape(-1, 1) if np.ndim(drag_per_m) else drag_per_m
    return gravity_vector(g) - k * np.linalg.norm(v, axis=-1, keepdims=True) * v


def acceleration(u: np.ndarray, chi: np.ndarray, gamma: np.ndarray, g: float = GRAVITY,
                 drift: np.ndarray | None = None) -> np.ndarray:
    """Acceleration ``F + G u`` of (6) without disturbance, with the corrected G of (7).

    ``G u = g (u_1 e_V + u_2 e_chi + u_3 e_gamma)`` with the columns of :func:`wind_axes`, written out
    (the (N, 3, 3) matrix and an einsum cost more than the sum on a few vehicles).

    Parameters
    ----------
    u : array_like, shape (N, 3)
        Equivalent input, in g.
    chi, gamma : array_like, shape (N,)
        Course and flight-path angles of the wind axes, rad.
    g : float
        Gravitational acceleration, m/s^2.
    drift : ndarray, shape (N, 3) or (3,), optional
        F, m/s^2; gravity alone (:func:`gravity_vector`) if None.

    Returns
    -------
    ndarray, shape (N, 3)
        ENU acceleration, m/s^2.
    """
    f = gravity_vector(g) if drift is None else drift
    u = np.asarray(u, dtype=float)
    cc, sc, cg, sg = np.cos(chi), np.sin(chi), np.cos(gamma), np.sin(gamma)
    a, b, c = g * u[..., 0], g * u[..., 1], g * u[..., 2]
    horizontal = a * cg - c * sg  # along (cos chi, sin chi, 0)
    return np.stack([horizontal * cc - b * sc, horizontal * sc + b * cc, a * sg + c * cg], axis=-1) + f


def equivalent_input(accel: np.ndarray, chi: np.ndarray, gamma: np.ndarray, g: float = GRAVITY,
                     drift: np.ndarray | None = None) -> np.ndarray:
    """Equivalent input u that produces ``accel = F + G u``, with the corrected G of (7).

    ``u = G^-1 (accel - F) = G^T (accel - F) / g^2``, i.e. the components of
    ``(accel - F) / g`` along e_V, e_chi and e_gamma (written out).  This is the
    outer ``G^-1 [... - F ...]`` of (43).

    Parameters
    ----------
    accel : array_like, shape (N, 3)
        Wanted ENU acceleration, m/s^2.
    chi, gamma : array_like, shape (N,)
        Course and flight-path angles of the wind axes, rad.
    g : float
        Gravitational acceleration, m/s^2.
    drift : ndarray, shape (N, 3) or (3,), optional
        F, m/s^2; gravity alone if None.

    Returns
    -------
    ndarray, shape (N, 3)
        u, in g.
    """
    f = gravity_vector(g) if drift is None else drift
    w = (np.asarray(accel, dtype=float) - f) / g
    cc, sc, cg, sg = np.cos(chi), np.sin(chi), np.cos(gamma), np.sin(gamma)
    along = w[..., 0] * cc + w[..., 1] * sc  # horizontal component along the course
    return np.stack([along * cg + w[..., 2] * sg, w[..., 1] * cc - w[..., 0] * sc, w[..., 2] * cg - along * sg],
                    axis=-1)


# plant_sim.dynamics.VehicleLimits has the same fields: plant_sim may not import gcs, nor gcs.control mission
# (docs/development.md, "The import rules"), so the vehicle's limits and the controller's are each defined here.
@dataclass(frozen=True)
class InputLimits:
    """Physical input limits of one fixed-wing vehicle; ``inf`` means unlimited.

    Attributes are in SI units and radians.
    """

    thrust_max_n: float = np.inf
    """Maximum thrust T_max, N."""
    reverse_thrust: bool = True
    """Whether thrust may be negative, down to ``-thrust_max_n``."""
    bank_max_rad: float = np.inf
    """Largest bank angle |mu|, rad."""
    load_factor_min: float = -np.inf
    """Smallest load factor n = L / (m g); negative means negative lift is allowed."""
    load_factor_max: float = np.inf
    """Largest load factor n = L / (m g)."""
    stall_speed_mps: float = 0.0
    """Speed below which the vehicle is reported as stalled, m/s (0: never)."""

    @property
    def unlimited(self) -> bool:
        """Whether thrust, bank and load factor are all unlimited (the paper's idealised point mass).

        Then the flyable set docs/scheme.md (S1) is every u.  The stall speed does not count.

        Returns
        -------
        bool
        """
        return (
            np.isinf(self.thrust_max_n)
            and self.reverse_thrust
            and np.isinf(self.bank_max_rad)
            and np.isinf(self.load_factor_min)
            and np.isinf(self.load_factor_max)
        )


@dataclass(frozen=True)
class Allocation:
    """Actual inputs from (47): thrust T (N), lift L (N) and bank mu (rad), each shape (N,)."""

    thrust: np.ndarray
    lift: np.ndarray
    bank: np.ndarray
    ramp_to: Allocation | None = None
    """An applied input that is not held but moves over the control period from this one to ``ramp_to``
    (the autopilot's attitude lag, :mod:`gcs.control.lag`); None: held."""
    reach: Reach | None = None
    """With ``ramp_to``: the inputs the vehicle can reach by the end of the next period from ``ramp_to``,
    whatever set-point is sent then; None: any input."""


@dataclass(frozen=True)
class Reach:
    """The equivalent inputs u (g) N vehicles can reach by the end of a control period under an autopilot's lag.

    ``rows_lower <= rows u <= rows_upper`` is the attitude's reach linearised about its start (the inverse of
    the secant of u across the reach in each axis of the attitude; the box itself where that is singular);
    the corners' inputs, the rows' corners and the start lie in the box ``[lower, upper]``.
    """

    lower: np.ndarray
    """(N, 3) g."""
    upper: np.ndarray
    """(N, 3) g."""
    rows: np.ndarray
    """(N, 3, 3)."""
    rows_lower: np.ndarray
    """(N, 3)."""
    rows_upper: np.ndarray
    """(N, 3)."""
    apart: np.ndarray
    """(N, 3) bool: the axes of u whose ramp keeps a pace of its own (a time constant unlike the others')."""

    def of(self, rows: slice) -> Reach:
        """The reach of some of the vehicles, docs/setpoint-contract.md (P6).

        Parameters
        ----------
        rows : slice
            The vehicles.

        Returns
        -------
        Reach
            Theirs.
        """
        return Reach(self.lower[rows], self.upper[rows], self.rows[rows], self.rows_lower[rows],
                     self.rows_upper[rows], self.apart[rows])


ZERO_LIFT_G = 1e-5
"""Lift |(u_y, u_z)| at or below this, g, is zero lift (ten times the tolerance :func:`saturate` takes as
flyable): its bank is the one given."""


def allocate(u: np.ndarray, mass: np.ndarray, g: float = GRAVITY, negative_lift: np.ndarray | bool = True,
             zero_lift_bank: np.ndarray | None = None) -> Allocation:
    """Allocation (47), corrected: ``mu = atan2(u_y, u_z)``, ``L = m g sqrt(u_y^2 + u_z^2)``, ``T = u_x m g``.

    docs/scheme.md, "Allocation (47)": the printed ``L = u_y m g / sin(mu)`` is 0/0 in wings-level
    flight.  Where the vehicle may fly negative lift (``negative_lift``) and
    ``u_z < 0``, the same point of the (u_y, u_z) plane is reached with ``L < 0``
    and ``|mu| <= 90 deg``, which is how a real aircraft pushes over; otherwise
    ``L >= 0`` and the bank may exceed 90 deg.

    Zero lift (``|(u_y, u_z)| <= ZERO_LIFT_G``, within the QP's tolerance) has no bank of its own: it gets
    ``zero_lift_bank`` (wings level without it), not the atan2 of rounding noise, which for a
    ``u_z`` of -1e-9 on the lift floor is 180 degrees, a roll set-point PX4 would fly inverted.

    Parameters
    ----------
    u : array_like, shape (N, 3)
        Equivalent input, in g.
    mass : array_like, shape (N,)
        Vehicle masses, kg.
    g : float
        Gravitational acceleration, m/s^2.
    negative_lift : bool or array_like of bool, shape (N,)
        Per vehicle: whether negative lift is allowed.
    zero_lift_bank : array_like, shape (N,), optional
        The bank of a vehicle asked for zero lift, rad (the controller passes its last command's).

    Returns
    -------
    Allocation
        Thrust T (N), lift L (N) and bank mu (rad), each shape (N,).
    """
    u = np.asarray(u, dtype=float)
    mg = np.asarray(mass, dtype=float) * g
    flip = np.where(np.asarray(negative_lift) & (u[:, 2] < 0.0), -1.0, 1.0)
    bank = np.arctan2(flip * u[:, 1], flip * u[:, 2])
    size = np.hypot(u[:, 1], u[:, 2])
    zero = size <= ZERO_LIFT_G
    if zero.any():
        bank = np.where(zero, 0.0 if zero_lift_bank is None else zero_lift_bank, bank)
    return Allocation(thrust=mg * u[:, 0], lift=flip * mg * size, bank=bank)


def deallocate(alloc: Allocation, mass: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """Inverse of (47): the equivalent input u from (T, L, mu).

    ``u_x = T / (m g)``, ``u_y = L sin(mu) / (m g)``, ``u_z = L cos(mu) / (m g)``, as defined after (5).

    Parameters
    ----------
    alloc : Allocation
        Thrust (N), lift (N) and bank (rad), each shape (N,).
    mass : array_like, shape (N,)
        Vehicle masses, kg.
    g : float
        Gravitational acceleration, m/s^2.

    Returns
    -------
    ndarray, shape (N, 3)
        u, in g.
    """
    mg = np.asarray(mass, dtype=float) * g
    return np.stack(
        [alloc.thrust / mg, alloc.lift * np.sin(alloc.bank) / mg, alloc.lift * np.cos(alloc.bank) / mg], axis=-1
    )


@dataclass(frozen=True)
class Saturation:
    """Per-vehicle flags of which limit clipped the command, each shape (N,) bool."""

    thrust: np.ndarray
    bank: np.ndarray
    load_factor: np.ndarray

    @property
    def any(self) -> np.ndarray:
        """Whether any limit clipped each vehicle's command: the projection docs/scheme.md (S2) moved it.

        Returns
        -------
        ndarray of bool, shape (N,)
        """
        return self.thrust | self.bank | self.load_factor


@dataclass(frozen=True)
class FleetLimits:
    """The limits of N vehicles as arrays, built once rather than on every control step."""

    thrust_min: np.ndarray
    thrust_max: np.ndarray
    bank_max: np.ndarray
    load_factor_min: np.ndarray
    load_factor_max: np.ndarray

    @classmethod
    def of(cls, limits: list[InputLimits]) -> FleetLimits:
        """The limits of N vehicles as arrays: the bounds of the flyable set docs/scheme.md (S1).

        Parameters
        ----------
        limits : list of InputLimits, length N

        Returns
        -------
        FleetLimits
            Arrays of shape (N,): thrust range in N (``thrust_min`` is ``-T_max`` with
            reverse thrust, else 0), bank in rad, load factors.
        """
        return cls(
            thrust_min=np.array([-lim.thrust_max_n if lim.reverse_thrust else 0.0 for lim in limits]),
            thrust_max=np.array([lim.thrust_max_n for lim in limits]),
            bank_max=np.array([lim.bank_max_rad for lim in limits]),
            load_factor_min=np.array([lim.load_factor_min for lim in limits]),
            load_factor_max=np.array([lim.load_factor_max for lim in limits]),
        )


def _project_sector(y: np.ndarray, z: np.ndarray, mu_max: np.ndarray, r_lo: np.ndarray, r_hi: np.ndarray):
    """Nearest point of ``{rho (sin t, cos t): |t| <= mu_max, r_lo <= rho <= r_hi}`` to (y, z), each (N,)."""
    rho, t = np.hypot(y, z), np.arctan2(y, z)
    inside = np.abs(t) <= mu_max
    # inside the sector's angle: the nearest point is on the same ray
    in_rho = np.minimum(np.maximum(rho, r_lo), r_hi)
    # outside it: on the nearer edge ray, at the projection onto it clipped to the radius range
    edge = np.sign(t) * np.minimum(mu_max, np.pi)
    along = np.minimum(np.maximum(y * np.sin(edge) + z * np.cos(edge), r_lo), r_hi)
    py = np.where(inside, in_rho * np.sin(t), along * np.sin(edge))
    pz = np.where(inside, in_rho * np.cos(t), along * np.cos(edge))
    return py, pz


def project_input(u: np.ndarray, mass: np.ndarray, limits: list[InputLimits] | FleetLimits,
                  g: float = GRAVITY) -> np.ndarray:
    """The flyable equivalent input nearest to u (Euclidean in u).

    The flyable set is the thrust range for u_x, and for (u_y, u_z) the bank
    sector ``|mu| <= mu_max`` with a load factor in ``[max(n_min, 0), n_max]``
    (positive lift), together with, where ``n_min < 0``, the pushed-over sector
    (negative lift down to n_min, ``|mu| <= mu_max``).  Unlike clipping the
    bank with the lift held, this never turns a push-over into a pull-up
    (docs/scheme.md, "Allocation (47)"): with negative lift disallowed and no lift floor (``n_min = 0``),
    ``u = (., 0, -0.5)`` becomes ``(., 0, 0)``.  The paper sets no input limits:
    the set is docs/scheme.md (S1) and the projection (S2).

    Parameters
    ----------
    u : array_like, shape (N, 3)
        Equivalent input, in g.
    mass : array_like, shape (N,)
        Vehicle masses, kg.
    limits : list of InputLimits or FleetLimits
        The limits of the N vehicles.
    g : float
        Gravitational acceleration, m/s^2.

    Returns
    -------
    ndarray, shape (N, 3)
        The nearest flyable u, in g.
    """
    lim = limits if isinstance(limits, FleetLimits) else FleetLimits.of(limits)
    u = np.asarray(u, dtype=float)
    mg = np.asarray(mass, dtype=float) * g
    out = np.empty_like(u)
    out[:, 0] = np.minimum(np.maximum(u[:, 0], lim.thrust_min / mg), lim.thrust_max / mg)
    y, z = u[:, 1], u[:, 2]
    pushed = lim.load_factor_min < 0
    # where negative lift is allowed, allocate() flies a downward u_z with L < 0 and |mu| <= 90 deg
    upright = np.where(pushed, np.minimum(lim.bank_max, np.pi / 2), lim.bank_max)
    up_y, up_z = _project_sector(y, z, upright, np.maximum(lim.load_factor_min, 0.0), lim.load_factor_max)
    dn_y, dn_z = _project_sector(y, -z, np.minimum(lim.bank_max, np.pi / 2), np.zeros_like(y),
                                 np.where(pushed, -lim.load_factor_min, 0.0))
    dn_z = -dn_z
    closer = pushed & (np.hypot(dn_y - y, dn_z - z) < np.hypot(up_y - y, up_z - z))
    out[:, 1] = np.where(closer, dn_y, up_y)
    out[:, 2] = np.where(closer, dn_z, up_z)
    return out


def saturate(
    alloc: Allocation,
    mass: np.ndarray,
    limits: list[InputLimits] | FleetLimits,
    g: float = GRAVITY,
    zero_lift_bank: np.ndarray | None = None,
) -> tuple[Allocation, Saturation]:
    """The nearest flyable (T, L, mu) to a command, and which limits acted.

    The command is projected in u (:func:`project_input`): the nearest input
    the vehicle can fly, not a clip of the bank with the lift held (which can
    flip the sign of a vertical command).  Thrust is in ``[0, T_max]``, or
    ``[-T_max, T_max]`` with reverse thrust.  A command that is already
    flyable comes back unchanged.  The projection docs/scheme.md (S2) onto (S1),
    through the allocation (47) and its inverse.

    Parameters
    ----------
    alloc : Allocation
        Commanded thrust (N), lift (N) and bank (rad), each shape (N,).
    mass : array_like, shape (N,)
        Vehicle masses, kg.
    limits : list of InputLimits or FleetLimits
        The limits of the N vehicles.
    g : float
        Gravitational acceleration, m/s^2.
    zero_lift_bank : array_like, shape (N,), optional
        The bank where the projection gives zero lift (:func:`allocate`).

    Returns
    -------
    command : Allocation
        The flyable (T, L, mu), each shape (N,).
    saturation : Saturation
        Per vehicle, whether the thrust, the bank or the load factor was changed.
    """
    lim = limits if isinstance(limits, FleetLimits) else FleetLimits.of(limits)
    mg = np.asarray(mass, dtype=float) * g
    u = deallocate(alloc, mass, g)
    projected = project_input(u, mass, lim, g)
    # A command within the QP solver's tolerance of the flyable set (1e-6 g) is flyable: moving it would only
    # turn the bank of a near-zero lift, and report a limit that did not act.
    moved = np.abs(projected - u) > 1e-6 * np.maximum(1.0, np.abs(u))
    moved_any = moved.any(axis=1)
    thrust = np.where(moved[:, 0], projected[:, 0] * mg, alloc.thrust)
    flip = lim.load_factor_min < 0
    again = allocate(projected, mass, g, flip, zero_lift_bank)
    lift = np.where(moved_any, again.lift, alloc.lift)
    # ... except a bank beyond the limit: within the tolerance of the sector that is a lift of the tolerance's
    # size near its apex (u_z a rounding error below 0 and u_y one beside it: 150 degrees), whose bank is the
    # projection's
    bank = np.where(moved_any | (np.abs(alloc.bank) > lim.bank_max + 1e-9), again.bank, alloc.bank)
    # Tolerances keep values that are on a limit after float32 rounding from being reported as saturated.
    sat = Saturation(
        thrust=np.abs(thrust - alloc.thrust) > 1e-6 * np.maximum(1.0, np.abs(alloc.thrust)),
        bank=(np.abs(bank - alloc.bank) > 1e-6) & moved_any,  # a tolerance's bank (above) is not a limit acting
        load_factor=np.abs(lift - alloc.lift) > 1e-6 * np.maximum(1.0, np.abs(alloc.lift)),
    )
    return Allocation(thrust=thrust, lift=lift, bank=bank), sat
