"""``python -m lit_modules.drive --ckpt PATH [--ckpt PATH ...] --data ROOT --split test --out DIR
[--reference expert_waypoints const_vel] [--suite routes scenarios] [--routes N]
[--max-seconds S] [--workers W] [--record-video]``: closed-loop driving of the split's
routes (the route-disjoint split the checkpoint's run used) by every checkpoint and
reference, over the whole routes and over the short scenario suite cut from them
(``scenarios.py``).

Each (driver, route or scenario) result is written atomically to
``DIR/<suite folder>/<driver>/<name>.json`` as soon as it is driven, so an interrupted run
resumes where it stopped; at the end ``DIR/<suite folder>/<driver>.parquet`` holds one row
per route or scenario (driving score, route completion, penalty, ending, success, the
metres outside the lanes, every infraction with its time and place, the driven and the
logged path; for scenarios the ability, onset and takeover) with the driver's config and provenance in its metadata. ``--record-video`` also
writes each model drive's front view as an animated WebP beside its JSON row.

Every drive runs in a worker process, even with ``--workers 1``: a drive whose process dies
(a simulator crash) is run once more alone, then named as failed; the others go on, a
driver's suite records are written only once all its drives are on disk, and the command
ends with an error that lists the failed drives (a rerun retries just those).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from datamodules.constants import HISTORY_STRIDE
from datamodules.errors import DataError, command
from datamodules.files import atomic_write
from datamodules.parallel import Engine, map_jobs
from lit_modules.checkpoint import run_datamodule
from lit_modules.config import ConfigError
from lit_modules.drive import SUITES
from lit_modules.drive.episode import DriveLimits
from lit_modules.drive.jobs import REFERENCES, VIDEO_EVERY, DriveJob, drive_job
from lit_modules.drive.scenarios import find_scenarios
from lit_modules.drive.scripted import KINDS, ScriptedScenario, plan_scripted
from lit_modules.provenance import provenance


def driver_name(model) -> tuple[str, dict]:
    """``<config>_seed<s>`` of a loaded checkpoint, with its configs and provenance."""
    meta = {
        "model_config": json.dumps(model.cfg.to_dict()),
        "run_config": json.dumps(model.run_config),
        "train_provenance": json.dumps(model.entry.get("provenance", {})),
        "checkpoint": str(model.checkpoint),
    }
    return f"{model.name}_seed{model.seed}", meta


def split_route_paths(run_config: dict | None, data: Path, split: str) -> list[Path]:
    """The routes of the split a checkpoint's run evaluated (the paper's default split for
    references driven alone)."""
    if run_config is not None:
        dm = run_datamodule(run_config, {"root": str(data)})
    else:
        from datamodules.config import DataConfig
        from datamodules.datamodule import LMDriveDataModule

        dm = LMDriveDataModule(DataConfig(root=str(data), images=False))
    dm.prepare_data()
    dm.setup("test")
    if split not in dm.datasets:
        raise ConfigError(f"the dataset has no {split} split", "use --split val or test")
    return [r.path for r in dm.datasets[split].routes]


def write_records(folder: Path, name: str, meta: dict, rows: list[dict]) -> Path:
    rows = sorted(rows, key=lambda r: r.get("scenario", r["route"]))
    paths = ("path", "expert_path")
    table = pa.table(
        {
            **{
                k: [r.get(k) for r in rows]
                for k in rows[0]
                if k not in ("infractions", *paths, "video")
            },
            "infractions": [json.dumps(r["infractions"]) for r in rows],
            **{k: [r.get(k) for r in rows] for k in paths},
            "video": [r.get("video") for r in rows],
        }
    )
    meta = {**meta, "driver": name, "drive_provenance": json.dumps(provenance())}
    table = table.replace_schema_metadata({k: str(v) for k, v in meta.items()})
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{name}.parquet"
    atomic_write(target, lambda tmp: pq.write_table(table, tmp))
    return target


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lit_modules.drive", description=__doc__)
    p.add_argument("--ckpt", action="append", default=[], help="a deployable checkpoint")
    p.add_argument("--reference", nargs="*", default=["expert", "expert_waypoints", "const_vel"])
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--split", default="test", choices=("val", "test"))
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--routes", type=int, help="drive only the first N routes of the split")
    p.add_argument("--max-seconds", type=float, help="time limit per route")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument(
        "--suite", nargs="+", choices=tuple(SUITES), default=list(SUITES), help="what to drive"
    )
    p.add_argument(
        "--record-video", action="store_true", help="an animated WebP of each model drive"
    )
    p.add_argument(
        "--scripted-kinds",
        nargs="+",
        choices=tuple(KINDS),
        default=list(KINDS),
        help="the scripted scenario types to drive",
    )
    p.add_argument(
        "--scripted-per-route",
        type=int,
        default=3,
        help="scripted scenarios of each type per route at most",
    )
    p.add_argument(
        "--scripted-max", type=int, default=30, help="scripted scenarios of each type at most"
    )
    p.add_argument("--scripted-seed", type=int, default=0, help="draws triggers and timings")
    args = p.parse_args(argv)
    unknown = [r for r in args.reference if r not in REFERENCES]
    if unknown:
        raise ConfigError(f"unknown references {unknown}", f"choose among {', '.join(REFERENCES)}")
    drivers = list(args.ckpt) + list(args.reference)
    if not drivers:
        raise ConfigError("nothing to drive", "pass --ckpt and/or --reference")
    from lit_modules.deployment import DeployedModel

    models = [DeployedModel(c) for c in args.ckpt]  # read once here; each worker loads its own
    described = {c: driver_name(m) for c, m in zip(args.ckpt, models, strict=True)}
    described |= {r: (r, {}) for r in args.reference}
    routes = split_route_paths(models[0].run_config if models else None, args.data, args.split)
    routes = routes[: args.routes] if args.routes else routes
    history = max([m.history for m in models], default=1)
    warm = HISTORY_STRIDE * (history - 1)
    limits = DriveLimits(args.max_seconds, warm, video_every=VIDEO_EVERY * args.record_video)
    units = {"routes": [(r, r.name, None) for r in routes]}
    if "scenarios" in args.suite:
        found = [s for r in routes for s in find_scenarios(r, warm)]
        units["scenarios"] = [(s.route, s.name, s) for s in found]
    if "scripted" in args.suite:
        planned = scripted_suite(routes, args, warm)
        units["scripted"] = [(s.route, s.name, s) for s in planned]
    failed = []
    for suite in args.suite:
        if suite in units:
            failed += drive_suite(suite, units[suite], drivers, described, limits, args)
    if failed:
        raise DataError(
            f"{len(failed)} drives failed and have no record: {', '.join(failed)}",
            "the drives that finished are kept; rerun the same command to retry the rest",
        )
    return 0


def scripted_suite(routes: list[Path], args, warm: int) -> list[ScriptedScenario]:
    """The scripted scenarios of the split's routes, per type."""
    from lit_modules.drive.routes import simulator_meta, town_network

    planned = []
    for route in routes:
        meta = simulator_meta(route, "carry scripted scenarios")
        net = town_network(route).net
        planned += plan_scripted(
            route,
            net,
            meta.get("ego_route_edges", []),
            args.scripted_kinds,
            args.scripted_per_route,
            args.scripted_seed,
            warm,
        )
    # At most --scripted-max of a type: every route's first instance, then the seconds, ...
    planned.sort(key=lambda s: (s.kind, s.index, s.route.name))
    kept = {
        k: [s for s in planned if s.kind == k][: args.scripted_max] for k in args.scripted_kinds
    }
    planned = [s for k in args.scripted_kinds for s in kept[k]]
    counts = {k: len(kept[k]) for k in args.scripted_kinds}
    print("scripted scenarios: " + ", ".join(f"{k} {n}" for k, n in counts.items()))
    return planned


