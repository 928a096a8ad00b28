"""Why models stall, from the open-loop records: how far each row's predicted path goes in
its 3 s against the logged one, and the inertia of behaviour cloning — how often a row
predicts staying put while the stopped ego's logged future moves on (and the reverse)."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq

MOVES_M = 2.0  # a logged or predicted 3 s path at least this long moves on
STAYS_M = 0.5  # ... and one shorter than this stays put


def path_lengths(flat: list[list[float]]) -> np.ndarray:
    """Length (m) of each waypoint path ``x1, y1, …, x6, y6`` from the ego's position."""
    pts = np.asarray(flat, dtype=np.float64).reshape(len(flat), -1, 2)
    steps = np.diff(np.concatenate([np.zeros((len(pts), 1, 2)), pts], axis=1), axis=1)
    return np.linalg.norm(steps, axis=-1).sum(axis=1)


def seed_progress(path) -> dict:
    """One records file's progress figures (shares ``None`` when no sample qualifies)."""
    t = pq.read_table(path, columns=["pred", "target", "tag_stopped"])
    pred = path_lengths(t.column("pred").to_pylist())
    logged = path_lengths(t.column("target").to_pylist())
    stopped = np.array([bool(v) for v in t.column("tag_stopped").to_pylist()], dtype=bool)
    moves_on = stopped & (logged >= MOVES_M)
    stays = stopped & (logged < STAYS_M)
    return {
        "predicted_m": float(pred.mean()),
        "logged_m": float(logged.mean()),
        "inertia": float((pred[moves_on] < STAYS_M).mean()) if moves_on.any() else None,
        "inertia_samples": int(moves_on.sum()),
        "false_start": float((pred[stays] >= MOVES_M).mean()) if stays.any() else None,
        "false_start_samples": int(stays.sum()),
    }


def progress_table(sets: dict, order: list[str], seeds: dict[str, list[int]]) -> list[dict]:
    """Per row, means over its seeds: predicted and logged 3 s path length, their gap, the
    inertia share (stopped, the log moves on at least ``MOVES_M``, the prediction stays
    under ``STAYS_M``) and the false-start share (stopped, the log stays, the prediction
    moves on)."""
    out = []
    for config in order:
        per = [seed_progress(sets[(config, s)].path) for s in seeds[config]]

        def mean(key: str, per: list[dict] = per) -> float | None:
            values = [p[key] for p in per if p[key] is not None]
            return float(np.mean(values)) if values else None

        out.append(
            {
                "config": config,
                "predicted_m": mean("predicted_m"),
                "logged_m": mean("logged_m"),
                "gap_m": mean("predicted_m") - mean("logged_m"),
                "inertia": mean("inertia"),
                "inertia_samples": per[0]["inertia_samples"],
                "false_start": mean("false_start"),
                "false_start_samples": per[0]["false_start_samples"],
            }
        )
    return out
