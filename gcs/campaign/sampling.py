"""Draw the varied parameters of each flight: random, Sobol, or the cross-entropy falsifier.

Every sampler works in the unit cube: a flight is a point ``u`` in
[0, 1]^D, one coordinate per independent draw (:class:`mission.campaign.Dimension`),
and each coordinate becomes a value through its distribution's inverse
CDF.  The point of flight ``i`` depends only on the campaign's seed and
``i`` (and, for the falsifier, on the flights of the generations before),
never on the worker that flies it or the order flights finish in.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import special, stats
from scipy.stats import qmc

from mission.campaign import Choice, LoadedCampaign, Normal, Uniform

EDGE = 1e-9
"""Unit-cube coordinates are kept this far inside (0, 1), where a normal's inverse CDF is finite."""


def flight_seed(seed: int, index: int) -> int:
    """The seed of flight ``index`` (its ``run.seed``, so its random inputs and link faults): 32 bits."""
    return int(np.random.SeedSequence([seed, index, 0]).generate_state(1, np.uint32)[0])


def value(distribution: Uniform | Normal | Choice, u: float) -> float:
    """The draw at unit-cube coordinate ``u``: the distribution's inverse CDF."""
    u = min(max(float(u), EDGE), 1.0 - EDGE)
    if distribution.kind == "uniform":
        return distribution.low + u * (distribution.high - distribution.low)
    if distribution.kind == "normal":
        x = distribution.mean + distribution.std * float(special.ndtri(u))
        if distribution.clip is not None:
            x = min(max(x, distribution.clip[0]), distribution.clip[1])
        return x
    values = distribution.values
    return float(values[min(int(u * len(values)), len(values) - 1)])


def values(campaign: LoadedCampaign, point: np.ndarray) -> dict[str, float]:
    """Column -> drawn value of one unit-cube point."""
    params = campaign.spec.parameters
    return {d.column: value(params[d.parameter].distribution, u) for d, u in zip(campaign.dimensions, point)}


class RandomPoints:
    """Independent uniform points, one stream per flight (``numpy.random.SeedSequence([seed, flight, 1])``)."""

    def __init__(self, seed: int, dimensions: int):
        self.seed, self.dimensions = seed, dimensions

    def point(self, index: int) -> np.ndarray:
        return np.random.default_rng(np.random.SeedSequence([self.seed, index, 1])).random(self.dimensions)


class SobolPoints:
    """Scrambled Sobol points (scipy.stats.qmc.Sobol): flight ``i`` is the sequence's point ``i``."""

    def __init__(self, seed: int, dimensions: int):
        self.seed, self.dimensions = seed, dimensions
        self._points = np.empty((0, dimensions))

    def point(self, index: int) -> np.ndarray:
        if index >= len(self._points):
            n = 1 << max(int(index).bit_length(), 4)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # qmc's note on a sample size that is not 2^m
                self._points = qmc.Sobol(self.dimensions, scramble=True, seed=self.seed).random(n)
        return self._points[index]


class CrossEntropy:
    """The cross-entropy method over the unit cube, minimising a flight's barrier value.

    Generation 0 is uniform.  Each later generation draws from per-coordinate
    normals truncated to [0, 1], whose means and standard deviations are
    fitted to the elite (the ``elite_fraction`` of the generation before with
    the smallest barrier value) and smoothed against the previous ones:
    ``m <- a m_elite + (1 - a) m``, ``s <- max(a s_elite + (1 - a) s, min_std)``.
    Generation ``g`` holds flights ``g P .. g P + P - 1`` (P the population),
    drawn from ``SeedSequence([seed, g, 2])``: given the values of the
    generations before, it is the same on any cluster.
    """

    def __init__(self, seed: int, dimensions: int, population: int, elite_fraction: float, smoothing: float,
                 min_std: float):
        self.seed, self.dimensions, self.population = seed, dimensions, population
        self.elite = max(2, math.ceil(elite_fraction * population))
        self.smoothing, self.min_std = smoothing, min_std
        self.mean = np.full(dimensions, 0.5)
        self.std = np.full(dimensions, math.sqrt(1 / 12))  # the uniform's
        self.generation = 0
        self.history: list[dict] = []
        """Per generation told: its number, mean, std, and the best (smallest) value in it and so far."""

    def generation_of(self, index: int) -> int:
        return index // self.population

    def points(self) -> np.ndarray:
        """The unit-cube points of the current generation, (population, D)."""
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, self.generation, 2]))
        if self.generation == 0:
            return rng.random((self.population, self.dimensions))
        lo, hi = (0.0 - self.mean) / self.std, (1.0 - self.mean) / self.std
        return stats.truncnorm.rvs(lo, hi, loc=self.mean, scale=self.std,
                                   size=(self.population, self.dimensions), random_state=rng)

    def tell(self, points: np.ndarray, objective: np.ndarray) -> None:
        """Fit the next generation to the elite of this one (NaN values: flights not flown, never elite)."""
        objective = np.where(np.isfinite(objective), objective, np.inf)
        order = np.lexsort((np.arange(len(objective)), objective))  # ties: the lower flight index first
        elite = points[order[: self.elite]]
        elite = elite[np.isfinite(objective[order[: self.elite]])]
        best = float(objective.min()) if len(objective) else math.inf
        so_far = min([best] + [h["best_so_far"] for h in self.history])
        self.history.append({"generation": self.generation, "best": best, "best_so_far": so_far,
                             "mean": self.mean.tolist(), "std": self.std.tolist()})
        if len(elite) >= 2:
            a = self.smoothing
            self.mean = a * elite.mean(axis=0) + (1 - a) * self.mean
            self.std = np.maximum(a * elite.std(axis=0) + (1 - a) * self.std, self.min_std)
        self.generation += 1


def points_for(campaign: LoadedCampaign):
    """The point generator of a random or Sobol campaign."""
    spec, d = campaign.spec, len(campaign.dimensions)
    return SobolPoints(spec.seed, d) if spec.sampler.kind == "sobol" else RandomPoints(spec.seed, d)


def falsifier_for(campaign: LoadedCampaign) -> CrossEntropy:
    s = campaign.spec.sampler
    return CrossEntropy(campaign.spec.seed, len(campaign.dimensions), s.population, s.elite_fraction, s.smoothing,
                        s.min_std)
