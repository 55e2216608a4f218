"""Robust barrier filter on the command: a high-order CBF-QP on the equivalent input u.

The last decision on the data path (docs/scheme.md): the paper's chain
(33) -> (41) -> (43) proposes a nominal equivalent input ``u_nom`` per vehicle;
this filter returns the input nearest to it that provably keeps every barrier,
and that the vehicle can fly as it is.  Allocation (47) only encodes it.

Barriers.  For a vehicle i and an obstacle of centre c, and for a pair (i, j)::

    h = |r|^2 - D^2,   r = p_i - c  or  p_i - p_j
    h'  = 2 r . w,                      w = v_i  or  v_i - v_j
    h'' = 2 |w|^2 + 2 r . a,            a = F_i + G_i u_i + d_i  (minus the same of j)

h has relative degree two in u.  The high-order condition (Xiao and Belta's
HOCBF with linear class-K functions of gains a1, a2)::

    psi = h'' + (a1 + a2) h' + a1 a2 h >= 0

keeps ``psi1 = h' + a2 h >= 0`` (``psi1' + a1 psi1 = psi``) and so ``h >= 0`` from
any start with ``h >= 0`` and ``psi1 >= 0``.  D is the obstacle radius plus the
safety margin, or the minimum separation plus the margin.

Robust to the disturbance.  d enters psi linearly, as ``2 r . d``; it is
replaced by its minimum over the box ``[d_lo, d_hi]`` that holds at the sample
(the IDO's guaranteed interval, or a stated bound without an IDO):
``sum_k min(r_k d_lo_k, r_k d_hi_k)``.  A pair row takes the minimum over both
vehicles' boxes.

Sampled data.  The input is held for a horizon ``H`` after the sample (the
control period, plus the link's delay and the state's age on a real link),
one per vehicle; a pair's rows take the longer of its two.
Over ``s in [0, H]`` write ``psi(s) = psi(0) + int_0^s (phi(sigma) + 2 r . a') dsigma``
with ``phi = 6 w.a + 2 c1 r.a + 2 c1 |w|^2 + 2 c0 r.w`` (c1 = a1 + a2, c0 = a1 a2),
the part of psi' that is affine in u at s = 0.  With bounds over the window
on the relative speed ``|w| <= Vb``, the distance ``|r| <= Rb``, the
acceleration ``|a| <= Ab`` and its rate with u held ``|a'| <= Jb`` (the wind
axes turn, the drag changes, the disturbance moves)::

    |phi'| <= Phi = 6 Ab^2 + (6 Vb + 2 c1 Rb) Jb + 6 c1 Vb Ab + 2 c0 Vb^2 + 2 c0 Rb Ab
    psi(s) >= psi(0) + s phi(0) - s^2 Phi / 2 - 2 s Rb Jb

Two rows, each affine in u::

    psi(0) >= eps,    psi(0) + H phi(0) >= eps,    eps = H^2 Phi / 2 + 2 H Rb Jb

then ``psi(0) + s phi(0) >= eps`` on all of [0, H] (it is affine in s), and so
``psi(s) >= 0`` at every instant the input is held, not only at the samples.
The bounds Ab and Jb must hold for the input the QP returns, so the QP also
bounds that input: by the vehicle's limits, and, on a first try, by a box
``|u - u_c| <= du`` around the flyable input u_c nearest the nominal (within ``ideal_input_bound_g`` for
an idealised vehicle, so that the box meets the input set; the bounds then follow the input asked for, not
the worst the vehicle could do); where that is infeasible the box is
opened to the limits and the bounds widen with it.  ``Ab = max over the input set of |F + G u| + |d|max + H dmax'``,
``Jb = |G u|max Wb + 2 k Vb Ab + dmax'`` with the wind axes' rate ``Wb = Ab /
max(V - H Ab, v_floor)``.  The plant takes its axes' rule when the command arrives (plant_sim.dynamics):
surely below v_floor then, the commanded axes all window, which do not turn (Wb = 0); else the velocity's,
frozen where the speed falls to v_floor, so the axes never jump within the window.  Only where the rule at
arrival is unknown (the speed within the noise of v_floor, for a command that takes effect at the state
sampled; anywhere in ``[V - H Ab, V + H Ab]`` else) may they differ from the axes u was computed in: a jump
of ``2 g |u|max`` in ``|a(s) - a(0)|`` (``2 Rb`` times it in eps).
Telemetry noise
of at most e_v per axis on velocity and e_p on position adds its worst effect
on psi(0) and phi(0) to eps.

Input limits are rows of the same QP, so that what leaves it is flyable as it
is: the thrust range; the bank sector ``|mu| <= mu_max`` as two half-planes in
(u_y, u_z) (the upper sector for positive lift; the lower one, negative lift,
where the vehicle may push over and the input box is centred in it); the load factor
``n <= n_max`` as the inscribed polygon of its arc; ``u_z >= n_min`` where the
lift has a positive floor.  Vehicles without limits (the paper's idealised
point mass) get a box ``|u_k| <= ideal_input_bound_g``, which the sampled-data
bound needs.  A speed barrier ``h_v = V^2 - V_min^2`` with ``V_min`` the stall
speed plus a margin (and ``V_max^2 - V^2`` where a maximum speed is given) has
relative degree one in the thrust: ``h_v' = 2 v . a = 2 V g u_x + 2 v . (F + d)``,
with the rows ``psi_v = h_v' + a_v h_v >= eps_v`` at both ends of the window.
With u held in wind axes the lift turns the velocity but never changes its
length, so ``h_v'' = 2 V'^2 + 2 V V''`` with ``|V''| <= Jt = 2 k Vb Ab + (g + |d|) Ab
/ V_low + |d'|`` (the drag, the flight-path angle's turn and the disturbance's
direction), and ``eps_v = Vb Jt H (2 + a_v H)``.  The lift acts on the speed
only through the flight-path angle, at relative degree two: a nominal that
holds a pull-up can climb the vehicle to where full thrust no longer holds
V_min; the QP is then infeasible and the step is reported ('speed').

Near rest, or where the wind axes may turn fast, eps of the high-order rows can
exceed what any input can give.  The filter then keeps the weaker condition
that suffices for ``h >= 0`` over the window, ``psi1 >= 0`` at every instant
(``h' >= -a2 h``), with the rows ``psi1(0) + H psi1'(0) >= eps1``, ``eps1 = H^2
Phi1 / 2 + 2 H Rb jump`` (``|psi1''| <= Phi1 = 6 Vb Ab + 2 Rb Jb + a2 (2 Vb^2 + 2
Rb Ab)``): the frame's turn and its switch at v_floor enter multiplied by H.  It
keeps the same invariant, psi1 >= 0, as the high-order rows, so the two can
alternate; it only lacks their look-ahead (its steps count as 'widened').

Infeasible steps.  The QP with the input box around the nominal is
tried first, then boxes of 1, 3 and 9 times that size around the last input
(where a barrier binds the input it needs changes little from step to step)
and the limits, then, in the box of three times the size around the flyable input nearest the nominal (not
the last input: on a run of infeasible steps an answer boxed around the last one walks to the edge of the input
set and flings the vehicle away), with a slack on every barrier row, penalised so that vehicle pairs
give first, then the speed rows, and obstacles last; the input rows never get slack.  A step that needed slack
is reported with its cause (the rows that gave, by kind and name).  If even
that fails, the nearest flyable input to the nominal is returned
(:func:`gcs.control.model.project_input`) and the step counts as a fallback.

An autopilot's lag (``RobustConfig.autopilot_lag``, docs/robust-filter.md (R8), (R9)).  A PX4 aircraft
applies, over the window, the lag's ramp from the input u_f of the attitude it has to the answer u_a, not the
answer itself.  psi is affine in the acceleration, so along the ramp it is a mixture of psi at u_f and at u_a
(each on the true path; the mix adds ``H (4 Vb + 2 c1 Rb) g |u_a - u_f|`` to eps, and where the throttle keeps a
time constant of its own its share is bounded apart by ``|coef_x| far_x``).  The rows are those at u_a; the same
rows at u_f do not depend on the answer and are checked (a step whose ramp starts past one is relaxed with the
cause ``lag``).  The answer is kept within the attitude's reach in one period (rows ``J^-1 u`` in place of the
input box), and Ab, Jb are taken over the reach's box, which holds every input the window applies.

Culling.  A row stays out of the QP while ``psi1 = h' + a2 h`` provably stays
non-negative over the whole window for any input (``|psi1'| <= 2 Vb^2 + 2 Rb
(Ab + a2 Vb)``): then ``h >= 0`` holds there anyway, and when the row enters
the QP it does so with ``psi1 >= 0``, from where its rows keep it so.  Only
rows within the distance where that certificate could fail are looked at; the
distance follows from the fleet's largest acceleration bound and (relative)
speed, not from a fixed range.  :meth:`RobustBarrierFilter.verify` evaluates
every row of every pair, culled or not, for tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .cbf import MovingObstacles, _ball_neighbours, _csc_structure, new_solver, solve, update
from .model import FleetLimits, Reach, project_input, speed_floor

OBSTACLE_SLACK_WEIGHT = 1e3
"""Penalty on an obstacle row's slack in the relaxed problem (rows are scaled to unit coefficients, so a
slack is a distance in u, g; larger weights only slow OSQP down without changing the answer)."""
SPEED_SLACK_WEIGHT = 1e2
"""Penalty on a speed row's slack: between the vehicle pairs and the obstacles."""
PAIR_SLACK_WEIGHT = 1e1
"""Penalty on a vehicle-pair row's slack: pairs give way first."""
POLYGON_SIDES = 6
"""Chords of the load-factor arc across the bank sector."""
SPEED_ROWS = 3 + POLYGON_SIDES + 1 + 3
"""Index of a vehicle's first speed row, after thrust, bank sector, load-factor polygon, lift floor, input box."""
INPUT_ROWS = SPEED_ROWS + 4
"""Rows per vehicle: those, and the speed barriers (minimum and maximum, each at both ends of the window)."""
BIG = 1e20
BOX_GROWTH = np.array([1.0, 3.0, 9.0, np.inf])
"""The input box around the last input, in multiples of ``nominal_box_g``, tried in turn after the box around
the nominal (the last: the limits)."""


