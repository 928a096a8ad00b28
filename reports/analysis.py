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

from lit_modules.presets import ALL

BASELINE = "plain_wp"
CONTROL = "wp_student"
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0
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
DIAG = (
    "sel_relevant",
    "sel_hits@3",
    "sel_top@3",
    "sel_hits@5",
    "sel_top@5",
    "dyn_ade_sum",
    "dyn_ade_n",
    "dyn_fde_sum",
    "dyn_fde_n",
)


class RecordsError(ValueError):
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
    cols = COLUMNS + horizon + [c for c in DIAG if c in names]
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
        if c not in ("sample_id", "route_id", "config", "seed", "split")
    }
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


def load_records(directory: Path | str, split: str = "test") -> dict[tuple[str, int], RecordSet]:
    """All record sets of one split under ``directory``, validated and aligned by sample."""
    directory = Path(directory)
    files = sorted(directory.glob("*.parquet"))
    if not files:
        raise RecordsError(
            f"{directory}: no record files (*.parquet); run python -m lit_modules.evaluate first"
        )
    sets: dict[tuple[str, int], RecordSet] = {}
    for path in files:
        rs = _read(path, split)
        if rs is None:
            continue
        key = (rs.config, rs.seed)
        if key in sets:
            raise RecordsError(
                f"{rs.config} seed {rs.seed} was evaluated on {split} twice ({sets[key].path.name} and {path.name}); "
                "keep one: the protocol evaluates the test split once per checkpoint"
            )
        sets[key] = rs
    if not sets:
        raise RecordsError(f"{directory}: no records of the {split} split")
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
    sets: dict[tuple[str, int], RecordSet], baseline: str = BASELINE
) -> dict[str, list[int]]:
    seeds: dict[str, list[int]] = {}
    for c, s in sets:
        seeds.setdefault(c, []).append(s)
    seeds = {c: sorted(v) for c, v in seeds.items()}
    if baseline not in seeds:
        raise RecordsError(
            f"no records of the baseline {baseline!r}: every comparison is against it"
        )
    for c, v in seeds.items():
        missing = sorted(set(seeds[baseline]) - set(v))
        if missing:
            raise RecordsError(
                f"{c} lacks seeds {missing} that {baseline} has; evaluate them or drop them from {baseline}"
            )
    return seeds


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


