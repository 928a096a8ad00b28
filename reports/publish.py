"""``python -m reports publish --ladder DIR --out results/<name>``: a ladder's results as the
repository publishes them: the per-sample and closed-loop records, ``results.json``
recomputed from the copied records, and the built report.

Published numbers must come from one clean worktree at one commit: every records file's
training and evaluation provenance must name the same git revision, none with uncommitted
changes, or nothing is written. Closed-loop records may come from a later commit (driving
is added to a finished ladder), but again from one clean commit for all of them. Records
are copied losslessly (the same rows and metadata, re-encoded with zstd to keep the
repository small). With ``--checkpoints CONFIG…`` the best checkpoints of those configs
come too, weights only, with their sha256 and a few test samples' inputs
(:mod:`reports.checkpoints`). The output folder is replaced atomically; the hand-written
files already there (``README.md``, ``recipe.md``, ``probe.json`` and the recipe search's
``search/`` curves) are kept.

The published folder keeps the ladder's own layout for what the ladder needs to resume —
``records/``, the runs' ``DONE.json`` markers, the teacher export and the per-drive results
of a closed-loop suite not yet finished (beside them each
finished run's validation curve, ``curves/``: :mod:`reports.curves`) — so a ladder
interrupted on one machine continues on another from a copy of it: finished runs are
skipped and no test split is evaluated twice.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq

from datamodules.errors import UserError
from datamodules.files import atomic_directory
from lit_modules.drive import SUITES
from lit_modules.ladder import DONE
from lit_modules.presets import TEACHER_FILE
from lit_modules.records import EVALUATION_LOG, append_missing_ledger_lines
from reports.analysis import analyze, write_results
from reports.curves import CURVES, copy_curves
from reports.probes import PROBES

# What publishing keeps of the output folder: the hand-written files and the recipe search.
KEPT = ("README.md", "recipe.md", PROBES, "search")
PROVENANCE_KEYS = ("train_provenance", "eval_provenance", "drive_provenance")
# The closed loop is one commit of its own: its records also carry the provenance of the
# checkpoints they drove, which was checked with the ladder's records.
DRIVE_KEYS = ("drive_provenance",)


def revisions(folder: Path, keys: tuple[str, ...] = PROVENANCE_KEYS) -> dict[str, set[str]]:
    """``{git revision: {records files}}`` over the ``keys`` provenance entries of the
    Parquet files in ``folder``."""
    out: dict[str, set[str]] = {}
    for path in sorted(folder.glob("*.parquet")):
        meta = pq.read_schema(path).metadata or {}
        for key in keys:
            entry = json.loads(meta.get(key.encode()) or b"{}")
            if entry:  # a parameter-free reference has no training provenance: "{}"
                rev = entry.get("git_revision", "unknown")
                out.setdefault(rev, set()).add(path.name)
    return out


def check_one_clean_revision(
    folders: list[Path],
    keys: tuple[str, ...] = PROVENANCE_KEYS,
    fix: str = "run the whole ladder from a clean worktree at one commit (git worktree add)",
) -> str:
    """The one clean revision every record names under ``keys``; an error naming the
    others otherwise."""
    found: dict[str, set[str]] = {}
    for folder in folders:
        for rev, files in revisions(folder, keys).items():
            found.setdefault(rev, set()).update(f"{folder.name}/{f}" for f in files)
    bad = {r: f for r, f in found.items() if r.endswith("+dirty") or r == "unknown"}
    if bad or len(found) != 1:
        detail = "; ".join(f"{r}: {', '.join(sorted(f)[:3])}" for r, f in sorted(found.items()))
        raise UserError(f"the records do not come from one clean commit ({detail})", fix)
    return next(iter(found))


def copy_records(src: Path, dst: Path) -> int:
    """Every Parquet file of ``src`` into ``dst``, rows and metadata unchanged."""
    dst.mkdir(parents=True, exist_ok=True)
    n = 0
    for path in sorted(src.glob("*.parquet")):
        table = pq.read_table(path)
        pq.write_table(table, dst / path.name, compression="zstd", compression_level=9)
        n += 1
    if (src / EVALUATION_LOG).exists():
        shutil.copy2(src / EVALUATION_LOG, dst / EVALUATION_LOG)
    append_missing_ledger_lines(dst)  # the lines of records whose writer was killed
    return n


def unfinished_drives(ladder: Path) -> list[Path]:
    """The per-drive results (``<suite folder>/<driver>/<unit>.json``) of every driver whose
    suite has no records file yet: a drive cut off mid-suite goes on from them. A finished
    suite's records hold the same rows, so its per-drive files stay behind."""
    return sorted(
        path
        for folder in SUITES.values()
        for driver in sorted((ladder / folder).glob("*"))
        if driver.is_dir() and not (ladder / folder / f"{driver.name}.parquet").exists()
        for path in driver.glob("*.json")
    )


