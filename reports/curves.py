"""Each run's validation curve as a results folder publishes it, from the run's
``metrics.csv``: ``curves/<config>_seed<s>.csv`` holds the steps that ran a full validation
with their validation FDE and ADE, the training clock and, for slot rows, the actor
interface's health, so a reader sees where each run stopped improving and how its slots
fared while it trained (the records hold only the best checkpoint's test figures)."""

from __future__ import annotations

import csv
from pathlib import Path

from datamodules.files import atomic_write_text
from lit_modules.ladder import DONE

CURVES = "curves"
COLUMNS = ("step", "val/fde", "val/ade", "time/train_s")
HEALTH_PREFIX = "val_actor/"


def validation_curve(metrics: Path) -> list[dict[str, float]]:
    """The validations of a run's ``metrics.csv``, one row each, by step trained (the
    logger's step + 1, as the checkpoints name it); the interface columns where logged."""
    with Path(metrics).open(newline="") as f:
        reader = csv.DictReader(f)
        health = [k for k in reader.fieldnames or () if k.startswith(HEALTH_PREFIX)]
        rows = {}
        for r in reader:
            if not r.get("val/fde"):
                continue
            row = {k: float(r[k]) for k in (*COLUMNS[1:], *health) if r.get(k)}
            rows[int(r["step"]) + 1] = {"step": float(int(r["step"]) + 1), **row}
    return [rows[s] for s in sorted(rows)]  # a step logged twice keeps its last validation


def curve_name(config_id: str, seed: int) -> str:
    return f"{config_id}_seed{seed}.csv"


def write_curve(rows: list[dict[str, float]], path: Path) -> None:
    keys = [*COLUMNS, *sorted({k for r in rows for k in r} - set(COLUMNS))]
    lines = [",".join(keys)]
    for r in rows:
        lines.append(",".join(_cell(k, r.get(k)) for k in keys))
    atomic_write_text(path, "\n".join(lines) + "\n")


def _cell(key: str, value: float | None) -> str:
    if value is None:
        return ""
    return str(int(value)) if key == "step" else f"{value:.4f}"


def ladder_curves(ladder: Path) -> dict[tuple[str, int], list[dict[str, float]]]:
    """``{(config, seed): rows}`` of every finished run of a ladder folder that validated."""
    out = {}
    for done in sorted(Path(ladder).glob(f"runs/*/seed*/{DONE}")):
        metrics = done.parent / "metrics.csv"
        rows = validation_curve(metrics) if metrics.exists() else []
        if rows:
            out[(done.parent.parent.name, int(done.parent.name.removeprefix("seed")))] = rows
    return out


def copy_curves(ladder: Path, dst: Path) -> int:
    """The validation curve of every finished run of ``ladder`` into ``dst``; how many.
    A ladder resumed from a results folder keeps the curves of the runs it did not train
    in its copy of ``curves/``: those come too."""
    curves = {**read_curves(ladder / CURVES), **ladder_curves(ladder)}
    for (config, seed), rows in curves.items():
        dst.mkdir(parents=True, exist_ok=True)
        write_curve(rows, dst / curve_name(config, seed))
    return len(curves)


def read_curves(folder: Path) -> dict[tuple[str, int], list[dict[str, float]]]:
    """``{(config, seed): rows}`` of a results folder's ``curves/``."""
    out = {}
    for path in sorted(Path(folder).glob("*_seed*.csv")):
        config, seed = path.stem.rsplit("_seed", 1)
        with path.open(newline="") as f:
            out[(config, int(seed))] = [
                {k: float(v) for k, v in r.items() if v} for r in csv.DictReader(f)
            ]
    return out


def load_curves(folder: Path) -> dict[tuple[str, int], list[dict[str, float]]]:
    """The curves of a results folder (its ``curves/``) or of a ladder folder (its runs)."""
    folder = Path(folder)
    return read_curves(folder / CURVES) if (folder / CURVES).is_dir() else ladder_curves(folder)