def paired(sets, config: str, baseline: str, seeds: list[int], route_idx, n_routes) -> dict:
    """Route-level ΔFDE = FDE_base(route) - FDE_config(route), per seed, averaged over seeds."""
    deltas = [
        route_means(sets[(baseline, s)].fde, route_idx, n_routes)
        - route_means(sets[(config, s)].fde, route_idx, n_routes)
        for s in seeds
    ]
    d = np.mean(deltas, axis=0)
    d = d[np.isfinite(d)]
    lo, hi = bootstrap_ci(d)
    wins = int((d > 0).sum())
    return {
        "config": config,
        "baseline": baseline,
        "mean_delta": float(d.mean()),
        "median_delta": float(np.median(d)),
        "ci_low": lo,
        "ci_high": hi,
        "wins": wins,
        "routes": len(d),
        "win_rate": wins / len(d) if len(d) else None,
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


def analyze(directory: Path | str, split: str = "test") -> dict:
    """Every quantity of ``results.json`` from the records under ``directory``."""
    sets = load_records(directory, split)
    seeds = check_seeds(sets)
    order = [c for c in ALL if c in seeds] + sorted(c for c in seeds if c not in ALL)
    ref = next(iter(sets.values()))
    encoded = pc.dictionary_encode(ref.route_id)
    route_idx = encoded.indices.to_numpy(zero_copy_only=False).astype(np.int64)
    n_routes = len(encoded.dictionary)
    per_seed = {
        (c, s): {
            "ade": _nanmean(sets[(c, s)].ade),
            "fde": _nanmean(sets[(c, s)].fde),
            "fde_route": _nanmean(route_means(sets[(c, s)].fde, route_idx, n_routes)),
        }
        for c in order
        for s in seeds[c]
    }
    main = []
    for c in order:
        ss = seeds[c]
        ade = [per_seed[(c, s)]["ade"] for s in ss]
        fde = [per_seed[(c, s)]["fde"] for s in ss]
        red = None
        if c != BASELINE:
            red = float(
                np.mean(
                    [
                        _reduction(per_seed[(BASELINE, s)]["fde"], per_seed[(c, s)]["fde"])
                        for s in ss
                    ]
                )
            )
        main.append(
            {
                "config": c,
                "name": ALL.get(c, (c,))[0],
                "seeds": ss,
                "ade_mean": float(np.mean(ade)),
                "ade_std": _std(ade),
                "fde_mean": float(np.mean(fde)),
                "fde_std": _std(fde),
                "rel_fde_reduction": red,
                "fde_route_weighted_mean": float(
                    np.mean([per_seed[(c, s)]["fde_route"] for s in ss])
                ),
            }
        )
    route_paired = [
        paired(sets, c, BASELINE, seeds[BASELINE], route_idx, n_routes)
        for c in order
        if c != BASELINE
    ]
    vs_control = []
    if CONTROL in seeds:
        vs_control = [
            paired(sets, c, CONTROL, seeds[CONTROL], route_idx, n_routes)
            for c in order
            if c.startswith("ru_") and set(seeds[CONTROL]) <= set(seeds[c])
        ]
    masks = slice_masks(ref)
    slices = []
    for name in SLICES:
        m = masks[name]
        fde = {
            c: (
                float(np.mean([_nanmean(sets[(c, s)].fde[m]) for s in seeds[c]]))
                if m.any()
                else None
            )
            for c in order
        }
        slices.append(
            {
                "slice": name,
                "samples": int(m.sum()),
                "fde": fde,
                "reduction_vs_control": _reduction(fde.get(CONTROL), fde.get("ru_sidecar")),
                "reduction_vs_baseline": _reduction(fde.get(BASELINE), fde.get("ru_sidecar")),
            }
        )
    horizon = {
        c: [
            float(v)
            for v in np.mean([np.nanmean(sets[(c, s)].l2, axis=0) for s in seeds[c]], axis=0)
        ]
        for c in order
    }
    diagnostics = {}
    for c in order:
        cols = sets[(c, seeds[c][0])].columns
        if "sel_relevant" not in cols or np.all(np.isnan(cols["sel_relevant"].astype(float))):
            continue
        vals: dict[str, list[float]] = {
            k: []
            for k in ("recall@3", "recall@5", "precision@3", "precision@5", "dyn_ade", "dyn_fde")
        }
        for s in seeds[c]:
            col = {
                k: np.nan_to_num(v.astype(float))
                for k, v in sets[(c, s)].columns.items()
                if k in DIAG
            }

            def ratio(num, den, col=col):
                d = col[den].sum()
                return float(col[num].sum() / d) if d > 0 else float("nan")

            vals["recall@3"].append(ratio("sel_hits@3", "sel_relevant"))
            vals["recall@5"].append(ratio("sel_hits@5", "sel_relevant"))
            vals["precision@3"].append(ratio("sel_hits@3", "sel_top@3"))
            vals["precision@5"].append(ratio("sel_hits@5", "sel_top@5"))
            vals["dyn_ade"].append(ratio("dyn_ade_sum", "dyn_ade_n"))
            vals["dyn_fde"].append(ratio("dyn_fde_sum", "dyn_fde_n"))
        diagnostics[c] = {k: float(np.mean(v)) for k, v in vals.items()}
    g = sets[(BASELINE, seeds[BASELINE][0])].columns
    hit = float(g["n_sidecar_selected_relevant"].sum())
    generator = {
        "coverage@5": hit / float(g["n_relevant"].sum()) if g["n_relevant"].sum() else None,
        "precision@5": hit / float(g["n_sidecar_selected"].sum())
        if g["n_sidecar_selected"].sum()
        else None,
    }
    splits = {}
    try:
        base = sets[(BASELINE, seeds[BASELINE][0])]
        prov = json.loads(base.metadata.get("train_provenance", "{}") or "{}")
        for name, info in (prov.get("data", {}).get("splits") or {}).items():
            splits[name] = {"routes": info["routes"], "samples": info["samples"]}
    except json.JSONDecodeError:
        pass
    splits[split] = {"routes": int(n_routes), "samples": len(ref.sample_id)}
    return {
        "main": main,
        "route_paired": route_paired,
        "route_paired_vs_control": vs_control,
        "slices": slices,
        "horizon_l2": horizon,
        "actor_diagnostics": diagnostics,
        "generator": generator,
        "splits": splits,
        "meta": {
            "split": split,
            "baseline": BASELINE,
            "control": CONTROL,
            "bootstrap": {"resamples": BOOTSTRAP_RESAMPLES, "seed": BOOTSTRAP_SEED},
            "records": sorted(rs.path.name for rs in sets.values()),
            "provenance": {
                f"{c}_seed{s}": json.loads(rs.metadata.get("train_provenance", "{}") or "{}")
                for (c, s), rs in sets.items()
            },
            "run_configs": {
                f"{c}_seed{s}": rs.metadata.get("run_config") for (c, s), rs in sets.items()
            },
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
