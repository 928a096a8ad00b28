"""The paper's statistics from per-sample evaluation records only (DESIGN §9).

Records are the Parquet files ``{config}_seed{seed}_{split}.parquet`` written by
``lit_modules.evaluate``. The analysis checks them first — one file per (config, seed,
split), no sample twice, the same samples for every configuration and seed, the same
seeds as the baseline — then computes every table of ``results.json``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from datamodules.constants import KS
from datamodules.errors import UserError
from lit_modules.diagnostics import SlotValues, interface_health
from lit_modules.drive import RESULTS as DRIVES
from lit_modules.drive import SCENARIO_RESULTS as SCENARIO_DRIVES
from lit_modules.drive import SCRIPTED_RESULTS as SCRIPTED_DRIVES
from lit_modules.drive.scenarios import ABILITIES
from lit_modules.drive.scripted import KINDS
from lit_modules.presets import ALL, BASELINE, CONTROL, PRIMARY
from lit_modules.records import (
    DYN_COLUMNS,
    DYN_CV_COLUMNS,
    OWN_HITS,
    SELECTOR_COUNTS,
    SLOT_LISTS,
    SLOT_SPREADS,
    TAG_COLUMNS,
    record_files,
)
from reports.closed_loop import (
    closed_loop_table,
    load_drives,
    paired_scores,
    route_score_correlation,
    run_score_correlation,
    scenario_table,
)
from reports.pdm import aligned_scores, pdm_table
from reports.probes import load_probes
from reports.progress import progress_table
from reports.variance_components import (
    minimum_detectable_effect,
    seeds_needed,
    two_level_bootstrap_ci,
    variance_components,
)

BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0
SEED_AWARE_KEYS = (
    "ci_seed_route_low",
    "ci_seed_route_high",
    "variance",
    "mde_80",
    "mde_80_rel",
    "seeds_for_10pct",
)
SLICES = ("all", "1-3 valid actors", ">=4 valid actors", "VRU present", "high relevance present")
COLUMNS = [
    "sample_id",
    "route_id",
    "config",
    "seed",
    "split",
    "ade",
    "fde",
    "n_valid_actors",
    "vru_present",
    "high_relevance_present",
    "n_relevant",
    "n_sidecar_selected",
    "n_sidecar_selected_relevant",
]
DIAG = (*SELECTOR_COUNTS, *OWN_HITS, *DYN_COLUMNS, *DYN_CV_COLUMNS, *SLOT_SPREADS)
OPTIONAL = (*DIAG, *SLOT_LISTS, *TAG_COLUMNS, "n_actors_20m")
# The gates a benchmark must pass before it can test the paper's claim (fractions).
GATES = {
    "vision_headroom": 0.25,  # plain_wp's FDE below ego_status's
    "privileged_headroom": 0.40,  # sim_state's FDE below plain_wp's
    "slot_diversity": 0.50,  # RU-sidecar's slot spread against the actors'
    "recall@5_own": 0.70,  # RU-sidecar's own top 5 over all relevant actors
}


class RecordsError(UserError, ValueError):
    """Records that cannot be analysed; the message names the file or configuration."""


@dataclass
class RecordSet:
    """One (config, seed) on one split, rows in sample order."""

    config: str
    seed: int
    path: Path
    sample_id: pa.Array
    route_id: pa.Array
    ade: np.ndarray
    fde: np.ndarray
    l2: np.ndarray  # [n, T]
    columns: dict[str, np.ndarray]
    metadata: dict = field(default_factory=dict)


def _read(path: Path, split: str) -> RecordSet | None:
    pf = pq.ParquetFile(path)
    names = pf.schema_arrow.names
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise RecordsError(f"{path}: not an evaluation record file (missing columns {missing})")
    horizon = sorted((c for c in names if c.startswith("l2_h")), key=lambda c: int(c[4:]))
    cols = COLUMNS + horizon + [c for c in OPTIONAL if c in names]
    t = pf.read(columns=cols)
    splits = set(t.column("split").unique().to_pylist())
    configs = set(t.column("config").unique().to_pylist())
    seeds = set(t.column("seed").unique().to_pylist())
    if len(splits) != 1 or len(configs) != 1 or len(seeds) != 1:
        raise RecordsError(
            f"{path}: mixes configs {sorted(configs)}, seeds {sorted(seeds)} or splits {sorted(splits)}"
        )
    if splits.pop() != split:
        return None
    sid = t.column("sample_id").combine_chunks()
    if pc.count_distinct(sid).as_py() != len(sid):
        raise RecordsError(f"{path}: some samples appear more than once (evaluated twice?)")
    meta = {k.decode(): v.decode() for k, v in (pf.schema_arrow.metadata or {}).items()}
    extra = {
        c: t.column(c).to_numpy(zero_copy_only=False)
        for c in cols
        if c not in ("sample_id", "route_id", "config", "seed", "split", *SLOT_LISTS)
    }
    for c in SLOT_LISTS:
        if c in cols:
            extra[c] = np.asarray(t.column(c).to_pylist(), dtype=object)
    return RecordSet(
        config=configs.pop(),
        seed=int(seeds.pop()),
        path=path,
        sample_id=sid,
        route_id=t.column("route_id").combine_chunks(),
        ade=extra.pop("ade").astype(np.float32),
        fde=extra.pop("fde").astype(np.float32),
        l2=np.stack([extra.pop(c).astype(np.float32) for c in horizon], axis=1),
        columns=extra,
        metadata=meta,
    )


def row_selection(
    config: str, seeds: list[int] | None, row_seeds: dict[str, list[int]] | None
) -> list[int] | None:
    """The seeds read of ``config``: its own in ``row_seeds`` (rows run on more seeds than
    the rest), else ``seeds``; ``None`` for all."""
    return (row_seeds or {}).get(config, seeds)


def load_records(
    directory: Path | str,
    split: str = "test",
    seeds: list[int] | None = None,
    row_seeds: dict[str, list[int]] | None = None,
) -> dict[tuple[str, int], RecordSet]:
    """All record sets of one split under ``directory`` (of ``seeds`` only, when given, or
    of a row's own ``row_seeds``), validated and aligned by sample."""
    directory = Path(directory)
    files = record_files(directory)
    if not files:
        raise RecordsError(
            f"{directory}: no record files (*.parquet); run python -m lit_modules.evaluate first"
        )
    sets: dict[tuple[str, int], RecordSet] = {}
    for path in files:
        rs = _read(path, split)
        if rs is None:
            continue
        wanted = row_selection(rs.config, seeds, row_seeds)
        if wanted is not None and rs.seed not in wanted:
            continue
        key = (rs.config, rs.seed)
        if key in sets:
            raise RecordsError(
                f"{rs.config} seed {rs.seed} was evaluated on {split} twice ({sets[key].path.name} and {path.name}); "
                "keep one: the protocol evaluates the test split once per checkpoint"
            )
        sets[key] = rs
    if not sets:
        which = f" of seeds {sorted(seeds)}" if seeds is not None else ""
        raise RecordsError(f"{directory}: no records of the {split} split{which}")
    _align(sets)
    return sets


def _align(sets: dict[tuple[str, int], RecordSet]) -> None:
    """Put every set in the first set's sample order; refuse differing sample sets."""
    ref_key = min(sets, key=lambda k: (k[0] != BASELINE, k))
    ref = sets[ref_key]
    for rs in sets.values():
        if rs is ref:
            continue
        if len(rs.sample_id) == len(ref.sample_id) and rs.sample_id.equals(ref.sample_id):
            continue
        a, b = set(ref.sample_id.to_pylist()), set(rs.sample_id.to_pylist())
        if a != b:
            raise RecordsError(
                f"{rs.config} seed {rs.seed} ({rs.path.name}) covers other samples than {ref.config} seed {ref.seed}: "
                f"{len(b - a)} only in the first, {len(a - b)} only in the second; paired comparisons need the same "
                "samples (same dataset, split and sample interval)"
            )
        order = {s: i for i, s in enumerate(rs.sample_id.to_pylist())}
        idx = np.array([order[s] for s in ref.sample_id.to_pylist()])
        rs.sample_id, rs.route_id = (
            rs.sample_id.take(pa.array(idx)),
            rs.route_id.take(pa.array(idx)),
        )
        rs.ade, rs.fde, rs.l2 = rs.ade[idx], rs.fde[idx], rs.l2[idx]
        rs.columns = {k: v[idx] for k, v in rs.columns.items()}


def check_seeds(
    sets: dict[tuple[str, int], RecordSet],
    baseline: str = BASELINE,
    seeds: list[int] | None = None,
    row_seeds: dict[str, list[int]] | None = None,
) -> dict[str, list[int]]:
    """Each row's seeds. A row must have every seed of the baseline's that it was asked
    for (all of them, unless the selection gives the baseline more seeds than the row)."""
    found: dict[str, list[int]] = {}
    for c, s in sets:
        found.setdefault(c, []).append(s)
    found = {c: sorted(v) for c, v in found.items()}
    if baseline not in found:
        raise RecordsError(
            f"no records of the baseline {baseline!r}: every comparison is against it"
        )
    unknown = sorted(set(row_seeds or {}) - set(found))
    if unknown:
        raise RecordsError(
            f"--row-seeds names {unknown}, which have no records of these seeds; "
            f"the rows with records: {sorted(found)}"
        )
    for c, v in found.items():
        wanted = set(found[baseline])
        if (selected := row_selection(c, seeds, row_seeds)) is not None:
            wanted &= set(selected)
        missing = sorted(wanted - set(v))
        if missing:
            raise RecordsError(
                f"{c} lacks seeds {missing} that {baseline} has; evaluate them, drop them from "
                f"{baseline}, or analyse the seeds every row has (--seeds, with --row-seeds "
                "ROW=SEEDS for the rows run on more)"
            )
    return found


def shared_seeds(seeds: dict[str, list[int]], config: str, other: str) -> list[int]:
    """The seeds two rows share: what a comparison between them pairs."""
    return sorted(set(seeds[config]) & set(seeds[other]))


def _std(values: list[float]) -> float | None:
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


def route_means(values: np.ndarray, route_idx: np.ndarray, n_routes: int) -> np.ndarray:
    """Mean of ``values`` per route over its finite samples."""
    ok = np.isfinite(values)
    s = np.bincount(route_idx[ok], weights=values[ok], minlength=n_routes)
    c = np.bincount(route_idx[ok], minlength=n_routes)
    with np.errstate(invalid="ignore", divide="ignore"):
        return s / c


def bootstrap_ci(
    values: np.ndarray, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> tuple[float, float]:
    """95 % percentile bootstrap interval of the mean (routes resampled with replacement)."""
    rng = np.random.default_rng(seed)
    n = len(values)
    means = np.empty(resamples)
    step = max(1, 2_000_000 // max(n, 1))
    for lo in range(0, resamples, step):
        hi = min(resamples, lo + step)
        idx = rng.integers(0, n, size=(hi - lo, n))
        means[lo:hi] = values[idx].mean(axis=1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def paired(
    sets, config: str, baseline: str, seeds: list[int], route_idx, route_names: list[str]
) -> dict:
    """Route-level ΔFDE = FDE_base(route) - FDE_config(route), per seed, averaged over seeds
    (the route bootstrap; each route's Δ in ``route_delta``, for the report's distribution),
    beside the seed-aware figures of the seed × route matrix: the two-level bootstrap, the
    variance components and the design's power."""
    n_routes = len(route_names)
    base = np.array([route_means(sets[(baseline, s)].fde, route_idx, n_routes) for s in seeds])
    conf = np.array([route_means(sets[(config, s)].fde, route_idx, n_routes) for s in seeds])
    diff = base - conf
    keep = np.isfinite(diff).all(axis=0)
    grid = diff[:, keep]
    d = grid.mean(axis=0)
    lo, hi = bootstrap_ci(d)
    wins = int((d > 0).sum())
    return {
        "config": config,
        "baseline": baseline,
        "seeds": list(seeds),
        "mean_delta": float(d.mean()),
        "median_delta": float(np.median(d)),
        "ci_low": lo,
        "ci_high": hi,
        "wins": wins,
        "routes": len(d),
        "win_rate": wins / len(d) if len(d) else None,
        "route_delta": dict(zip(np.asarray(route_names)[keep].tolist(), d.tolist(), strict=True)),
    } | seed_aware(grid, float(base[:, keep].mean()))


def seed_aware(grid: np.ndarray, baseline_fde: float) -> dict:
    """The two-level (seed and route) bootstrap interval, the variance components, and the
    smallest FDE reduction this design detects at 80 % power (metres and as a fraction of
    the baseline's FDE), with the seeds a 10 % reduction would need."""
    if grid.shape[1] < 2:  # no spread between routes to estimate
        return dict.fromkeys(SEED_AWARE_KEYS)
    slo, shi = two_level_bootstrap_ci(grid, BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED)
    comp = variance_components(grid)
    mde = minimum_detectable_effect(comp.standard_error())
    return {
        "ci_seed_route_low": slo,
        "ci_seed_route_high": shi,
        "variance": comp.to_dict(),
        "mde_80": mde,
        "mde_80_rel": mde / baseline_fde,
        "seeds_for_10pct": seeds_needed(0.10 * baseline_fde, comp),
    }


def slice_masks(rs: RecordSet) -> dict[str, np.ndarray]:
    n = rs.columns["n_valid_actors"]
    return {
        "all": np.ones(len(n), dtype=bool),
        "1-3 valid actors": (n >= 1) & (n <= 3),
        ">=4 valid actors": n >= 4,
        "VRU present": rs.columns["vru_present"].astype(bool),
        "high relevance present": rs.columns["high_relevance_present"].astype(bool),
    }


def _nanmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean(dtype=np.float64)) if len(x) else float("nan")


def _reduction(ref: float | None, value: float | None) -> float | None:
    if ref is None or value is None or not math.isfinite(ref) or ref == 0:
        return None
    return (ref - value) / ref


@dataclass(frozen=True)
class Aligned:
    """Validated, aligned records and what every table needs from them."""

    sets: dict[tuple[str, int], RecordSet]
    seeds: dict[str, list[int]]
    order: list[str]
    route_idx: np.ndarray
    n_routes: int
    route_names: list[str] = field(default_factory=list)

    @property
    def ref(self) -> RecordSet:
        return next(iter(self.sets.values()))

    def fde_over_seeds(self, config: str, mask: np.ndarray | None = None) -> float | None:
        """Mean over seeds of the config's FDE on ``mask`` (all samples by default)."""
        if mask is not None and not mask.any():
            return None
        return float(
            np.mean(
                [
                    _nanmean(
                        self.sets[(config, s)].fde
                        if mask is None
                        else self.sets[(config, s)].fde[mask]
                    )
                    for s in self.seeds[config]
                ]
            )
        )


def align(
    directory: Path | str,
    split: str,
    seeds: list[int] | None = None,
    row_seeds: dict[str, list[int]] | None = None,
) -> Aligned:
    sets = load_records(directory, split, seeds, row_seeds)
    seeds = check_seeds(sets, BASELINE, seeds, row_seeds)
    order = [c for c in ALL if c in seeds] + sorted(c for c in seeds if c not in ALL)
    encoded = pc.dictionary_encode(next(iter(sets.values())).route_id)
    route_idx = encoded.indices.to_numpy(zero_copy_only=False).astype(np.int64)
    names = [str(n) for n in encoded.dictionary.to_pylist()]
    return Aligned(sets, seeds, order, route_idx, len(names), names)


def main_table(a: Aligned) -> list[dict]:
    """ADE/FDE mean ± std over seeds, and the seed-wise FDE reduction against the baseline."""
    per_seed = {
        (c, s): {
            "ade": _nanmean(a.sets[(c, s)].ade),
            "fde": _nanmean(a.sets[(c, s)].fde),
            "fde_route": _nanmean(route_means(a.sets[(c, s)].fde, a.route_idx, a.n_routes)),
        }
        for c in a.order
        for s in a.seeds[c]
    }
    rows = []
    for c in a.order:
        ss = a.seeds[c]
        ade = [per_seed[(c, s)]["ade"] for s in ss]
        fde = [per_seed[(c, s)]["fde"] for s in ss]
        red = None
        if c != BASELINE:
            red = float(
                np.mean(
                    [
                        _reduction(per_seed[(BASELINE, s)]["fde"], per_seed[(c, s)]["fde"])
                        for s in shared_seeds(a.seeds, c, BASELINE)
                    ]
                )
            )
        rows.append(
            {
                "config": c,
                "name": ALL[c].name if c in ALL else c,
                "seeds": ss,
                "ade_mean": float(np.mean(ade)),
                "ade_std": _std(ade),
                "fde_mean": float(np.mean(fde)),
                "fde_std": _std(fde),
                "rel_fde_reduction": red,
                "fde_route_weighted_mean": float(
                    np.mean([per_seed[(c, s)]["fde_route"] for s in ss])
                ),
                "convergence": {str(s): convergence(a.sets[(c, s)]) for s in ss},
            }
        )
    return rows


def convergence(rs: RecordSet) -> dict | None:
    """The run's best and last step and whether it converged (records of trained
    checkpoints; ``None`` for parameter-free references and older records)."""
    raw = rs.metadata.get("convergence")
    return json.loads(raw) if raw else None


def converged_label(row: dict) -> str:
    """How many ("k/n") of a main-table row's seeds converged (of those whose records say),
    or "–" when none say (parameter-free references, records before the rule)."""
    known = [c["converged"] for c in (row.get("convergence") or {}).values() if c]
    return f"{sum(known)}/{len(known)}" if known else "–"


def paired_against(a: Aligned, against: str) -> list[dict]:
    """The route-paired comparison of every row with the row its ``against`` field names."""
    return [
        paired(a.sets, c, ref, shared_seeds(a.seeds, c, ref), a.route_idx, a.route_names)
        for c, ref in pairs_of(a, against)
    ]


def pairs_of(a: Aligned, against: str) -> list[tuple[str, str]]:
    """(row, the row it is read against) from the ladder table's ``against`` field
    (``control``: its matched control; ``ablates``: the full recipe it removes a loss from),
    where both have records of a seed they share."""
    out = []
    for c in a.order:
        other = getattr(ALL[c], against) if c in ALL else None
        if other in a.seeds and shared_seeds(a.seeds, c, other):
            out.append((c, other))
    return out


def slices_table(a: Aligned) -> list[dict]:
    """The paper's actor-conditioned slices, with the primary row against its control and
    against the baseline."""
    masks = slice_masks(a.ref)
    out = []
    for name in SLICES:
        m = masks[name]
        fde = {c: a.fde_over_seeds(c, m) for c in a.order}
        out.append(
            {
                "slice": name,
                "samples": int(m.sum()),
                "fde": fde,
                "reduction_vs_control": _reduction(fde.get(CONTROL), fde.get(PRIMARY)),
                "reduction_vs_baseline": _reduction(fde.get(BASELINE), fde.get(PRIMARY)),
            }
        )
    return out


def interactions_table(a: Aligned) -> list[dict]:
    """FDE by the generator's interaction tags (a sample may carry several)."""
    cols = a.ref.columns
    out = []
    for name in TAG_COLUMNS:
        if name not in cols:
            continue
        m = cols[name].astype(bool)
        out.append(
            {
                "tag": name.removeprefix("tag_"),
                "samples": int(m.sum()),
                "share": float(m.mean()) if len(m) else None,
                "fde": {c: a.fde_over_seeds(c, m) for c in a.order},
            }
        )
    return out


def actor_count_bins(n: np.ndarray, parts: int = 4) -> list[tuple[int, int]]:
    """Integer bins ``[lo, hi]`` of the actor count cut at (about) equal sample shares, so no
    bin holds most of the samples unless a single count does."""
    values, counts = np.unique(n, return_counts=True)
    share = np.cumsum(counts) / len(n)
    bins, lo, k = [], int(values[0]), 1
    for i, (v, c) in enumerate(zip(values, share, strict=True)):
        if c >= k / parts - 1e-12 or i == len(values) - 1:
            bins.append((lo, int(v)))
            k = int(c * parts + 1e-9) + 1
            if i + 1 < len(values):
                lo = int(values[i + 1])
    return bins


def actor_count_table(a: Aligned) -> list[dict]:
    """FDE by the number of actors within 20 m, in quartile bins."""
    if "n_actors_20m" not in a.ref.columns:
        return []
    n = a.ref.columns["n_actors_20m"].astype(np.int64)
    out = []
    for lo, hi in actor_count_bins(n):
        m = (n >= lo) & (n <= hi)
        out.append(
            {
                "slice": f"{lo}-{hi} actors within 20 m" if hi > lo else f"{lo} actors within 20 m",
                "samples": int(m.sum()),
                "share": float(m.mean()),
                "fde": {c: a.fde_over_seeds(c, m) for c in a.order},
            }
        )
    return out


def record_health(rs: RecordSet) -> dict[str, float]:
    """A student row's actor-interface health from its records (one seed): the records'
    per-sample columns into :func:`lit_modules.diagnostics.interface_health`, the function
    that wrote the run's ``….diagnostics.json``."""
    col = rs.columns
    if f"own_hits@{KS[-1]}" not in col:  # records from before the own top-K columns
        return interface_health(col)
    slots = SlotValues(*(_concat(col[c]) for c in SLOT_LISTS))
    return interface_health(col, slots)


def _concat(lists: np.ndarray) -> np.ndarray:
    """One record column of per-sample lists as one array (samples without values skipped)."""
    return np.concatenate([np.asarray(v) for v in lists if v is not None] or [np.zeros(0)])


def diagnostics_runs(a: Aligned) -> list[dict]:
    """Each student run's actor-interface health: the values of its ``….diagnostics.json``."""
    out = []
    for c in a.order:
        cols = a.sets[(c, a.seeds[c][0])].columns
        if "sel_relevant" not in cols or np.all(np.isnan(cols["sel_relevant"].astype(float))):
            continue
        out += [{"config": c, "seed": s, **record_health(a.sets[(c, s)])} for s in a.seeds[c]]
    return out


def diagnostics_table(runs: list[dict]) -> dict[str, dict[str, float]]:
    """Each student row's health, the mean over its runs (seeds)."""
    per_config: dict[str, list[dict]] = {}
    for run in runs:
        values = {k: v for k, v in run.items() if k not in ("config", "seed")}
        per_config.setdefault(run["config"], []).append(values)
    return {
        c: {k: float(np.nanmean([p[k] for p in per])) for k in per[0]}
        for c, per in per_config.items()
    }


def headroom(main: list[dict]) -> dict:
    """How much the cameras add to a blind model, and how much exact state adds to the
    cameras (fractions of FDE; the benchmark's gates). Each row compared with the baseline
    is the one row of its role: the trained blind model, the teacher (the whole scene
    state), the privileged row given the road users' present state only, the oracle."""
    from lit_modules.interfaces import get_interface
    from lit_modules.presets import Role

    fde = {r["config"]: r["fde_mean"] for r in main}

    def of(role: Role, admits=lambda interface: True) -> float | None:
        """FDE of the one row of ``role`` whose interface ``admits`` (None: not run)."""
        (cid,) = (
            c for c, r in ALL.items() if r.role is role and admits(get_interface(r.interface))
        )
        return fde.get(cid)

    base = fde.get(BASELINE)
    out = {
        "vision_headroom": _reduction(of(Role.BLIND, lambda i: i.trainable), base),
        "privileged_headroom": _reduction(base, of(Role.TEACHER)),
        "privileged_headroom_road_users": _reduction(
            base, of(Role.PRIVILEGED, lambda i: "actor_future" not in i.privileged_keys)
        ),
        "oracle_headroom": _reduction(base, of(Role.ORACLE)),
    }
    return {k: v for k, v in out.items() if v is not None}


def gates(head: dict, diagnostics: dict) -> dict:
    """Each gate's threshold, value and whether it holds (null: not measured)."""
    primary = diagnostics.get(PRIMARY, {})
    values = {
        "vision_headroom": head.get("vision_headroom"),
        "privileged_headroom": head.get("privileged_headroom"),
        "slot_diversity": primary.get("slot_diversity"),
        "recall@5_own": primary.get("recall@5_own"),
    }
    return {
        name: {
            "threshold": GATES[name],
            "value": v,
            "holds": None if v is None or not math.isfinite(v) else bool(v >= GATES[name]),
        }
        for name, v in values.items()
    }


def analyze(
    directory: Path | str,
    split: str = "test",
    seeds: list[int] | None = None,
    row_seeds: dict[str, list[int]] | None = None,
) -> dict:
    """Every quantity of ``results.json`` from the records under ``directory``; with
    ``seeds``, from those seeds' records only (a ladder whose later seeds are still running
    is analysed over the seeds every row has), and with ``row_seeds``, the named rows'
    (the decisive rows, run on more seeds) from theirs. Each row is tabled over its own
    seeds, each comparison over the seeds both rows share."""
    a = align(directory, split, seeds, row_seeds)
    pdm = {k: aligned_scores(rs.path, rs.sample_id.to_pylist()) for k, rs in a.sets.items()}
    main = main_table(a)
    runs = diagnostics_runs(a)
    diagnostics = diagnostics_table(runs)
    head = headroom(main)
    g = a.sets[(BASELINE, a.seeds[BASELINE][0])].columns
    hit = float(g["n_sidecar_selected_relevant"].sum())
    generator = {
        "coverage@5": hit / float(g["n_relevant"].sum()) if g["n_relevant"].sum() else None,
        "precision@5": hit / float(g["n_sidecar_selected"].sum())
        if g["n_sidecar_selected"].sum()
        else None,
    }
    return {
        "main": main,
        "route_paired": [
            paired(
                a.sets, c, BASELINE, shared_seeds(a.seeds, c, BASELINE), a.route_idx, a.route_names
            )
            for c in a.order
            if c != BASELINE
        ],
        "route_paired_vs_control": paired_against(a, "control"),
        "route_paired_vs_full": paired_against(a, "ablates"),
        "slices": slices_table(a),
        "interactions": interactions_table(a),
        "actor_count_slices": actor_count_table(a),
        "horizon_l2": {
            c: [
                float(v)
                for v in np.mean(
                    [np.nanmean(a.sets[(c, s)].l2, axis=0) for s in a.seeds[c]], axis=0
                )
            ]
            for c in a.order
        },
        "actor_diagnostics": diagnostics,
        "actor_diagnostics_runs": runs,
        "progress": progress_table(a.sets, a.order, a.seeds),
        "probes": load_probes(Path(directory).parent),
        "pdm": pdm_table(pdm, a.order, a.seeds),
        "headroom": head,
        "gates": gates(head, diagnostics),
        "generator": generator,
        "splits": _splits(a, split),
        "meta": _meta(a, split, seeds, row_seeds),
        **closed_loop_results(a, Path(directory).parent, pdm),
    }


def closed_loop_results(a: Aligned, ladder: Path, pdm: dict) -> dict:
    """The closed-loop section, when ``python -m lit_modules.drive`` wrote records in the
    ladder folder (whole routes, and the scenario suite when it was driven)."""
    folder = ladder / DRIVES
    if not folder.is_dir() or not any(folder.glob("*.parquet")):
        return {}
    drives = load_drives(folder)
    scenarios = ladder / SCENARIO_DRIVES
    suite = scenario_table(load_drives(scenarios)) if any(scenarios.glob("*.parquet")) else []
    scripted_folder = ladder / SCRIPTED_DRIVES
    scripted = (
        scenario_table(load_drives(scripted_folder))
        if any(scripted_folder.glob("*.parquet"))
        else []
    )

    def per_route(values: dict[int, np.ndarray]) -> dict[str, float]:
        means = np.mean([route_means(v, a.route_idx, a.n_routes) for v in values.values()], axis=0)
        return dict(zip(a.route_names, means.tolist(), strict=True))

    route_fde = {c: per_route({s: a.sets[(c, s)].fde for s in a.seeds[c]}) for c in a.order}
    route_epdms = {
        c: per_route({s: pdm[(c, s)]["epdms"] for s in a.seeds[c]})
        for c in a.order
        if all(pdm.get((c, s)) is not None for s in a.seeds[c])
    }
    run_fde = {(c, s): float(np.nanmean(a.sets[(c, s)].fde)) for c in a.order for s in a.seeds[c]}
    run_epdms = {k: float(np.mean(v["epdms"])) for k, v in pdm.items() if v is not None}
    drivers = {c for c, _ in drives}
    pairs = [(c, ALL[c].control) for c in ALL if c in drivers and ALL[c].control in drivers]
    return {
        "closed_loop": {
            "table": closed_loop_table(drives),
            "paired_vs_control": paired_scores(
                drives,
                pairs,
                bootstrap_ci,
                lambda grid: two_level_bootstrap_ci(grid, BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED),
            ),
            "fde_score_spearman": route_score_correlation(drives, route_fde),
            "pdm_score_spearman": route_score_correlation(drives, route_epdms),
            "fde_model_spearman": run_score_correlation(drives, run_fde),
            "pdm_model_spearman": run_score_correlation(drives, run_epdms),
            "scenarios": suite,
            "abilities": [a for a in ABILITIES if any(a in r["per_ability"] for r in suite)],
            "scripted": scripted,
            "scripted_kinds": [k for k in KINDS if any(k in r["per_ability"] for r in scripted)],
        }
    }


def _splits(a: Aligned, split: str) -> dict:
    splits = {}
    try:
        base = a.sets[(BASELINE, a.seeds[BASELINE][0])]
        prov = json.loads(base.metadata.get("train_provenance", "{}") or "{}")
        for name, info in (prov.get("data", {}).get("splits") or {}).items():
            splits[name] = {"routes": info["routes"], "samples": info["samples"]}
    except json.JSONDecodeError:
        pass
    splits[split] = {"routes": int(a.n_routes), "samples": len(a.ref.sample_id)}
    return splits


def _meta(
    a: Aligned, split: str, seeds: list[int] | None, row_seeds: dict[str, list[int]] | None
) -> dict:
    return {
        "split": split,
        "seeds": sorted(seeds) if seeds is not None else None,
        "row_seeds": {c: sorted(v) for c, v in row_seeds.items()} if row_seeds else None,
        "baseline": BASELINE,
        "control": CONTROL,
        "primary": PRIMARY,
        "bootstrap": {"resamples": BOOTSTRAP_RESAMPLES, "seed": BOOTSTRAP_SEED},
        "records": sorted(rs.path.name for rs in a.sets.values()),
        "provenance": {
            f"{c}_seed{s}": json.loads(rs.metadata.get("train_provenance", "{}") or "{}")
            for (c, s), rs in a.sets.items()
        },
        "run_configs": {
            f"{c}_seed{s}": rs.metadata.get("run_config") for (c, s), rs in a.sets.items()
        },
    }


def _clean(obj):
    """JSON-safe: NaN and infinities become null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    return obj


def write_results(results: dict, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(json.dumps(_clean(results), indent=1))
    tmp.replace(out)
