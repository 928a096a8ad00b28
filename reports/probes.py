"""The linear probes of a results folder (``probe.json``, written by ``python -m
lit_modules.probe``) per row: each probe's validation score, mean ± std over the probed
seeds, so the rows with and without sidecar supervision can be read side by side."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lit_modules.presets import ALL

PROBES = "probe.json"
# What each probe of lit_modules.probe predicts, for the tables' heads.
PROBE_NAMES = {
    "actors_20m": "road users within 20 m (R²)",
    "nearest_x": "nearest one's x (R²)",
    "nearest_y": "nearest one's y (R²)",
    "lead_present": "lead within 30 m (AUROC)",
    "vru_20m": "pedestrian or cyclist within 20 m (AUROC)",
}


def probe_table(entries: list[dict]) -> list[dict]:
    """One row per probed config (in the ladder's order): every probe's metric, mean and
    standard deviation over the config's probed checkpoints (``None`` for one)."""
    by_config: dict[str, list[dict]] = {}
    for e in entries:
        by_config.setdefault(e["config"], []).append(e)
    order = [c for c in ALL if c in by_config] + sorted(c for c in by_config if c not in ALL)
    table = []
    for config in order:
        runs = by_config[config]
        probes = {}
        for name, first in runs[0]["probes"].items():
            values = [r["probes"][name]["value"] for r in runs if name in r["probes"]]
            probes[name] = {
                "metric": first["metric"],
                "mean": float(np.mean(values)),
                "std": float(np.std(values, ddof=1)) if len(values) > 1 else None,
            }
        seeds = sorted(r["seed"] for r in runs if r.get("seed") is not None)
        table.append({"config": config, "checkpoints": len(runs), "seeds": seeds, "probes": probes})
    return table


def load_probes(folder: Path) -> list[dict]:
    """The probe table of a ladder or results folder (empty without ``probe.json``)."""
    path = Path(folder) / PROBES
    return probe_table(json.loads(path.read_text())) if path.exists() else []
