"""The PDM-style score per row, from the ``<records>.pdm.parquet`` files that
``python -m lit_modules.drive.pdm`` writes beside the records: PDMS and EPDMS (mean over
samples, then mean ± std over seeds), each metric's pass rate, and the logged expert's own
PDMS on the same samples (the ceiling the simulator's driver reaches under nuPlan's bounds).
"""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq

from datamodules.errors import UserError
from lit_modules.drive.pdm import METRICS, pdm_path

SCORES = ("pdms", "epdms", "expert_pdms", *METRICS)


def aligned_scores(path, sample_id: list[str]) -> dict[str, np.ndarray] | None:
    """The PDM scores of the records at ``path`` in its sample order (``None`` when not
    scored); scores of other samples than the records' are refused as stale."""
    scored = pdm_path(path)
    if not scored.exists():
        return None
    t = pq.read_table(scored, columns=["sample_id", *SCORES])
    index = {s: i for i, s in enumerate(t.column("sample_id").to_pylist())}
    if set(index) != set(sample_id):
        raise UserError(
            f"{scored}: scores {len(index)} samples, the records hold {len(sample_id)}",
            f"score them again: python -m lit_modules.drive.pdm {path} --force --data ROOT",
        )
    order = np.array([index[s] for s in sample_id])
    return {k: t.column(k).to_numpy()[order] for k in SCORES}


def pdm_table(scores: dict[tuple[str, int], dict], order: list[str], seeds: dict) -> list[dict]:
    """One row per config whose every seed is scored."""
    table = []
    for config in order:
        per = [scores.get((config, s)) for s in seeds[config]]
        if not per or any(p is None for p in per):
            continue
        means = {k: [float(np.mean(p[k])) for p in per] for k in SCORES}
        std = {
            k: float(np.std(v, ddof=1)) if len(v) > 1 else None
            for k, v in means.items()
            if k in ("pdms", "epdms")
        }
        table.append(
            {
                "config": config,
                "seeds": len(per),
                "samples": len(per[0]["pdms"]),
                **{k: float(np.mean(v)) for k, v in means.items()},
                "pdms_std": std["pdms"],
                "epdms_std": std["epdms"],
            }
        )
    return table
