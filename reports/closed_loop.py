"""Closed-loop results beside the open-loop ones: driving score, route completion, success
(completed with no infraction) and infractions per 100 km per driver (mean ± std over
seeds), the route-paired Δ driving score of every row against its matched control over the
seeds both were driven on, with the route and the seed × route bootstrap CIs, and how well
a route's open-loop FDE and PDM score predict its closed-loop score (rank correlation over
routes)."""

from __future__ import annotations

import json
import math
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from lit_modules.drive.infractions import DISTANCE_EVENTS, PENALTY, Ending
from lit_modules.presets import ALL

DRIVER = re.compile(r"^(?P<config>.+)_seed(?P<seed>\d+)$")
INFRACTION_KINDS = (*PENALTY, *DISTANCE_EVENTS)


def load_drives(folder: Path) -> dict[tuple[str, int | None], dict[str, dict]]:
    """``{(config, seed or None for references): {route or scenario: row}}`` from the
    Parquet records."""
    out = {}
    for path in sorted(Path(folder).glob("*.parquet")):
        m = DRIVER.match(path.stem)
        key = (m["config"], int(m["seed"])) if m else (path.stem, None)
        rows = pq.read_table(path).to_pylist()
        out[key] = {
            r.get("scenario") or r["route"]: {**r, "infractions": json.loads(r["infractions"])}
            for r in rows
        }
    return out


def _by_config(drives: dict) -> dict[str, list[dict[str, dict]]]:
    """Each driver's runs (one per seed), in the ladder's order, references last."""
    by_config: dict[str, list[dict[str, dict]]] = {}
    for (config, _seed), routes in sorted(drives.items(), key=lambda kv: str(kv[0])):
        by_config.setdefault(config, []).append(routes)
    order = [c for c in ALL if c in by_config] + sorted(c for c in by_config if c not in ALL)
    return {c: by_config[c] for c in order}


def _mean_std(values: list[float]) -> tuple[float, float | None]:
    return float(np.mean(values)), (float(np.std(values, ddof=1)) if len(values) > 1 else None)


def scenario_table(drives: dict) -> list[dict]:
    """The scenario suite per driver: success rate (completed with no infraction) over
    every scenario and per ability, each a mean over seeds (± std), and the driving score."""
    table = []
    for config, runs in _by_config(drives).items():
        success, std = _mean_std([np.mean([r["success"] for r in run.values()]) for run in runs])
        score, score_std = _mean_std(
            [np.mean([r["driving_score"] for r in run.values()]) for run in runs]
        )
        abilities = sorted({r["ability"] for run in runs for r in run.values()})
        per_ability = {}
        for ability in abilities:
            rates = [
                np.mean([r["success"] for r in run.values() if r["ability"] == ability])
                for run in runs
                if any(r["ability"] == ability for r in run.values())
            ]
            n = sum(r["ability"] == ability for r in runs[0].values())
            trials = [r["success"] for run in runs for r in run.values() if r["ability"] == ability]
            lo, hi = wilson_ci(sum(trials), len(trials))
            per_ability[ability] = {
                "success": float(np.mean(rates)),
                "scenarios": n,
                "ci_low": lo,
                "ci_high": hi,
            }
        table.append(
            {
                "config": config,
                "seeds": len(runs),
                "scenarios": len(runs[0]),
                "success": success,
                "success_std": std,
                "driving_score": score,
                "driving_score_std": score_std,
                "per_ability": per_ability,
            }
        )
    return table


