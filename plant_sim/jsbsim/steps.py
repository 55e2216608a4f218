"""Step responses of the JSBSim plant under PX4's attitude loop: bank 0 -> 30 deg, pitch +5 deg, load factor.

Run ``python -m plant_sim.jsbsim.steps --plot docs/jsbsim-steps.png`` to
print the numbers and draw the figure.  Each step starts from level trim at
FW_AIRSPD_TRIM with the throttle held at its trim value.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np

from .fleet import JSBSimFleet


@dataclass(frozen=True)
class StepResponse:
    """Time series of one step and its figures of merit (rise, 63 %, overshoot, settling in a 5 % band)."""

    name: str
    time: np.ndarray
    value: np.ndarray
    start: float
    target: float

    def _fraction(self, fraction: float) -> float:
        reached = np.nonzero((self.value - self.start) / (self.target - self.start) >= fraction)[0]
        return float(self.time[reached[0]]) if len(reached) else math.inf

    @property
    def time_to_63(self) -> float:
        """First time the response covers 63.2 % of the step, s."""
        return self._fraction(1 - math.exp(-1))

    @property
    def rise_time(self) -> float:
        """10 % -> 90 % rise time, s."""
        return self._fraction(0.9) - self._fraction(0.1)

    @property
    def overshoot(self) -> float:
        """Peak beyond the target as a fraction of the step (0 if none)."""
        excess = (self.value - self.target) / (self.target - self.start)
        return max(float(np.max(excess)), 0.0)

    @property
    def settling_time(self) -> float:
        """Last time the response is outside +-5 % of the step around the target, s."""
        outside = np.nonzero(np.abs(self.value - self.target) > 0.05 * abs(self.target - self.start))[0]
        return float(self.time[outside[-1] + 1]) if len(outside) and outside[-1] + 1 < len(self.time) else (
            0.0 if not len(outside) else math.inf)

    @property
    def final(self) -> float:
        """Value at the end of the record."""
        return float(self.value[-1])


def step_responses(duration: float = 6.0, sample: float = 1.0 / 120.0, airspeed: float | None = None):
    """(bank, pitch, load factor of the pitch step, load factor of the bank step) as :class:`StepResponse`."""
    fleet = JSBSimFleet([[0.0, 0.0, 0.0], [0.0, 300.0, 0.0]], [[25.0, 0.0, 0.0]] * 2)
    speed = airspeed or fleet.parameters.airspeed_trim
    if airspeed is not None:
        fleet = JSBSimFleet([[0.0, 0.0, 0.0], [0.0, 300.0, 0.0]], [[speed, 0.0, 0.0]] * 2,
                            parameters=fleet.parameters)
    trim = fleet.trims[0]
    bank, pitch0 = math.radians(30.0), trim.alpha
    fleet.set_attitude_setpoint([bank, 0.0], [pitch0, pitch0 + math.radians(5.0)], trim.throttle)
    times, rows = [], []
    for _ in range(round(duration / sample)):
        fleet.advance(sample)
        times.append(fleet.time)
        rows.append(np.concatenate([fleet.attitude[:, 0], fleet.attitude[:, 1], fleet.load_factor]))
    t, r = np.array(times), np.array(rows)
    return (StepResponse("bank", t, r[:, 0], 0.0, bank),
            StepResponse("pitch", t, r[:, 3], pitch0, pitch0 + math.radians(5.0)),
            StepResponse("load factor (pitch step)", t, r[:, 5], 1.0, float(r[-1, 5])),
            StepResponse("load factor (bank step)", t, r[:, 4], 1.0, 1.0 / math.cos(bank)))


def plot(responses, path) -> None:
    """Draw the bank, pitch and load-factor responses into a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    bank, pitch, load_pitch, load_bank = responses
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for ax, resp, label in ((axes[0], bank, "bank (deg)"), (axes[1], pitch, "pitch (deg)")):
        ax.plot(resp.time, np.degrees(resp.value), label="JSBSim + PX4 loop")
        tc = 0.4
        first_order = resp.start + (resp.target - resp.start) * (1 - np.exp(-resp.time / tc))
        ax.plot(resp.time, np.degrees(first_order), "--", label="first order, TC = 0.4 s")
        ax.axhline(math.degrees(resp.target), color="gray", lw=0.5)
        ax.set_ylabel(label)
        ax.legend(loc="lower right")
        ax.set_title(f"{resp.name} step: 63 % at {resp.time_to_63:.2f} s, rise {resp.rise_time:.2f} s, "
                     f"overshoot {100 * resp.overshoot:.1f} %, settled (5 %) {resp.settling_time:.2f} s", fontsize=9)
    axes[2].plot(load_pitch.time, load_pitch.value, label="pitch +5 deg")
    axes[2].plot(load_bank.time, load_bank.value, label="bank 30 deg")
    axes[2].axhline(1 / math.cos(math.radians(30)), color="gray", lw=0.5, ls=":")
    axes[2].set_ylabel("load factor n")
    axes[2].set_xlabel("time (s)")
    axes[2].legend()
    fig.suptitle("Aerosonde on JSBSim, PX4 fixed-wing attitude loop, 25 m/s, throttle at trim")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", help="PNG to draw")
    parser.add_argument("--duration", type=float, default=6.0)
    args = parser.parse_args(argv)
    responses = step_responses(args.duration)
    for r in responses:
        print(f"{r.name:26s} 63%: {r.time_to_63:.3f} s  rise(10-90%): {r.rise_time:.3f} s  "
              f"overshoot: {100 * r.overshoot:.1f} %  settling(5%): {r.settling_time:.3f} s  "
              f"peak: {np.max(r.value):.4f}  final: {r.final:.4f}")
    if args.plot:
        plot(responses, args.plot)


if __name__ == "__main__":
    main()