@dataclass(frozen=True)
class RobustConfig:
    """Parameters of the robust filter."""

    position_gain: float = 2.0
    """a2 of psi1 = h' + a2 h, 1/s."""
    velocity_gain: float = 4.0
    """a1 of psi = psi1' + a1 psi1, 1/s."""
    speed_gain: float = 1.0
    """a_v of the speed barrier, 1/s."""
    margin_m: float = 1.0
    min_separation_m: float = 2.0
    stall_margin_mps: float = 1.0
    """V_min = stall speed + this, m/s (vehicles with a stall speed)."""
    max_speed_mps: float = np.inf
    nominal_box_g: float = 0.5
    """The first try keeps u within this of the nominal, per axis, g (module docstring)."""
    ideal_input_bound_g: float = 10.0
    """|u_k| bound per axis for vehicles without limits, g."""
    velocity_noise_mps: float = 0.0
    """Bound on the telemetry's velocity error per axis, m/s."""
    position_noise_m: float = 0.0
    """Bound on the telemetry's position error per axis, m."""
    autopilot_lag: bool = False
    """Keep the answer within what a lagging autopilot reaches in a period, and the rows for the ramp to it
    (module docstring, "An autopilot's lag"); False: the answer taken as applied as it is."""
    lag_tolerance_g: float = 0.05
    """With ``autopilot_lag``: how far the input the vehicle applies may stray from the ramp between the input
    it starts the window at and the answer, g."""
    tolerance: float = 1e-7

    @property
    def c1(self) -> float:
        """``c1 = a1 + a2``, the coefficient of h' in ``psi = h'' + c1 h' + c0 h``, docs/robust-filter.md (R2).

        Returns
        -------
        float
            1/s.
        """
        return self.position_gain + self.velocity_gain

    @property
    def c0(self) -> float:
        """``c0 = a1 a2``, the coefficient of h in ``psi = h'' + c1 h' + c0 h``, docs/robust-filter.md (R2).

        Returns
        -------
        float
            1/s^2.
        """
        return self.position_gain * self.velocity_gain


@dataclass
class RobustResult:
    """One step of the robust filter."""

    input: np.ndarray
    """The filtered equivalent input u, (N, 3)."""
    status: str
    """'solved', 'widened' (the input box was opened to the limits), 'relaxed' or 'fallback'."""
    rows: int
    """Barrier and speed rows in the QP."""
    causes: list[str] = field(default_factory=list)
    """For a relaxed step: the rows that gave, as 'kind name'."""
    max_slack: float = 0.0
    solve_time_s: float = 0.0
    tightening: np.ndarray | None = None
    """eps of each barrier row (both ends share it), for diagnostics."""
    barrier_margin: np.ndarray | None = None
    """Per vehicle: the smallest ``psi(0) - eps`` of its barrier rows at the answer (inf without rows)."""
    lag_start: np.ndarray | None = None
    """With an autopilot's lag: the input each vehicle was taken to apply at the window's start, (N, 3), g; the
    rows hold for the ramp from it to the answer, within ``lag_tolerance_g`` (module docstring, "An
    autopilot's lag").  None: the answer taken as held."""


