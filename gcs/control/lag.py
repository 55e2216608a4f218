"""The autopilot's attitude lag, as the ground station knows it: prediction and lead of PX4's first-order response.

PX4's fixed-wing attitude loop (the px4 set-point profile) tracks the roll
and pitch set-points with time constants tau (FW_R_TC, FW_P_TC) and rate
limits r_max (FW_R_RMAX, FW_P_RMAX_POS/NEG); the throttle reaches the motor
with its time constant.  Per axis, with set-point s held over a control period::

    x' = clip((s - x) / tau, -r_down, r_up)

While ``-r_down tau <= s - x <= r_up tau`` the clip never acts (the error only
shrinks), and the response is exactly ``x(r) = s + (x0 - s) exp(-r / tau)``.

Lead.  To reach the wanted value x_w at the end of the period T, the set-point
``s = x0 + (x_w - x0) / (1 - exp(-T / tau))`` is sent, first clipped to the
autopilot's attitude limits and to ``[x0 - r_down tau, x0 + r_up tau]`` so that
the rate limit never acts and the prediction stays exact.  Where the clip bites,
the vehicle gets as close to x_w as its rate limit and attitude limits allow,
and the prediction says how close.

Prediction.  :meth:`AttitudeLag.advance` carries the predicted state over the
period; :meth:`AttitudeLag.mean` is the mean of ``x(r)`` over it,
``s + (x0 - s) tau (1 - exp(-T / tau)) / T``.  Residual.  The actual value
differs from that mean by at most ``|x0 - s| (1 - exp(-T / tau))`` at any
instant of the period (``|x(r) - mean| <= |x(0) - x(T)|``), and every such
deviation is bounded by the rate limit times T (:meth:`AttitudeLag.residual_bound`).

Pure numpy; the state is the vehicles' predicted (roll, pitch, throttle), (N, 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LagModel:
    """Per-vehicle constants, arrays of shape (N, 3) over (roll, pitch, throttle): SI units, radians."""

    time_constant_s: np.ndarray
    rate_up: np.ndarray
    """Largest rate up (roll: FW_R_RMAX; pitch: FW_P_RMAX_POS; throttle: inf), per s."""
    rate_down: np.ndarray
    """Largest rate down (FW_R_RMAX, FW_P_RMAX_NEG, inf), per s."""
    low: np.ndarray
    """Smallest set-point (-FW_R_LIM, FW_P_LIM_MIN, 0)."""
    high: np.ndarray
    """Largest set-point (FW_R_LIM, FW_P_LIM_MAX, 1)."""

    @classmethod
    def of(cls, aircraft: dict) -> LagModel:
        """The lag constants of N vehicles from ``mission.schema.Aircraft.si()`` keys.

        tau, ``r_up``, ``r_down`` and the set-point limits of docs/setpoint-contract.md (P1), (P3).

        Parameters
        ----------
        aircraft : dict of str to ndarray, each shape (N,)
            ``roll_time_constant_s``, ``pitch_time_constant_s``, ``motor_time_constant_s`` (s);
            ``roll_rate_max_radps``, ``pitch_rate_max_up_radps``, ``pitch_rate_max_down_radps`` (rad/s);
            ``roll_limit_rad``, ``pitch_limit_min_rad``, ``pitch_limit_max_rad`` (rad).

        Returns
        -------
        LagModel
            Arrays of shape (N, 3) over (roll, pitch, throttle); the throttle has no
            rate limit and the set-point range [0, 1].
        """
        a = aircraft
        inf = np.full_like(a["roll_time_constant_s"], np.inf)
        stack = lambda *cols: np.stack(cols, axis=-1)  # noqa: E731
        return cls(time_constant_s=stack(a["roll_time_constant_s"], a["pitch_time_constant_s"],
                                         a["motor_time_constant_s"]),
                   rate_up=stack(a["roll_rate_max_radps"], a["pitch_rate_max_up_radps"], inf),
                   rate_down=stack(a["roll_rate_max_radps"], a["pitch_rate_max_down_radps"], inf),
                   low=stack(-a["roll_limit_rad"], a["pitch_limit_min_rad"], np.zeros_like(inf)),
                   high=stack(a["roll_limit_rad"], a["pitch_limit_max_rad"], np.ones_like(inf)))


class AttitudeLag:
    """The predicted (roll, pitch, throttle) that N vehicles have reached, stepped one control period at a time.

    Parameters
    ----------
    model : LagModel
    period_s : float
        The control period T over which each set-point is held.
    """

    def __init__(self, model: LagModel, period_s: float):
        self.model = model
        self.period = float(period_s)
        self.decay = np.exp(-self.period / model.time_constant_s)
        """exp(-T / tau), (N, 3)."""
        self.state: np.ndarray | None = None
        """Predicted (roll, pitch, throttle) now, (N, 3); None until :meth:`reset`."""

    def reset(self, state: np.ndarray) -> None:
        """Start from a known (or trimmed) attitude: x0 of docs/setpoint-contract.md (P2).

        Parameters
        ----------
        state : array_like, shape (N, 3)
            (roll rad, pitch rad, throttle 0..1) per vehicle.
        """
        self.state = np.array(state, dtype=float)

    def lead(self, wanted: np.ndarray) -> np.ndarray:
        """The set-points that bring the state nearest ``wanted`` by the end of the period.

        ``s = x0 + (x_w - x0) / (1 - exp(-T / tau))``, clipped to
        ``[x0 - r_down tau, x0 + r_up tau]`` (so that the rate limit never acts) and
        then to the set-point limits (module docstring): docs/setpoint-contract.md (P3).

        Parameters
        ----------
        wanted : ndarray, shape (N, 3)
            Wanted (roll rad, pitch rad, throttle) at the end of the period.

        Returns
        -------
        ndarray, shape (N, 3)
            Set-points to send, same units.
        """
        m, x0 = self.model, self.state
        s = x0 + (wanted - x0) / (1.0 - self.decay)
        s = np.clip(s, x0 - m.rate_down * m.time_constant_s, x0 + m.rate_up * m.time_constant_s)
        return np.clip(s, m.low, m.high)

    def mean(self, set_point: np.ndarray) -> np.ndarray:
        """Mean of the response over the coming period under ``set_point`` (within the rate limits).

        ``s + (x0 - s) tau (1 - exp(-T / tau)) / T``, docs/setpoint-contract.md (P4); the
        state is not changed.

        Parameters
        ----------
        set_point : ndarray, shape (N, 3)
            Set-points held over the period (roll rad, pitch rad, throttle).

        Returns
        -------
        ndarray, shape (N, 3)
            Mean (roll, pitch, throttle) over the period, same units.
        """
        m, x0 = self.model, self.state
        return set_point + (x0 - set_point) * m.time_constant_s * (1.0 - self.decay) / self.period

    def residual_bound(self, set_point: np.ndarray) -> np.ndarray:
        """Bound on how far the response strays from its mean over the period.

        The whole change over the period, ``|x0 - s| (1 - exp(-T / tau))``, docs/setpoint-contract.md (P5).

        Parameters
        ----------
        set_point : ndarray, shape (N, 3)
            Set-points held over the period (roll rad, pitch rad, throttle).

        Returns
        -------
        ndarray, shape (N, 3)
            Bound on ``|x(r) - mean|`` at any instant of the period, same units.
        """
        return np.abs(self.state - set_point) * (1.0 - self.decay)

    def reach(self) -> tuple[np.ndarray, np.ndarray]:
        """The states the coming period can end at, whatever set-point is sent: the lead's range, advanced.

        The set-point :meth:`lead` sends lies in ``[clip(x0 - r_down tau), clip(x0 + r_up tau)]``, clipped to
        the set-point limits, and the state at the period's end is ``x0 + (s - x0) (1 - exp(-T / tau))``,
        monotonic in s: its ends at the range's ends.  docs/setpoint-contract.md (P6).

        Returns
        -------
        lower, upper : ndarray, shape (N, 3) each
            Bounds on (roll rad, pitch rad, throttle) at the end of the period.
        """
        m, x0 = self.model, self.state
        grow = 1.0 - self.decay
        low = np.clip(x0 - m.rate_down * m.time_constant_s, m.low, m.high)
        high = np.clip(x0 + m.rate_up * m.time_constant_s, m.low, m.high)
        return x0 + (low - x0) * grow, x0 + (high - x0) * grow

    def advance(self, set_point: np.ndarray) -> np.ndarray:
        """The state at the end of the period under ``set_point``: ``s + (x0 - s) exp(-T / tau)``.

        docs/setpoint-contract.md (P2) at r = T: exact while the rate limit does not act, as
        for a set-point from :meth:`lead`.
        The predicted state moves on to it.

        Parameters
        ----------
        set_point : ndarray, shape (N, 3)
            Set-points held over the period (roll rad, pitch rad, throttle).

        Returns
        -------
        ndarray, shape (N, 3)
            The new predicted state (the object's own array), same units.
        """
        self.state = set_point + (self.state - set_point) * self.decay
        return self.state
