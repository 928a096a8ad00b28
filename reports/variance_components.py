"""Seed-aware statistics of a paired comparison: the seed × route design of a ladder.

A comparison's route-level differences form a matrix ``d[seed, route]`` (the baseline's
route FDE minus the configuration's, seed by seed). Its mean has three sources of
uncertainty: which seeds were trained, which routes were tested, and their interaction.
The route bootstrap of :func:`reports.analysis.bootstrap_ci` treats the seeds' mean as
fixed; here the seeds are a sample too:

* :func:`two_level_bootstrap_ci` resamples seeds and routes independently (both with
  replacement) and takes the percentile interval of the mean;
* :func:`variance_components` is the two-way random-effects ANOVA of the same matrix
  (one observation per cell), whose standard error of the grand mean gives
  :func:`minimum_detectable_effect` (normal approximation, two-sided) and
  :func:`seeds_needed` for a given effect.
"""

from __future__ import annotations

from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

ALPHA = 0.05
POWER = 0.80
MAX_SEEDS = 100


def finite_routes(d: np.ndarray) -> np.ndarray:
    """The routes (columns) with a finite difference in every seed."""
    return d[:, np.isfinite(d).all(axis=0)]


def two_level_bootstrap_ci(
    d: np.ndarray, resamples: int, seed: int, level: float = 0.95
) -> tuple[float, float]:
    """Percentile interval of the mean of ``d[seed, route]`` with seeds and routes
    resampled independently."""
    rng = np.random.default_rng(seed)
    s, r = d.shape
    means = np.empty(resamples)
    step = max(1, 2_000_000 // max(s * r, 1))
    for lo in range(0, resamples, step):
        hi = min(resamples, lo + step)
        si = rng.integers(0, s, size=(hi - lo, s))
        ri = rng.integers(0, r, size=(hi - lo, r))
        means[lo:hi] = d[si[:, :, None], ri[:, None, :]].mean(axis=(1, 2))
    tail = 100 * (1 - level) / 2
    return float(np.percentile(means, tail)), float(np.percentile(means, 100 - tail))


@dataclass(frozen=True)
class VarianceComponents:
    """Standard deviations of the seed, route and seed × route terms (metres) and the
    standard error of the grand mean for the measured design. With one seed the seed
    and interaction terms cannot be told apart from the route term: they are ``None``
    and ``route`` holds all of the variance between routes."""

    seeds: int
    routes: int
    seed: float | None
    route: float
    seed_route: float | None

    def standard_error(self, seeds: int | None = None) -> float:
        """The grand mean's standard error with ``seeds`` seeds (default: as measured)."""
        s = seeds or self.seeds
        var = self.route**2 / self.routes
        if self.seed is not None and self.seed_route is not None:
            var += self.seed**2 / s + self.seed_route**2 / (s * self.routes)
        return float(np.sqrt(var))

    def to_dict(self) -> dict:
        return {
            "seeds": self.seeds,
            "routes": self.routes,
            "seed_sd": self.seed,
            "route_sd": self.route,
            "seed_route_sd": self.seed_route,
            "standard_error": self.standard_error(),
        }


def variance_components(d: np.ndarray) -> VarianceComponents:
    """Two-way random-effects ANOVA without replication (expected mean squares; negative
    estimates set to zero)."""
    s, r = d.shape
    if r < 2:
        raise ValueError(f"variance components need at least two routes, got {r}")
    grand = d.mean()
    seed_means, route_means = d.mean(axis=1), d.mean(axis=0)
    if s == 1:
        return VarianceComponents(1, r, None, float(d[0].std(ddof=1)), None)
    resid = d - seed_means[:, None] - route_means[None, :] + grand
    ms_err = float((resid**2).sum() / ((s - 1) * (r - 1)))
    ms_seed = float(r * ((seed_means - grand) ** 2).sum() / (s - 1))
    ms_route = float(s * ((route_means - grand) ** 2).sum() / (r - 1))
    return VarianceComponents(
        s,
        r,
        seed=float(np.sqrt(max(0.0, (ms_seed - ms_err) / r))),
        route=float(np.sqrt(max(0.0, (ms_route - ms_err) / s))),
        seed_route=float(np.sqrt(ms_err)),
    )


def minimum_detectable_effect(se: float, power: float = POWER, alpha: float = ALPHA) -> float:
    """The smallest true mean difference a two-sided test at ``alpha`` detects with
    ``power``, for an estimate of standard error ``se``."""
    z = NormalDist()
    return float((z.inv_cdf(1 - alpha / 2) + z.inv_cdf(power)) * se)


def seeds_needed(effect: float, components: VarianceComponents) -> int | None:
    """The fewest seeds (same routes) whose design detects ``effect`` metres at 80 %
    power; ``None`` when the routes alone cannot (or one seed gives no seed estimate)."""
    if components.seed is None:
        return None
    for s in range(1, MAX_SEEDS + 1):
        if minimum_detectable_effect(components.standard_error(s)) <= effect:
            return s
    return None