def copy_ladder_state(ladder: Path, dst: Path) -> int:
    """The runs' ``DONE.json`` markers, the teacher export and the unfinished drives'
    results, at their ladder paths: what a ladder resumed from a copy of ``dst`` needs to
    skip finished work."""
    markers = sorted((ladder / "runs").glob(f"*/seed*/{DONE}"))
    for path in [*markers, *unfinished_drives(ladder)]:
        target = dst / path.relative_to(ladder)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, target)
    if (ladder / TEACHER_FILE).exists():
        shutil.copy2(ladder / TEACHER_FILE, dst / TEACHER_FILE)
    return len(markers)


def publish(
    ladder: Path,
    out: Path,
    split: str = "test",
    gallery: int = 2,
    seeds: list[int] | None = None,
    checkpoints: list[str] | None = None,
    samples: int = 4,
    row_seeds: dict[str, list[int]] | None = None,
    checkpoint_seeds: list[int] | None = None,
) -> dict:
    """Copy, re-analyse and build (over ``seeds`` only, when given, and the named rows'
    ``row_seeds``: every record is copied, the results and report cover those seeds), with
    the weights-only best checkpoints of every finished seed of ``checkpoints`` (configs; of
    ``checkpoint_seeds`` only, when given; :mod:`reports.checkpoints`: a ladder resumed from
    the folder on another machine drives and probes them); the summary of what was
    published."""
    from reports.build import build_report
    from reports.checkpoints import CHECKPOINTS, publish_checkpoints

    ladder, out = Path(ladder), Path(out)
    records = ladder / "records"
    if not any(records.glob("*.parquet")):
        raise UserError(f"{records} holds no records", "run the ladder first")
    drives = [ladder / f for f in SUITES.values() if any((ladder / f).glob("*.parquet"))]
    revision = check_one_clean_revision([records])
    drive_revision = None
    if drives:
        again = "drive every checkpoint and reference from a clean worktree at one commit"
        drive_revision = check_one_clean_revision(drives, DRIVE_KEYS, again)
    with atomic_directory(out) as tmp:
        for name in KEPT:  # first: the analysis reads the probes
            if (out / name).is_dir():
                shutil.copytree(out / name, tmp / name)
            elif (out / name).exists():
                shutil.copy2(out / name, tmp / name)
        if (ladder / PROBES).exists():  # probes made in the ladder folder are newer
            shutil.copy2(ladder / PROBES, tmp / PROBES)
        n = copy_records(records, tmp / "records")
        copy_ladder_state(ladder, tmp)
        copy_curves(ladder, tmp / CURVES)
        for folder in drives:
            copy_records(folder, tmp / folder.name)
        results = analyze(tmp / "records", split, seeds, row_seeds)
        write_results(results, tmp / "results.json")
        build_report(
            tmp / "results.json",
            tmp / "records",
            tmp / "report",
            gallery,
            out.name,
            source=out / "results.json",
        )
        published = (
            publish_checkpoints(
                ladder, tmp / CHECKPOINTS, checkpoints, split, samples, checkpoint_seeds
            )
            if checkpoints
            else []
        )
    return {
        "checkpoints": published,
        "revision": revision,
        "drive_revision": drive_revision,
        "records": n,
        "configs": len(results["main"]),
        "out": str(out),
    }
