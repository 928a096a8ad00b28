"""The per-sample evaluation record: its columns, declared once for the writer
(:mod:`lit_modules.evaluate`) and the readers (:mod:`reports.analysis`, the report)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from datamodules.constants import TAGS, T

# Matched-only selector counts (the earlier framing) and the actor-future errors.
SELECTOR_COUNTS = ("sel_relevant", "sel_hits@3", "sel_top@3", "sel_hits@5", "sel_top@5")
OWN_HITS = ("own_hits@3", "own_hits@5")
DYN_COLUMNS = ("dyn_ade_sum", "dyn_ade_n", "dyn_fde_sum", "dyn_fde_n")
DYN_CV_COLUMNS = ("dyn_cv_ade_sum", "dyn_cv_fde_sum")
SLOT_LISTS = ("slot_centre_err", "slot_actor_dist", "slot_objectness", "slot_matched")
SLOT_SPREADS = ("slot_spread", "actor_spread")
TAG_COLUMNS = tuple(f"tag_{t}" for t in TAGS)
# Columns only student-interface models fill (null for the others).
STUDENT_COLUMNS = (
    *SELECTOR_COUNTS,
    *OWN_HITS,
    *DYN_COLUMNS,
    *DYN_CV_COLUMNS,
    *SLOT_LISTS,
    *SLOT_SPREADS,
)
# The records folder's append-only ledger: one JSON line per records file written. Each
# records file carries its own line in its metadata, so the two always end up together.
EVALUATION_LOG = "evaluations.jsonl"
EVALUATION_KEY = "evaluation"


def append_missing_ledger_lines(folder: Path) -> int:
    """Append to ``folder``'s ledger the line of every records file that is not in it yet
    (a process killed between the records' rename and its append); how many."""
    ledger = Path(folder) / EVALUATION_LOG
    seen = set()
    if ledger.exists():
        for line in ledger.read_text().splitlines():
            if line.strip():
                entry = json.loads(line)
                seen.add((entry["records"], entry["time"]))
    missing = []
    for path in record_files(folder):
        raw = (pq.read_schema(path).metadata or {}).get(EVALUATION_KEY.encode())
        if raw is None:  # written before records carried their ledger line
            continue
        entry = json.loads(raw)
        if (entry["records"], entry["time"]) not in seen:
            missing.append(entry)
    if missing:
        with open(ledger, "a") as log:
            log.writelines(json.dumps(e) + "\n" for e in missing)
            log.flush()
            os.fsync(log.fileno())
    return len(missing)


SCORES_SUFFIX = ".pdm.parquet"  # per-sample PDM scores written beside a records file


def record_files(folder: Path) -> list[Path]:
    """The records files of a folder (the scores written beside them left out)."""
    return [p for p in sorted(Path(folder).glob("*.parquet")) if not p.name.endswith(SCORES_SUFFIX)]


def records_name(config_id: str, seed: int, split: str) -> str:
    return f"{config_id}_seed{seed}_{split}.parquet"


def record_schema() -> pa.Schema:
    ints = set(SELECTOR_COUNTS) | set(OWN_HITS) | {"dyn_ade_n", "dyn_fde_n"}
    fields = [
        ("sample_id", pa.string()),
        ("route_id", pa.string()),
        ("town", pa.string()),
        ("weather", pa.int32()),
        ("frame", pa.int32()),
        ("config", pa.string()),
        ("seed", pa.int32()),
        ("split", pa.string()),
        ("ade", pa.float32()),
        ("fde", pa.float32()),
        *[(f"l2_h{h + 1}", pa.float32()) for h in range(T)],
        ("n_valid_actors", pa.int32()),
        ("n_actors_20m", pa.int32()),
        ("vru_present", pa.bool_()),
        ("high_relevance_present", pa.bool_()),
        ("n_relevant", pa.int32()),
        ("n_sidecar_selected", pa.int32()),
        ("n_sidecar_selected_relevant", pa.int32()),
        *[(name, pa.bool_()) for name in TAG_COLUMNS],
        ("pred", pa.list_(pa.float32(), 2 * T)),
        ("target", pa.list_(pa.float32(), 2 * T)),
        *[
            (name, pa.int32() if name in ints else pa.float32())
            for name in (*SELECTOR_COUNTS, *OWN_HITS, *DYN_COLUMNS, *DYN_CV_COLUMNS)
        ],
        ("slot_centre_err", pa.list_(pa.float32())),
        ("slot_actor_dist", pa.list_(pa.float32())),
        ("slot_objectness", pa.list_(pa.float32())),
        ("slot_matched", pa.list_(pa.bool_())),
        *[(name, pa.float32()) for name in SLOT_SPREADS],
    ]
    return pa.schema(fields)