def wilson_ci(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson's 95 % score interval of a success rate (pooled over seeds: their
    scenarios are the same places, so it is narrower than across independent drives)."""
    if trials == 0:
        return float("nan"), float("nan")
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = (
        z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    )
    # Clipped: at 0 or n successes the bound is 0 or 1 exactly, which rounding can overshoot
    # (a table then reads "-0 %").
    return max(0.0, centre - half), min(1.0, centre + half)


def _spearman(a: np.ndarray, b: np.ndarray) -> float | None:
    """Spearman's rho with tied values sharing their average rank (driving scores tie
    at 0 and 100 all the time); ``None`` below three routes or for a constant side."""
    import torch
    from torchmetrics.functional import spearman_corrcoef

    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.ptp(a[ok]) == 0 or np.ptp(b[ok]) == 0:
        return None
    ta, tb = (torch.as_tensor(x[ok], dtype=torch.float64) for x in (a, b))
    return float(spearman_corrcoef(ta, tb))


def closed_loop_table(drives: dict) -> list[dict]:
    """One row per driver: means over routes, then mean ± std over seeds."""
    table = []
    for config, runs in _by_config(drives).items():
        ds, ds_std = _mean_std(
            [np.mean([r["driving_score"] for r in run.values()]) for run in runs]
        )
        rc, rc_std = _mean_std(
            [np.mean([r["route_completion"] for r in run.values()]) for run in runs]
        )
        km = sum(r["distance_m"] for run in runs for r in run.values()) / 1000.0
        counts = Counter(i["kind"] for run in runs for r in run.values() for i in r["infractions"])
        table.append(
            {
                "config": config,
                "seeds": len(runs),
                "routes": len(runs[0]),
                "driving_score": ds,
                "driving_score_std": ds_std,
                "route_completion": rc,
                "route_completion_std": rc_std,
                "completed": float(
                    np.mean([r["ending"] == Ending.COMPLETED for run in runs for r in run.values()])
                ),
                # Completed with no infraction of any kind (Bench2Drive's success).
                "success": float(
                    np.mean([bool(r.get("success")) for run in runs for r in run.values()])
                ),
                "endings": {
                    e.value: float(
                        np.mean([r["ending"] == e for run in runs for r in run.values()])
                    )
                    for e in Ending
                },
                "outside_lanes_pct": float(
                    np.mean([r.get("outside_lanes_pct", 0.0) for run in runs for r in run.values()])
                ),
                "per_100km": {
                    k: (100.0 * counts[k] / km if km > 0 else None) for k in INFRACTION_KINDS
                },
                "km": km,
            }
        )
    return table


def route_scores(drives: dict, config: str) -> dict[str, float]:
    """Driving score per route, averaged over the config's seeds."""
    runs = [routes for (c, _s), routes in drives.items() if c == config]
    names = sorted(set.intersection(*(set(r) for r in runs))) if runs else []
    return {n: float(np.mean([run[n]["driving_score"] for run in runs])) for n in names}


def driven_seeds(drives: dict, config: str) -> list[int]:
    return sorted(s for c, s in drives if c == config and s is not None)


def paired_scores(drives: dict, pairs: list[tuple[str, str]], bootstrap, two_level) -> list[dict]:
    """Route-level Δ driving score = score(row) − score(control), seed by seed over the
    seeds both were driven on (a row's later seeds wait for its control's), averaged over
    them: the route bootstrap's 95 % CI (``bootstrap(d[route])``) and, from two seeds on,
    the two-level one that resamples seeds too (``two_level(d[seed, route])``)."""
    out = []
    for config, control in pairs:
        seeds = sorted(set(driven_seeds(drives, config)) & set(driven_seeds(drives, control)))
        runs = [(drives[(config, s)], drives[(control, s)]) for s in seeds]
        routes = sorted(set.intersection(*(set(a) & set(b) for a, b in runs))) if seeds else []
        if not routes:
            continue
        grid = np.array(
            [[a[r]["driving_score"] - b[r]["driving_score"] for r in routes] for a, b in runs]
        )
        d = grid.mean(axis=0)
        lo, hi = bootstrap(d)
        slo, shi = two_level(grid) if len(seeds) > 1 and len(routes) > 1 else (None, None)
        out.append(
            {
                "config": config,
                "control": control,
                "seeds": seeds,
                "mean_delta": float(d.mean()),
                "ci_low": lo,
                "ci_high": hi,
                "ci_seed_route_low": slo,
                "ci_seed_route_high": shi,
                "wins": int((d > 0).sum()),
                "routes": len(d),
            }
        )
    return out


def route_score_correlation(drives: dict, per_route: dict[str, dict[str, float]]) -> dict:
    """Spearman correlation over routes of an open-loop figure (FDE, the PDM score) and
    the closed-loop driving score, per config."""
    out = {}
    for config, values in per_route.items():
        scores = route_scores(drives, config)
        routes = sorted(set(scores) & set(values))
        if routes:
            out[config] = _spearman(
                np.array([values[r] for r in routes]), np.array([scores[r] for r in routes])
            )
    return out


def run_score_correlation(drives: dict, per_run: dict[tuple[str, int], float]) -> dict:
    """Spearman correlation across the driven runs (each trained config and seed) of a
    run's open-loop figure (its mean FDE or PDM score on the test samples) and its mean
    driving score: whether the open-loop figure ranks the models as driving does (NAVSIM's
    question, asked of whole models rather than of routes)."""
    runs = sorted(k for k in per_run if k in drives)
    score = [float(np.mean([r["driving_score"] for r in drives[k].values()])) for k in runs]
    rho = _spearman(np.array([per_run[k] for k in runs]), np.array(score)) if runs else None
    return {"runs": len(runs), "rho": rho}
