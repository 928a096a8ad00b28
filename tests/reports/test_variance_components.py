"""Seed-aware statistics of a paired comparison, against hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from reports.analysis import bootstrap_ci, seed_aware
from reports.variance_components import (
    minimum_detectable_effect,
    seeds_needed,
    two_level_bootstrap_ci,
    variance_components,
)

Z = 1.959964 + 0.841621  # z(0.975) + z(0.80)


def test_variance_components_of_a_grid_by_hand():
    # Seed means 2 and 4, route means 2, 3, 4, grand mean 3, no interaction:
    # MS_seed = 3 * (1 + 1) / 1 = 6, MS_route = 2 * (1 + 0 + 1) / 2 = 2, MS_err = 0, so
    # var(seed) = 6 / 3 = 2, var(route) = 2 / 2 = 1 and SE^2 = 2/2 + 1/3 + 0.
    c = variance_components(np.array([[1.0, 2.0, 3.0], [3.0, 4.0, 5.0]]))
    assert c.seed == pytest.approx(2**0.5) and c.route == pytest.approx(1.0)
    assert c.seed_route == pytest.approx(0.0)
    assert c.standard_error() == pytest.approx((1 + 1 / 3) ** 0.5)
    # Only interaction: residuals -1, 1, 1, -1 on one degree of freedom, MS_err = 4;
    # MS_seed = MS_route = 0 give negative estimates, set to zero; SE^2 = 4 / 4.
    c = variance_components(np.array([[0.0, 2.0], [2.0, 0.0]]))
    assert (c.seed, c.route, c.seed_route) == (0.0, 0.0, pytest.approx(2.0))
    assert c.standard_error() == pytest.approx(1.0)
    assert c.standard_error(seeds=8) == pytest.approx(0.5)  # 4 / (8 * 2)


def test_one_seed_leaves_only_the_route_term():
    c = variance_components(np.array([[1.0, 3.0, 5.0]]))
    assert c.seed is None and c.seed_route is None and c.route == pytest.approx(2.0)
    assert c.standard_error() == pytest.approx(2 / 3**0.5)
    assert seeds_needed(0.1, c) is None


def test_power_and_seeds_needed():
    assert minimum_detectable_effect(1.0) == pytest.approx(Z, rel=1e-5)
    # Seed SD 0.3, route SD 0 and no interaction: MDE(S) = Z * 0.3 / sqrt(S) <= 0.5
    # first at S = ceil((Z * 0.3 / 0.5)^2) = ceil(2.826) = 3.
    c = variance_components(np.array([[0.0, 0.0], [0.6, 0.6]]))
    assert c.seed == pytest.approx(0.3 * 2**0.5)  # two seeds 0.6 apart: var = 0.18
    c = type(c)(2, 2, seed=0.3, route=0.0, seed_route=0.0)
    assert seeds_needed(0.5, c) == 3
    assert seeds_needed(0.5, type(c)(2, 2, seed=0.3, route=10.0, seed_route=0.0)) is None


def test_the_two_level_bootstrap_sees_the_seeds_that_the_route_bootstrap_averages_away():
    # Every route alike within a seed, seeds 1 and 3: the route bootstrap of the seeds'
    # mean is the point 2; resampling seeds gives means 1, 2, 3 with weights 1/4, 1/2,
    # 1/4, so its 95 % interval is [1, 3].
    grid = np.array([[1.0] * 5, [3.0] * 5])
    assert bootstrap_ci(grid.mean(axis=0)) == (2.0, 2.0)
    assert two_level_bootstrap_ci(grid, 4000, 0) == (1.0, 3.0)
    # With one seed it is the route bootstrap (the same draws are not shared, so close).
    rng = np.random.default_rng(1)
    one = rng.normal(size=(1, 40))
    lo, hi = two_level_bootstrap_ci(one, 10_000, 0)
    blo, bhi = bootstrap_ci(one[0])
    assert lo == pytest.approx(blo, abs=0.05) and hi == pytest.approx(bhi, abs=0.05)


def test_seed_aware_summary_of_a_comparison():
    grid = np.array([[1.0, 2.0, 3.0], [3.0, 4.0, 5.0]])
    out = seed_aware(grid, baseline_fde=10.0)
    mde = Z * (1 + 1 / 3) ** 0.5
    assert out["mde_80"] == pytest.approx(mde, rel=1e-5)
    assert out["mde_80_rel"] == pytest.approx(mde / 10.0, rel=1e-5)
    assert out["variance"]["seeds"] == 2 and out["variance"]["routes"] == 3
    assert out["ci_seed_route_low"] <= 3.0 <= out["ci_seed_route_high"]
    # A 1 m reduction: Z^2 * (2 / S + 1/3) <= 1 never holds (the routes alone give
    # Z^2 / 3 = 2.6): no number of seeds is enough.
    assert out["seeds_for_10pct"] is None
    assert set(seed_aware(grid[:, :1], 10.0).values()) == {None}