def drive_suite(suite: str, units: list, drivers: list, described: dict, limits, args) -> list[str]:
    """Drive every (driver, route or scenario) not yet on disk, each in a worker process
    (a simulator crash loses that drive only), then write the records of each driver whose
    every drive is on disk. Returns the drives that failed, as ``driver/unit``."""
    folder = args.out / SUITES[suite]
    jobs = []
    for driver in drivers:
        name = described[driver][0]
        own = limits if driver not in REFERENCES else replace(limits, video_every=0)
        if driver == "expert":  # the recording itself, scored by the same monitor
            own = replace(own, sumo_drives=True)
        for route, unit, scenario in units:
            target = folder / name / f"{unit}.json"
            if not target.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                job_limits = own
                if scenario is not None:
                    start = scenario.handover - limits.warm_frames
                    job_limits = replace(own, start_frame=start, length_m=scenario.length_m)
                jobs.append(DriveJob(route, driver, job_limits, target, scenario))
    print(f"{suite}: {len(drivers)} drivers x {len(units)}; {len(jobs)} to drive")
    failed = []
    for row in map_jobs(drive_job, jobs, Engine(args.workers, isolate=True)):
        if row.get("status") == "failed":
            job = row["job"]
            failed.append(f"{job.out.parent.name}/{job.out.stem}")
            print(f"{failed[-1]}: failed, {row['error']}")
            continue
        print(
            f"{row.get('scenario', row['route'])}: {row['ending']}, score {row['driving_score']:.1f}"
        )
    for driver in drivers:
        name, meta = described[driver]
        paths = [folder / name / f"{unit}.json" for _, unit, _ in units]
        rows = [json.loads(path.read_text()) for path in paths if path.exists()]
        if len(rows) < len(paths):
            print(f"{name} ({suite}): {len(paths) - len(rows)} drives missing; no records written")
        elif rows:
            records = write_records(folder, name, meta, rows)
            mean = sum(r["driving_score"] for r in rows) / len(rows)
            done = sum(r["ending"] == "completed" for r in rows)
            line = f"{name} ({suite}): driving score {mean:.1f} over {len(rows)}, {done} completed"
            if suite == "scenarios":
                line += f", success {sum(r['success'] for r in rows)}/{len(rows)}"
            print(f"{line}; {records}")
    return failed


if __name__ == "__main__":
    sys.exit(main())