class RobustBarrierFilter:
    """The robust HOCBF-QP for the whole fleet (module docstring).

    Parameters
    ----------
    centers, radii : obstacle centres (M, 3) and radii (M,), m
    config : RobustConfig
    limits : FleetLimits
    mass : (N,) kg
    stall_speed : (N,) m/s (0: none)
    g : gravity, m/s^2
    v_floor : speed below which the wind axes are the commanded direction's, m/s
    drag : (N,) quadratic drag k, 1/m
    names : vehicle names, for the causes of relaxed steps
    obstacle_names : obstacle names
    """

    def __init__(self, centers, radii, config: RobustConfig, limits: FleetLimits, mass, stall_speed, g: float,
                 v_floor: float, drag, names: list[str], obstacle_names: list[str]):
        self.config = config
        self.centers = np.asarray(centers, dtype=float).reshape(-1, 3)
        self.radii = np.asarray(radii, dtype=float).reshape(-1) + config.margin_m
        self.pair_distance = config.min_separation_m + config.margin_m
        self.limits = limits
        self.mass = np.asarray(mass, dtype=float)
        n = len(self.mass)
        self.g, self.v_floor = float(g), float(v_floor)
        self.drag = np.broadcast_to(np.asarray(drag, dtype=float), (n,)).copy()
        stall = np.broadcast_to(np.asarray(stall_speed, dtype=float), (n,))
        self.v_min = speed_floor(stall, config.stall_margin_mps)
        self.names, self.obstacle_names = list(names), list(obstacle_names)
        self._ideal = ~np.isfinite(limits.thrust_max) & ~np.isfinite(limits.bank_max) \
            & ~np.isfinite(limits.load_factor_max)
        self._solver = None
        self._key = None
        self._data = None  # the constraint data OSQP holds: an unchanged matrix is not factorised again
        self._bounds = None
        self._window = False
        self._at_sample = np.zeros(0, bool)
        self._structure_key = None
        self._structure = None
        self._lag: Reach | None = None
        """The autopilot's lag: the inputs each vehicle can reach by the period's end."""
        self._lag_start: np.ndarray | None = None
        """The input each vehicle applies at the window's start, (N, 3), g."""
        self._lag_far: np.ndarray | None = None
        """Per axis, the farthest the box reaches from that start, (N, 3), g."""
        self._lag_apart: np.ndarray | None = None
        """1 for the axes of u whose ramp does not keep pace with the others' (a time constant of its own), else 0,
        (N, 3)."""
        self.previous: np.ndarray | None = None
        """The last input returned, (N, 3): OSQP's warm start when the problem is set up again."""

    # -- the input set ---------------------------------------------------------
    def _input_rows(self, centre: np.ndarray, box: float):
        """Per-vehicle rows ``l <= C u_i <= r`` (N, INPUT_ROWS, 3), lower and upper (N, INPUT_ROWS), the lower
        wedge choice (N,) and the vertices of each vehicle's input set (N, V, 3), with the box ``|u - centre|
        <= box`` per axis."""
        lim, n = self.limits, len(self.mass)
        mg = self.mass * self.g
        coef = np.zeros((n, INPUT_ROWS, 3))
        lo = np.full((n, INPUT_ROWS), -BIG)
        hi = np.full((n, INPUT_ROWS), BIG)
        ideal = self.config.ideal_input_bound_g
        t_lo = np.where(np.isfinite(lim.thrust_min), lim.thrust_min / mg, -ideal)
        t_hi = np.where(np.isfinite(lim.thrust_max), lim.thrust_max / mg, ideal)
        coef[:, 0, 0] = 1.0
        lo[:, 0], hi[:, 0] = t_lo, t_hi
        n_max = np.where(np.isfinite(lim.load_factor_max), lim.load_factor_max, ideal * np.sqrt(2.0))
        n_min = lim.load_factor_min
        # the pushed-over sector (negative lift, |mu| <= mu_max) where the box's centre lies in it: the sector of
        # the nominal's own sign can miss the box around its nearest flyable input (a nominal with u_z just below
        # 0 and a large u_y projects into the upper sector), and the rows then have no point at all
        down = (n_min < 0) & (centre[:, 2] < 0)
        sign = np.where(down, -1.0, 1.0)
        radius = np.where(down, np.minimum(-n_min, n_max), n_max)
        mu = np.minimum(lim.bank_max, np.pi / 2)
        # bank sector: cos(mu) |u_y| <= sin(mu) (sign u_z)
        c, s = np.cos(mu), np.sin(mu)
        coef[:, 1, 1], coef[:, 1, 2], hi[:, 1] = c, -s * sign, 0.0
        coef[:, 2, 1], coef[:, 2, 2], hi[:, 2] = -c, -s * sign, 0.0
        # the arc n <= radius across the sector, as its inscribed polygon
        edges = np.linspace(-1.0, 1.0, POLYGON_SIDES + 1)[None, :] * mu[:, None]  # (N, K+1)
        mid = 0.5 * (edges[:, 1:] + edges[:, :-1])
        half = 0.5 * (edges[:, 1] - edges[:, 0])
        coef[:, 3:3 + POLYGON_SIDES, 1] = np.sin(mid)
        coef[:, 3:3 + POLYGON_SIDES, 2] = np.cos(mid) * sign[:, None]
        hi[:, 3:3 + POLYGON_SIDES] = (radius * np.cos(half))[:, None]
        # the lift floor, in the positive sector: u_z >= n_min where n_min > 0
        k = 3 + POLYGON_SIDES
        coef[:, k, 2] = sign
        lo[:, k] = np.where(~down & (n_min > 0), n_min, 0.0)
        # idealised vehicles: the box |u_y|, |u_z| <= bound replaces sector and polygon
        if self._ideal.any():
            i = self._ideal
            coef[i, 1:k + 1] = 0.0
            lo[i, 1:k + 1], hi[i, 1:k + 1] = -BIG, BIG
            coef[i, 1, 1], lo[i, 1], hi[i, 1] = 1.0, -ideal, ideal
            coef[i, 2, 2], lo[i, 2], hi[i, 2] = 1.0, -ideal, ideal
        # the box around its centre
        for axis in range(3):
            coef[:, k + 1 + axis, axis] = 1.0
            if np.isfinite(box):
                lo[:, k + 1 + axis], hi[:, k + 1 + axis] = centre[:, axis] - box, centre[:, axis] + box
        if self._lag is not None:  # what the autopilot can reach by the period's end, in place of the box
            coef[:, k + 1:k + 4] = self._lag.rows
            lo[:, k + 1:k + 4], hi[:, k + 1:k + 4] = self._lag.rows_lower, self._lag.rows_upper
        vertices = self._vertices(t_lo, t_hi, sign, radius, mu, n_min, down)
        return coef, lo, hi, down, vertices

    def _vertices(self, t_lo, t_hi, sign, radius, mu, n_min, down) -> np.ndarray:
        """Vertices (N, V, 3) of each vehicle's input polytope (thrust range times the (u_y, u_z) polygon)."""
        ideal = self.config.ideal_input_bound_g
        angles = np.linspace(-1.0, 1.0, POLYGON_SIDES + 1)[None, :] * mu[:, None]
        floor = np.where(~down & (n_min > 0), n_min, 0.0)
        arc = np.stack([radius[:, None] * np.sin(angles), sign[:, None] * radius[:, None] * np.cos(angles)], axis=2)
        with np.errstate(invalid="ignore"):  # where the floor meets the sector's edges
            side = np.minimum(floor * np.tan(mu), np.sqrt(np.maximum(radius**2 - floor**2, 0.0)))
        side = np.where(floor > 0, side, 0.0)
        corners = [np.stack([s * side, sign * floor], axis=1)[:, None, :] for s in (-1.0, 1.0)]
        plane = np.concatenate([arc] + corners, axis=1)  # (N, K+3, 2)
        if self._ideal.any():
            corners = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], float) * ideal
            box = np.concatenate([corners, np.repeat(corners[:1], plane.shape[1] - 4, axis=0)])
            plane[self._ideal] = box
        both = np.concatenate([
            np.concatenate([np.broadcast_to(t_lo[:, None, None], plane.shape[:2] + (1,)), plane], axis=2),
            np.concatenate([np.broadcast_to(t_hi[:, None, None], plane.shape[:2] + (1,)), plane], axis=2)], axis=1)
        return both

    # -- bounds over the window ------------------------------------------------
    def _accel_bounds(self, velocity, rot, drift, vertices, nominal, box: float, d_abs, rate_bound, horizon):
        """Per vehicle: |a| bound Ab, |G u| bound, and |a'| bound Jb over the window."""
        g = self.g
        f_wind = np.einsum("nji,nj->ni", rot, drift) / g  # R^T F / g
        reach = np.linalg.norm(vertices + f_wind[:, None, :], axis=2).max(axis=1)
        u_abs = np.linalg.norm(vertices, axis=2).max(axis=1)
        if self._lag is not None:  # the input applied, not only the answer, stays in the reachable box
            mid = 0.5 * (self._lag.lower + self._lag.upper)
            half = 0.5 * np.linalg.norm(self._lag.upper - self._lag.lower, axis=1)
            reach = np.minimum(reach, np.linalg.norm(mid + f_wind, axis=1) + half)
            u_abs = np.minimum(u_abs, np.linalg.norm(mid, axis=1) + half)
        elif np.isfinite(box):
            reach = np.minimum(reach, np.linalg.norm(nominal + f_wind, axis=1) + np.sqrt(3.0) * box)
            u_abs = np.minimum(u_abs, np.linalg.norm(nominal, axis=1) + np.sqrt(3.0) * box)
        speed = np.linalg.norm(velocity, axis=1)
        a_bound = g * reach + d_abs + horizon * rate_bound
        a_bound = a_bound + self.drag * ((speed + horizon * a_bound) ** 2 - speed**2)  # drag grows with speed
        v_high = speed + horizon * a_bound
        v_low = speed - horizon * a_bound
        # the rule of the wind axes is taken at the command's arrival, from the speed then (plant_sim.dynamics):
        # surely below v_floor, the commanded axes for the whole window; else the velocity's, frozen if the
        # speed falls to v_floor.  Within the window the axes never jump; they may differ from the ones the
        # input was computed in only where the rule at arrival is not known: within the noise of v_floor for a
        # command that takes effect at the state given, anywhere the window's speeds may reach v_floor else.
        ev = np.sqrt(3.0) * self.config.velocity_noise_mps
        at = self._at_sample  # the command takes effect at the state given: the rule is known up to the noise
        follows = np.where(at, speed + ev >= self.v_floor, v_high >= self.v_floor)
        unknown = follows & np.where(at, speed - ev < self.v_floor, v_low < self.v_floor)
        turn_rate = np.where(follows, a_bound / np.maximum(v_low, self.v_floor), 0.0)
        jerk = g * u_abs * turn_rate + 2 * self.drag * v_high * a_bound + rate_bound
        jump = np.where(unknown, 2 * g * u_abs, 0.0)
        if self._lag is not None:  # the applied input strays from the lag's ramp by at most the tolerance
            jump = jump + g * self.config.lag_tolerance_g
        return a_bound, jerk, jump

    # -- rows ------------------------------------------------------------------
    def _candidates(self, position, velocity, a_bound, horizon):
        """(vehicle, obstacle) and (i, j) pairs whose rows the QP needs (module docstring, Culling).

        ``horizon`` is each vehicle's window (N,); a pair's is the longer of its two."""
        n, m = len(position), len(self.centers)
        horizon = np.broadcast_to(np.asarray(horizon, dtype=float), (n,))
        longest = float(horizon.max(initial=0.0))
        speed = np.linalg.norm(velocity, axis=1)
        v_top, a_top = speed.max(initial=0.0), a_bound.max(initial=0.0)
        veh = obs = np.zeros(0, int)
        if m:
            veh, obs = self._near_obstacles(position, self._reach(a_top, v_top, self.radii.max(), longest))
            keep = ~self._certified(position[veh] - self.centers[obs], velocity[veh], self.radii[obs],
                                    a_bound[veh], horizon[veh])
            veh, obs = veh[keep], obs[keep]
        pairs = np.zeros((0, 2), int)
        if n > 1:
            spread = np.linalg.norm(velocity - velocity.mean(axis=0), axis=1).max()
            pairs = self._near_pairs(position, self._reach(2 * a_top, 2 * spread, self.pair_distance, longest))
            i, j = pairs[:, 0], pairs[:, 1]
            keep = ~self._certified(position[i] - position[j], velocity[i] - velocity[j],
                                    np.full(len(i), self.pair_distance), a_bound[i] + a_bound[j],
                                    np.maximum(horizon[i], horizon[j]))
            pairs = pairs[keep]
        return veh, obs, pairs

    def _near_obstacles(self, position, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle, obstacle) within ``reach`` of the obstacle's centre, sorted: every pair, or a k-d tree."""
        if len(position) * len(self.centers) <= 4096:
            d = np.linalg.norm(position[:, None] - self.centers[None], axis=2)
            return np.nonzero(d <= reach)
        return _ball_neighbours(cKDTree(self.centers), position, reach)

    def _near_pairs(self, position, reach: float) -> np.ndarray:
        """Vehicle pairs (i < j) within ``reach`` of each other, (K, 2), sorted: every pair, or a k-d tree."""
        n = len(position)
        if n * n <= 4096:
            i, j = np.triu_indices(n, 1)
            close = np.linalg.norm(position[i] - position[j], axis=1) <= reach
            return np.stack([i[close], j[close]], axis=1)
        pairs = cKDTree(position).query_pairs(reach, output_type="ndarray").reshape(-1, 2)
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]

    def _psi1_drop(self, r, w, a_bound, horizon):
        """How far psi1 = h' + a2 h can fall over the window, whatever the input:
        ``|psi1'| = |2 |w|^2 + 2 r.a + 2 a2 r.w| <= 2 Vb^2 + 2 Rb (Ab + a2 Vb)``, plus the noise."""
        cfg, h = self.config, horizon
        vb = w + h * a_bound
        rb = r + h * w + 0.5 * h * h * a_bound
        drop = h * (2 * vb * vb + 2 * rb * (a_bound + cfg.position_gain * vb))
        ev, ep = np.sqrt(3.0) * cfg.velocity_noise_mps, np.sqrt(3.0) * cfg.position_noise_m
        return drop + 2 * ev * rb + ep * (2 * vb + 2 * cfg.position_gain * rb)

    def _certified(self, r, w, radius, a_bound, horizon) -> np.ndarray:
        """Rows that need not be in the QP: ``psi1 >= 0`` holds over the whole window for any input.

        ``h >= 0`` follows from ``psi1 >= 0`` (``h' >= -a2 h``), and a row that enters the QP does so with
        ``psi1 >= 0``, from where its rows keep it so: the barrier holds across the switch.
        """
        dist = np.linalg.norm(r, axis=1)
        psi1 = 2 * np.einsum("ij,ij->i", r, w) + self.config.position_gain * (dist**2 - radius**2)
        return psi1 >= self._psi1_drop(dist, np.linalg.norm(w, axis=1), a_bound, horizon)

    def _reach(self, accel, speed, radius, horizon) -> float:
        """Distance from a barrier's centre beyond which every row is certified (:meth:`_certified`).

        There ``psi1 >= a2 (|r|^2 - D^2) - 2 |r| |w|``, and the drop is affine in |r|: the reach is the
        larger root of a quadratic.
        """
        a2 = self.config.position_gain
        drop0, drop1 = (float(self._psi1_drop(np.array([r]), np.array([speed]), np.array([accel]), horizon)[0])
                        for r in (0.0, 1.0))
        slope = 2 * speed + (drop1 - drop0)
        return 0.5 * (slope + np.sqrt(slope * slope + 4 * a2 * (a2 * radius**2 + drop0))) / a2 + 1e-6

    def _eps(self, a_bound, w, r, jerk, jump, horizon, mix=None) -> np.ndarray:
        """The sampled-data tightening eps of rows with window bounds Ab, |w|, |r|, Jb and a jump; ``mix``: the
        lag's ramp, ``|a - a_u| <= mix`` between the applied input and either end (``H (4 Vb + 2 c1 Rb) mix``)."""
        cfg, h = self.config, horizon
        vb = w + h * a_bound
        rb = r + h * w + 0.5 * h * h * a_bound
        phi = (6 * a_bound**2 + (6 * vb + 2 * cfg.c1 * rb) * jerk + 6 * cfg.c1 * vb * a_bound
               + 2 * cfg.c0 * vb**2 + 2 * cfg.c0 * rb * a_bound)
        eps = 0.5 * h * h * phi + 2 * h * rb * jerk + 2 * rb * jump * (1 + h * cfg.c1) + 6 * h * vb * jump
        if mix is not None:
            eps = eps + h * (4 * vb + 2 * cfg.c1 * rb) * mix
        ev, ep = np.sqrt(3.0) * cfg.velocity_noise_mps, np.sqrt(3.0) * cfg.position_noise_m
        if ev or ep:  # psi(0) and H phi(0) at the true state differ from the measured by at most this
            eps = eps + ev * (4 * vb + 2 * cfg.c1 * rb + h * (6 * a_bound + 4 * cfg.c1 * vb + 2 * cfg.c0 * rb)) \
                + ep * (2 * a_bound + 2 * cfg.c1 * vb + 2 * cfg.c0 * rb + h * (2 * cfg.c1 * a_bound + 2 * cfg.c0 * vb))
        return eps

    def _window_eps(self, a_bound, w, r, jerk, jump, horizon, mix=None) -> np.ndarray:
        """Tightening of the window rows: ``psi1(s) >= psi1(0) + s psi1'(0) - s^2 Phi1 / 2 - 2 s Rb jump`` with
        ``|psi1''| <= Phi1 = 6 Vb Ab + 2 Rb Jb + a2 (2 Vb^2 + 2 Rb Ab)``, and the noise's effect on both terms;
        ``mix`` as in :meth:`_eps` (``H^2 (4 Vb + 2 a2 Rb) mix / 2``)."""
        cfg, h = self.config, horizon
        a2 = cfg.position_gain
        vb = w + h * a_bound
        rb = r + h * w + 0.5 * h * h * a_bound
        phi = 6 * vb * a_bound + 2 * rb * jerk + a2 * (2 * vb * vb + 2 * rb * a_bound)
        eps = 0.5 * h * h * phi + 2 * h * rb * jump
        if mix is not None:
            eps = eps + 0.5 * h * h * (4 * vb + 2 * a2 * rb) * mix
        ev, ep = np.sqrt(3.0) * cfg.velocity_noise_mps, np.sqrt(3.0) * cfg.position_noise_m
        if ev or ep:
            eps = eps + ev * (2 * rb + h * (4 * vb + 2 * a2 * rb)) + ep * (2 * vb + 2 * a2 * rb + h * (2 * a_bound
                                                                                                       + 2 * a2 * vb))
        return eps

    @staticmethod
    def _worst(weight: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """``min over d in [lo, hi] of weight . d``, row-wise."""
        return np.minimum(weight * lo, weight * hi).sum(axis=1)

    def _barrier_rows(self, kind, first, second, r, w, radius, grow_rate, rot_i, rot_j, drift_rel, box_i, box_j,
                      a_bound, jerk, jump, horizon) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The two rows (s = 0 and s = H) of each barrier: u coefficients and lower bounds, and eps.

        ``a = drift_rel + G_i u_i - G_j u_j + d_i - d_j`` (no j for obstacles); the radius D may grow at
        ``grow_rate`` (a moving obstacle's uncertainty ball).  In the window mode (``self._window``) both rows
        are the one of :meth:`_window_row` instead.
        """
        cfg, h = self.config, horizon
        c0, c1 = cfg.c0, cfg.c1
        dist = np.linalg.norm(r, axis=1)
        rr, rw, ww = dist**2, np.einsum("ij,ij->i", r, w), np.einsum("ij,ij->i", w, w)
        barrier = rr - radius**2
        # terms of a growing radius D(t): h' gains -2 D D', h'' gains -2 D'^2
        dh = 2 * rw - 2 * radius * grow_rate
        ddh_free = 2 * ww - 2 * grow_rate**2
        hc = h[:, None] if np.ndim(h) else h  # each row's window, against the (rows, 3) vectors
        far_i = far_j = mix = None
        if self._lag_far is not None:  # the lag's ramp: the rows at the answer, the start checked (_lag_misses)
            far_i = self._lag_far[first] * self._lag_apart[first]
            mix = self.g * np.linalg.norm(self._lag_far[first], axis=1)
            if rot_j is not None:
                far_j = self._lag_far[second] * self._lag_apart[second]
                mix = mix + self.g * np.linalg.norm(self._lag_far[second], axis=1)
        if self._window:
            eps = self._window_eps(a_bound, np.sqrt(ww) + grow_rate, dist, jerk, jump, h, mix)
            a2 = cfg.position_gain
            row = (2 * hc * r, dh + a2 * barrier + h * (ddh_free + a2 * dh))  # psi1(0) + H psi1'(0) >= eps
            pairs = (row, row)
        else:
            eps = self._eps(a_bound, np.sqrt(ww) + grow_rate, dist, jerk, jump, h, mix)
            pairs = (
                (2 * r, ddh_free + c1 * dh + c0 * barrier),  # psi(0) >= eps
                (2 * (1 + c1 * hc) * r + 6 * hc * w,  # psi(0) + H phi(0) >= eps
                 ddh_free * (1 + c1 * h) + c1 * dh + c0 * barrier + h * c0 * dh),
            )
        g = self.g
        rows = []
        for weight, const in pairs:
            coef_i = g * np.einsum("nji,nj->ni", rot_i, weight)  # G_i^T weight
            coef_j = -g * np.einsum("nji,nj->ni", rot_j, weight) if rot_j is not None else np.zeros_like(coef_i)
            known = np.einsum("ij,ij->i", weight, drift_rel) + self._worst(weight, *box_i)
            if box_j is not None:
                known = known + self._worst(-weight, *box_j)
            if far_i is not None:  # axes that ramp apart from the others leave the segment by up to their reach
                known = known - np.einsum("ij,ij->i", np.abs(coef_i), far_i)
                if far_j is not None:
                    known = known - np.einsum("ij,ij->i", np.abs(coef_j), far_j)
            rows.append((coef_i, coef_j, eps - const - known))
        return rows, eps

    def _speed_rows(self, velocity, drift, box, a_bound, d_abs, rate_bound, jump, horizon):
        """Rows of the speed barriers at both ends of the window: coefficients on u_x (N, 4) and lower (N, 4).

        ``h_v'' = 2 V'^2 + 2 V V''`` and, with u held in wind axes, ``V' = g u_x + F.t + d.t`` changes only
        through the drag, the flight-path angle and the disturbance: ``|V''| <= Jt = 2 k Vb Ab + (g + |d|) Ab /
        V_low + |d'|`` (the lift turns the velocity, never its length).  So ``h_v'' >= -2 Vb Jt`` and
        ``psi_v(s) >= (1 + a_v s) h_v'(0) + a_v h_v(0) - Vb Jt (2 s + a_v s^2)``: the rows at s = 0 and s = H
        with ``eps_v = Vb Jt H (2 + a_v H)`` keep ``psi_v >= 0`` over the whole window.
        """
        cfg, h, g = self.config, horizon, self.g
        speed = np.linalg.norm(velocity, axis=1)
        vb = speed + h * a_bound
        av = cfg.speed_gain
        v_low = np.maximum(speed - h * a_bound, self.v_floor)
        tangential = 2 * self.drag * vb * a_bound + (g + d_abs) * a_bound / v_low + rate_bound
        eps = vb * tangential * h * (2 + av * h) + 2 * vb * jump * (1 + h * av)
        if self._lag_far is not None:  # the lag's ramp: |a - a_u| <= g |far| between the input applied and either end
            eps = eps + h * (2 * av * vb + 2 * a_bound) * g * np.linalg.norm(self._lag_far, axis=1)
        ev = np.sqrt(3.0) * cfg.velocity_noise_mps
        if ev:
            eps = eps + ev * (2 * a_bound + 2 * av * vb) * (1 + h * av)
        coef = np.zeros((len(speed), 4))
        lower = np.full((len(speed), 4), -BIG)
        known_lo = 2 * np.einsum("ij,ij->i", velocity, drift) + 2 * self._worst(velocity, *box)
        known_hi = -2 * np.einsum("ij,ij->i", velocity, drift) + 2 * self._worst(-velocity, *box)
        h_min, h_max = speed**2 - self.v_min**2, cfg.max_speed_mps**2 - speed**2
        for end, scale in ((0, 1.0), (1, 1.0 + h * av)):
            low = self.v_min > 0
            coef[:, end] = np.where(low, 2 * speed * g * scale, 0.0)
            lower[:, end] = np.where(low, eps - av * h_min - scale * known_lo, -BIG)
            high = np.isfinite(cfg.max_speed_mps)
            coef[:, 2 + end] = np.where(high, -2 * speed * g * scale, 0.0)
            lower[:, 2 + end] = eps - av * h_max - scale * known_hi if high else -BIG
        return coef, lower

    # -- the step --------------------------------------------------------------
    def filter(self, position, velocity, nominal, rot, drift, box, rate_bound, horizon: float,
               moving: MovingObstacles | None = None, skip: int = 0, at_sample=False,
               lag: tuple[Reach, np.ndarray] | None = None) -> RobustResult:
        """The input nearest to ``nominal`` that keeps every barrier over the coming ``horizon``.

        The barriers are the h of (38) for obstacles and ``|p_i - p_j|^2 - D^2`` for
        pairs, kept by the high-order condition ``h'' + (a1 + a2) h' + a1 a2 h >= 0``
        with the disturbance at its worst over the box and a sampled-data tightening
        (module docstring; docs/scheme.md, "What the corrected scheme still does not guarantee": the
        paper's velocity-level barrier (41) on a second-order plant keeps no
        margin).  The paper has no equation for this filter.  Input limits and the
        speed barriers are rows of the same QP.  Tries the box around the nominal,
        then wider boxes, then the window rows, then slack; the status says which.

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            Vehicle positions, m.
        velocity : ndarray, shape (N, 3)
            Vehicle velocities, m/s.
        nominal : array_like, shape (N, 3)
            The nominal equivalent input u of (43), in g.
        rot : ndarray, shape (N, 3, 3)
            Wind axes the input is applied in (``G = g rot``, the corrected (7)).
        drift : ndarray, shape (N, 3)
            F at the velocity, m/s^2.
        box : tuple of ndarray, each shape (N, 3)
            The disturbance's (lower, upper) at the sample, m/s^2.
        rate_bound : ndarray, shape (N,)
            Bound on |d'|, m/s^3.
        horizon : float or ndarray, shape (N,)
            How long each vehicle's input is held after its state was sampled, s: its window.  A pair's
            rows take the longer of its two windows.
        moving : MovingObstacles, optional
            The untrusted vehicles, as moving obstacles; no pair row joins a trusted and an untrusted vehicle.
        skip : int
            Tries already made and failed, with this filter's solver, on these arguments (the batched filter,
            :mod:`gcs.control.batch`, makes the first for many flights at once): the sequence goes on from there.
        at_sample : bool or ndarray of bool, shape (N,)
            Whether each vehicle's command takes effect at the state given (lockstep, the state as sampled):
            the vehicle takes its wind axes' rule (commanded or the velocity's) from its speed then, which is
            then known up to the telemetry noise.  False: from a speed anywhere in the window's range.
        lag : tuple of (Reach, ndarray of shape (N, 3)), optional
            An autopilot's lag (module docstring, "An autopilot's lag"): the inputs each vehicle can reach by
            the end of the period, and the input it applies at the window's start, g.  The answer is kept
            within that reach, and the rows hold for the ramp from that start to the answer.  None: the answer
            is applied as it is.

        Returns
        -------
        RobustResult
            The filtered u (N, 3) in g, the status ('solved', 'widened', 'relaxed' or
            'fallback'), the row count, the causes of a relaxed step, and diagnostics.
        """
        n = len(position)
        horizon = np.broadcast_to(np.asarray(horizon, dtype=float), (n,))
        self._at_sample = np.broadcast_to(np.asarray(at_sample, dtype=bool), (n,))
        self.set_lag(lag)
        nominal = np.asarray(nominal, dtype=float).reshape(n, 3)
        bad = ~(np.isfinite(position).all(1) & np.isfinite(velocity).all(1) & np.isfinite(nominal).all(1))
        if bad.any():  # the last resort: flyable, no barrier claim
            u = project_input(np.where(np.isfinite(nominal), nominal, 0.0), self.mass, self.limits, self.g)
            self.previous = u
            return RobustResult(u, "fallback", 0, ["non-finite state or nominal"])
        lo, hi = box
        ev = np.sqrt(3.0) * self.config.velocity_noise_mps
        if ev:  # G from a noisy velocity's direction: (G_true - G) u acts as more disturbance
            speed = np.linalg.norm(velocity, axis=1)
            turn = np.minimum(2.0, 2 * ev / np.maximum(speed - ev, self.v_floor))
            extra = (self.g * self._u_max(nominal) * turn)[:, None]
            lo, hi = lo - extra, hi + extra
            box = (lo, hi)
        d_abs = np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi)), axis=1)
        run_time = 0.0
        centre = self._flyable(nominal)  # a box around it meets the input set
        du = self.config.nominal_box_g
        tries = [(centre, du)]  # with an autopilot's lag its reach takes every box's place: that one try
        if self._lag is None and self.previous is not None and self.previous.shape == nominal.shape:
            # where a barrier binds, the input it needs is near the last one: boxes around that come next
            tries += [(self.previous, du * k) for k in BOX_GROWTH]
        elif self._lag is None:
            tries += [(centre, du * k) for k in BOX_GROWTH[1:]]
        for window in (False, True):
            self._window = window
            for k, (middle, du) in enumerate(tries):
                if not window and k < skip:
                    continue
                qp = self._build(position, velocity, nominal, middle, rot, drift, box, d_abs, rate_bound, horizon,
                                 du, moving)
                x, t = self._solve(qp, nominal)
                run_time += t
                if x is not None:
                    u = x.reshape(n, 3)
                    self.previous = u.copy()
                    self._window = False
                    misses = self._lag_misses(qp)
                    status = "relaxed" if misses else "solved" if k == 0 and not window else "widened"
                    return RobustResult(u, status, qp["barrier_count"], misses, solve_time_s=run_time,
                                        tightening=qp["eps"], barrier_margin=self._margins(qp, x),
                                        lag_start=self._lag_start)
        # the least violation: window rows, in a box around the nominal's flyable projection
        middle, du = centre, 3 * self.config.nominal_box_g
        last = self._build(position, velocity, nominal, middle, rot, drift, box, d_abs, rate_bound, horizon, du,
                           moving)
        self._window = False
        x, slack, t = self._solve_relaxed(last, nominal)
        run_time += t
        if x is not None:
            u = x.reshape(n, 3)
            self.previous = u.copy()
            causes = sorted(set(self._causes(last, slack) + self._lag_misses(last)))
            return RobustResult(u, "relaxed", last["barrier_count"], causes, float(slack.max()), run_time,
                                last["eps"], self._margins(last, x), self._lag_start)
        u = centre
        self.previous = u
        return RobustResult(u, "fallback", last["barrier_count"], ["solver failed"], 0.0, run_time, last["eps"])

    def set_lag(self, lag: tuple[Reach, np.ndarray] | None) -> None:
        """The autopilot's lag of :meth:`filter` for the rows that follow, docs/robust-filter.md (R8), (R9).

        Parameters
        ----------
        lag : tuple of (Reach, ndarray of shape (N, 3)), or None
            The inputs reachable by the period's end, and the input at the window's start, g; None: none.
        """
        if lag is None:
            self._lag = self._lag_start = self._lag_far = self._lag_apart = None
            return
        reach, start = lag
        self._lag, self._lag_start = reach, np.asarray(start, dtype=float)
        self._lag_apart = reach.apart.astype(float)
        self._lag_far = np.maximum(np.abs(reach.lower - start), np.abs(reach.upper - start))

    def _build(self, position, velocity, nominal, centre, rot, drift, box, d_abs, rate_bound, horizon, du, moving):
        return self._assemble(self._rows(position, velocity, nominal, centre, rot, drift, box, d_abs, rate_bound,
                                         horizon, du, moving))

    def _rows(self, position, velocity, nominal, centre, rot, drift, box, d_abs, rate_bound, horizon, du, moving):
        """The QP's rows in row-major form, before :meth:`_assemble` orders them for OSQP."""
        n = len(position)
        coef, lo, hi, down, vertices = self._input_rows(centre, du)
        a_bound, jerk, jump = self._accel_bounds(velocity, rot, drift, vertices, centre, du, d_abs, rate_bound,
                                                 horizon)
        trusted = np.ones(n, bool)
        if moving is not None and len(moving.index):
            trusted[moving.index] = False
        self._bounds = (a_bound, jerk, jump)
        veh, obs, pairs = self._candidates(position, velocity, a_bound, horizon)
        pairs = pairs[trusted[pairs[:, 0]] == trusted[pairs[:, 1]]] if len(pairs) else pairs
        kinds, rows_i, rows_j, lowers, epss, firsts, seconds, eps_firsts = [], [], [], [], [], [], [], []

        def add(kind, first, second, made, eps):
            for coef_i, coef_j, lower in made:
                kinds.append(np.full(len(first), kind))
                firsts.append(first), seconds.append(second)
                rows_i.append(coef_i), rows_j.append(coef_j), lowers.append(lower)
            epss.append(eps), eps_firsts.append(first)

        if len(veh):
            r = position[veh] - self.centers[obs]
            made, eps = self._barrier_rows(0, veh, obs, r, velocity[veh], self.radii[obs], np.zeros(len(veh)),
                                           rot[veh], None, drift[veh], (box[0][veh], box[1][veh]), None,
                                           a_bound[veh], jerk[veh], jump[veh], horizon[veh])
            add(0, veh, obs, made, eps)
        if moving is not None and len(moving.index):
            mv, mo = self._moving_candidates(position, moving, trusted)
            if len(mv):
                r = position[mv] - moving.center[mo]
                j = moving.index[mo]
                made, eps = self._barrier_rows(
                    2, mv, mo, r, velocity[mv] - moving.velocity[mo], self.pair_distance + moving.grow[mo],
                    moving.grow_rate[mo], rot[mv], None, drift[mv],
                    (box[0][mv], box[1][mv]), None, a_bound[mv], jerk[mv], jump[mv], horizon[mv])
                add(2, mv, j, made, eps)
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            made, eps = self._barrier_rows(1, i, j, position[i] - position[j], velocity[i] - velocity[j],
                                           np.full(len(i), self.pair_distance), np.zeros(len(i)), rot[i], rot[j],
                                           drift[i] - drift[j], (box[0][i], box[1][i]), (box[0][j], box[1][j]),
                                           a_bound[i] + a_bound[j], jerk[i] + jerk[j], jump[i] + jump[j],
                                           np.maximum(horizon[i], horizon[j]))
            add(1, i, j, made, eps)
        speed_coef, speed_lower = self._speed_rows(velocity, drift, box, a_bound, d_abs, rate_bound, jump,
                                                     horizon)
        cat = lambda xs, shape: np.concatenate(xs) if xs else np.zeros(shape)  # noqa: E731
        kind, first, second = cat(kinds, 0).astype(int), cat(firsts, 0).astype(int), cat(seconds, 0).astype(int)
        c_i, c_j, lower = cat(rows_i, (0, 3)), cat(rows_j, (0, 3)), cat(lowers, 0)
        # each row scaled to a unit coefficient vector: its slack is then a distance in u (g), and OSQP sees
        # rows of one scale (the raw ones reach 2 g |r| ~ 1e3 beside the input rows' 1)
        scale = np.sqrt(np.einsum("ij,ij->i", c_i, c_i) + np.einsum("ij,ij->i", c_j, c_j))
        scale = np.where(scale > 1e-12, scale, 1.0)
        c_i, c_j, lower = c_i / scale[:, None], c_j / scale[:, None], lower / scale
        speed_scale = np.where(np.abs(speed_coef) > 1e-12, np.abs(speed_coef), 1.0)
        speed_coef, speed_lower = speed_coef / speed_scale, np.where(speed_lower > -BIG / 2,
                                                                     speed_lower / speed_scale, -BIG)
        return dict(n=n, coef=coef, lo=lo, hi=hi, down=down, kind=kind, first=first, second=second, c_i=c_i,
                    c_j=c_j, lower=lower, speed_coef=speed_coef, speed_lower=speed_lower, eps=cat(epss, 0),
                    eps_first=cat(eps_firsts, 0).astype(int))

    def _assemble(self, rows: dict) -> dict:
        """The QP of :meth:`_rows` as OSQP takes it: vehicle rows (input and speed), then single-vehicle barrier
        rows, then pair rows, in CSC order (the structure cached while its pattern stands)."""
        n, coef, lo, hi, down = rows["n"], rows["coef"], rows["lo"], rows["hi"], rows["down"]
        kind, first, second = rows["kind"], rows["first"], rows["second"]
        c_i, c_j, lower = rows["c_i"], rows["c_j"], rows["lower"]
        speed_coef, speed_lower = rows["speed_coef"], rows["speed_lower"]
        single = kind != 1
        # order: vehicle rows (input and speed), then single-vehicle barrier rows, then pair rows
        vcoef = coef.copy()
        vcoef[:, SPEED_ROWS:, :] = 0.0
        vcoef[:, SPEED_ROWS:, 0] = speed_coef
        vlo, vhi = lo.copy(), hi.copy()
        vlo[:, SPEED_ROWS:], vhi[:, SPEED_ROWS:] = speed_lower, BIG
        vehicle_rows = np.repeat(np.arange(n), INPUT_ROWS)
        s_idx, p_idx = np.flatnonzero(single), np.flatnonzero(~single)
        veh_rows = np.concatenate([vehicle_rows, first[s_idx]])
        pair_rows = np.stack([first[p_idx], second[p_idx]], axis=1) if len(p_idx) else np.zeros((0, 2), int)
        data = np.concatenate([vcoef.reshape(-1), c_i[s_idx].ravel(), np.hstack([c_i[p_idx], c_j[p_idx]]).ravel()])
        low = np.concatenate([vlo.ravel(), lower[s_idx], lower[p_idx]])
        up = np.concatenate([vhi.ravel(), np.full(len(s_idx) + len(p_idx), BIG)])
        key = (n, veh_rows.tobytes(), pair_rows.tobytes())
        if key != self._structure_key:
            self._structure = _csc_structure(n, veh_rows, pair_rows)
            self._structure_key = key
        perm, indices, indptr = self._structure
        order_kind = np.concatenate([np.full(n * INPUT_ROWS, -1), kind[s_idx], kind[p_idx]])
        is_speed = np.zeros(n * INPUT_ROWS, bool).reshape(n, INPUT_ROWS)
        is_speed[:, SPEED_ROWS:] = (speed_lower > -BIG / 2)
        eps = rows["eps"]
        return dict(n=n, data=data[perm], indices=indices, indptr=indptr, lower=low, upper=up, key=key,
                    kind=order_kind, speed=np.concatenate([is_speed.ravel(), np.zeros(len(kind), bool)]),
                    first=np.concatenate([vehicle_rows, first[s_idx], first[p_idx]]),
                    second=np.concatenate([np.full(n * INPUT_ROWS, -1), second[s_idx], second[p_idx]]),
                    barrier_count=int(len(kind) + is_speed.sum()), eps=eps, down=down, rows=len(low))

    def _flyable(self, nominal: np.ndarray) -> np.ndarray:
        """The input nearest ``nominal`` in each vehicle's input set (N, 3), g: :func:`project_input`, and for
        vehicles without limits the box ``|u_k| <= ideal_input_bound_g`` of their rows."""
        u = project_input(nominal, self.mass, self.limits, self.g)
        if self._ideal.any():
            bound = self.config.ideal_input_bound_g
            u[self._ideal] = np.clip(u[self._ideal], -bound, bound)
        return u

    def _u_max(self, nominal) -> np.ndarray:
        """Largest |u| of each vehicle's input set, (N,): over the upper sector, which holds the lower one's
        radius min(-n_min, n_max) too (a box centred at u_z = 0 picks it)."""
        _, _, _, _, vertices = self._input_rows(np.zeros_like(nominal), np.inf)
        return np.linalg.norm(vertices, axis=2).max(axis=1)

    def _moving_candidates(self, position, moving, trusted):
        cand = np.flatnonzero(trusted)
        if not len(cand):
            return np.zeros(0, int), np.zeros(0, int)
        vv, oo = np.meshgrid(cand, np.arange(len(moving.index)), indexing="ij")
        return vv.ravel(), oo.ravel()

    @staticmethod
    def _matrix(qp) -> sp.csc_matrix:
        """The QP's constraint matrix, built once per QP (the set-up, the feasibility check, the margins and
        the relaxed problem all use it)."""
        if "matrix" not in qp:
            qp["matrix"] = sp.csc_matrix((qp["data"], qp["indices"], qp["indptr"]), shape=(qp["rows"], 3 * qp["n"]))
        return qp["matrix"]

    def _settings(self) -> dict:
        # OSQP tests its termination every check_termination iterations (25 by default).  Warm-started from
        # the last step, the fleet's QP meets the tolerance within 10 iterations on most steps, so it is
        # tested every 10: the same stopping rule, about half the iterations of the default.
        tol = self.config.tolerance
        return dict(verbose=False, eps_abs=tol, eps_rel=tol, polishing=False, warm_starting=True, max_iter=20000,
                    check_termination=10)

    def _solve(self, qp, nominal, check: bool = True) -> tuple[np.ndarray | None, float]:
        """OSQP on the QP: (its answer, or None where it failed or, with ``check``, is not feasible; run time)."""
        q = -nominal.ravel()
        try:
            if self._solver is not None and qp["key"] == self._key:
                data = qp["data"]
                if self._data is not None and self._data.shape == data.shape and (data == self._data).all():
                    update(self._solver, q=q, lower=qp["lower"], upper=qp["upper"])
                else:
                    update(self._solver, q=q, lower=qp["lower"], upper=qp["upper"], ax=qp["data"])
                self._data = qp["data"]
            else:
                self._solver = new_solver()
                self._solver.setup(sp.eye(3 * qp["n"], format="csc"), q, self._matrix(qp), qp["lower"],
                                   qp["upper"], **self._settings())
                self._key, self._data = qp["key"], qp["data"]
                if self.previous is not None and self.previous.size == q.size:
                    self._solver.warm_start(x=self.previous.ravel())
            status, x, run_time = solve(self._solver)
        except Exception:  # noqa: BLE001 - a failing solver is a failed solve; the loop goes on
            self._solver, self._key = None, None
            return None, 0.0
        ok = status in (1, 2) and bool(np.isfinite(x).all())
        if ok and check and not self._feasible(qp, x):
            ok = False
        return (x.copy() if ok else None), run_time

    def _feasible(self, qp, x) -> bool:
        """OSQP's answer satisfies every row to its tolerance (an inaccurate solve is not a certificate)."""
        ax = self._matrix(qp) @ x
        tol = 1e-5 * np.maximum(1.0, np.abs(qp["lower"]).clip(max=1e6))
        return bool(np.all(ax >= qp["lower"] - tol) & np.all(ax <= qp["upper"] + tol))

    def _solve_relaxed(self, qp, nominal):
        """The QP with a slack on every barrier and speed row, the input rows kept hard."""
        n3, k = 3 * qp["n"], qp["rows"]
        soft = qp["kind"] >= 0
        soft |= qp["speed"]
        weight = np.where(qp["kind"] == 0, OBSTACLE_SLACK_WEIGHT, PAIR_SLACK_WEIGHT)
        weight = np.where(qp["speed"], SPEED_SLACK_WEIGHT, weight)
        idx = np.flatnonzero(soft)
        s = len(idx)
        select = sp.csc_matrix((np.ones(s), (idx, np.arange(s))), shape=(k, s))
        p = sp.block_diag([sp.eye(n3), sp.diags(2 * weight[idx])], format="csc")
        a = sp.bmat([[self._matrix(qp), select], [None, sp.eye(s)]], format="csc")
        lo = np.concatenate([qp["lower"], np.zeros(s)])
        up = np.concatenate([qp["upper"], np.full(s, BIG)])
        run_time = 0.0
        for scaling in (10, 0):
            try:
                solver = new_solver()
                solver.setup(p, np.concatenate([-nominal.ravel(), np.zeros(s)]), a, lo, up,
                             **{**self._settings(), "scaling": scaling})
                res = solver.solve(raise_error=False)
            except Exception:  # noqa: BLE001
                continue
            run_time += res.info.run_time
            if res.info.status_val in (1, 2) and np.all(np.isfinite(res.x)):
                slack = np.zeros(k)
                slack[idx] = np.maximum(res.x[n3:], 0.0)
                return res.x[:n3].copy(), slack, run_time
        return None, np.zeros(k), run_time

    def _causes(self, qp, slack) -> list[str]:
        out = []
        for r in np.flatnonzero(slack > 1e-6 * np.maximum(1.0, np.abs(qp["lower"]).clip(max=1e6))):
            i, kind, other = qp["first"][r], qp["kind"][r], qp["second"][r]
            if qp["speed"][r]:
                out.append(f"speed {self.names[i]}")
            elif kind == 0:
                out.append(f"obstacle {self.names[i]}-{self.obstacle_names[other]}")
            elif kind == 1:
                out.append(f"pair {self.names[i]}-{self.names[other]}")
            elif kind == 2:
                out.append(f"untrusted {self.names[i]}-{self.names[other]}")
        return sorted(set(out))

    def _lag_misses(self, qp) -> list[str]:
        """With an autopilot's lag: the barrier and speed rows of (R8) that the input applied at the window's
        start already breaks, as 'lag kind name' (the ramp's start is not the QP's to choose)."""
        if self._lag_start is None:
            return []
        short = qp["lower"] - self._matrix(qp) @ self._lag_start.ravel()
        slack = np.where((qp["kind"] >= 0) | qp["speed"], short, 0.0)  # the input rows bound the answer only
        return [f"lag {c}" for c in self._causes(qp, slack)]

    def _margins(self, qp, x) -> np.ndarray:
        """Per vehicle, the smallest ``row value - lower`` over its barrier rows at the answer (inf without)."""
        ax = self._matrix(qp) @ x
        gap = ax - qp["lower"]
        out = np.full(qp["n"], np.inf)
        barrier = qp["kind"] >= 0
        np.minimum.at(out, qp["first"][barrier], gap[barrier])
        pair = qp["kind"] == 1
        np.minimum.at(out, qp["second"][pair], gap[pair])
        return out

    def verify(self, position, velocity, u, rot, drift, box, horizon) -> np.ndarray:
        """Whether every obstacle and pair barrier of the fleet holds over the coming window at input u, culled or not.

        Each barrier (docs/robust-filter.md (R1)) is kept if its two rows (R4), or in the window
        mode its row (R5), hold at u, or if its culling certificate (R6) holds.  Uses the window
        bounds of the last :meth:`filter` call, so it must follow one (for tests).

        Parameters
        ----------
        position : ndarray, shape (N, 3)
            Vehicle positions, m.
        velocity : ndarray, shape (N, 3)
            Vehicle velocities, m/s.
        u : ndarray, shape (N, 3)
            Equivalent input, in g.
        rot : ndarray, shape (N, 3, 3)
            Wind axes of the input.
        drift : ndarray, shape (N, 3)
            F at the velocity, m/s^2.
        box : tuple of ndarray, each shape (N, 3)
            The disturbance's (lower, upper), m/s^2.
        horizon : float or ndarray, shape (N,)
            Each vehicle's window, s (a pair's: the longer of its two).

        Returns
        -------
        ndarray, shape (N M + N (N - 1) / 2,)
            One margin per (vehicle, obstacle), vehicle by vehicle, then per pair in
            ``np.triu_indices`` order, >= 0 where the barrier is kept: the larger of
            its two rows' ``value - lower`` (scaled to unit coefficients, in g) and its
            culling certificate's ``psi1 - drop`` (m^2/s).
        """
        n, m = len(position), len(self.centers)
        horizon = np.broadcast_to(np.asarray(horizon, dtype=float), (n,))
        a_bound, jerk, jump = self._bounds
        out = []

        def margin(made, r, w, radius, ab, hz, coef_of):
            rows = [(coef_of(ci, cj) - lower) / np.maximum(np.sqrt((ci * ci).sum(1) + (cj * cj).sum(1)), 1e-12)
                    for ci, cj, lower in made]
            dist = np.linalg.norm(r, axis=1)
            psi1 = 2 * np.einsum("ij,ij->i", r, w) + self.config.position_gain * (dist**2 - radius**2)
            cert = psi1 - self._psi1_drop(dist, np.linalg.norm(w, axis=1), ab, hz)
            return np.maximum(np.minimum(*rows), cert)

        if m:
            veh, obs = np.divmod(np.arange(n * m), m)
            r, w = position[veh] - self.centers[obs], velocity[veh]
            made, _ = self._barrier_rows(0, veh, obs, r, w, self.radii[obs], np.zeros(len(veh)), rot[veh], None,
                                         drift[veh], (box[0][veh], box[1][veh]), None, a_bound[veh], jerk[veh],
                                         jump[veh], horizon[veh])
            out.append(margin(made, r, w, self.radii[obs], a_bound[veh], horizon[veh],
                              lambda ci, cj: np.einsum("ij,ij->i", ci, u[veh])))
        if n > 1:
            i, j = np.triu_indices(n, 1)
            r, w = position[i] - position[j], velocity[i] - velocity[j]
            radius = np.full(len(i), self.pair_distance)
            made, _ = self._barrier_rows(1, i, j, r, w, radius, np.zeros(len(i)), rot[i], rot[j], drift[i] - drift[j],
                                         (box[0][i], box[1][i]), (box[0][j], box[1][j]), a_bound[i] + a_bound[j],
                                         jerk[i] + jerk[j], jump[i] + jump[j], np.maximum(horizon[i], horizon[j]))
            out.append(margin(made, r, w, radius, a_bound[i] + a_bound[j], np.maximum(horizon[i], horizon[j]),
                              lambda ci, cj: np.einsum("ij,ij->i", ci, u[i]) + np.einsum("ij,ij->i", cj, u[j])))
        return np.concatenate(out) if out else np.zeros(0)
