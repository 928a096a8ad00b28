"""Teacher targets: the simulator-state teacher's exported waypoints, each sample's own
(``valid``) or another sample's under a fixed permutation (``shuffled``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datamodules.constants import T
from datamodules.errors import DataError

TEACHER_MODES = ("none", "valid", "shuffled")


def read_teacher(path: Path) -> dict[str, np.ndarray]:
    """Teacher waypoints keyed by ``sample_id`` from an export (Parquet: sample_id, waypoints)."""
    import pyarrow.parquet as pq

    if not Path(path).exists():
        raise DataError(
            "teacher export not found",
            "train the sim_state teacher and run python -m lit_modules.export_teacher, "
            "then pass its file as data.config.teacher.file",
            path,
        )
    table = pq.read_table(path, columns=["sample_id", "waypoints"])
    ids = table.column("sample_id").to_pylist()
    wps = table.column("waypoints").to_pylist()
    return {
        sid: np.asarray(w, dtype=np.float32).reshape(T, 2) for sid, w in zip(ids, wps, strict=True)
    }


def teacher_targets(
    ids: list[str], teacher: dict[str, np.ndarray], mode: str, seed: int, source: Path | None
) -> dict[str, np.ndarray]:
    """Each training sample's teacher targets under ``mode`` (``valid`` or ``shuffled``)."""
    missing = [s for s in ids if s not in teacher]
    if missing:
        raise DataError(
            f"the teacher export lacks {len(missing)} of {len(ids)} training samples (e.g. {missing[0]})",
            "re-export the teacher for this dataset and split: python -m lit_modules.export_teacher",
            source,
        )
    if mode == "valid":
        return {s: teacher[s] for s in ids}
    # Walk a seeded random order and give each sample the next one's targets: a fixed
    # pairing in which no sample keeps its own (for more than one sample).
    order = np.random.default_rng(seed).permutation(len(ids))
    perm = np.empty(len(ids), dtype=np.int64)
    perm[order] = np.roll(order, -1)
    return {s: teacher[ids[j]] for s, j in zip(ids, perm, strict=True)}
