"""``python -m lit_modules.drive --ckpt PATH [--ckpt PATH ...] --data ROOT --split test --out DIR
[--reference expert_waypoints const_vel] [--routes N] [--max-seconds S] [--workers W]``:
closed-loop driving of the split's routes (the route-disjoint split the checkpoint's run
used) by every checkpoint and reference.

Each (driver, route) result is written atomically to ``DIR/closed_loop/<driver>/<route>.json``
as soon as it is driven, so an interrupted run resumes where it stopped; at the end
``DIR/closed_loop/<driver>.parquet`` holds one row per route (driving score, route
completion, penalty, ending, every infraction with its time and place, the driven path)
with the driver's config and provenance in its metadata.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from datamodules.constants import HISTORY_STRIDE
from datamodules.errors import command
from datamodules.files import atomic_write, atomic_write_text
from datamodules.parallel import Engine, map_jobs
from lit_modules.checkpoint import run_datamodule
from lit_modules.config import ConfigError
from lit_modules.drive import RESULTS
from lit_modules.drive.episode import DriveLimits
from lit_modules.provenance import provenance

REFERENCES = ("expert_waypoints", "const_vel", "stop")


@dataclass(frozen=True)
class DriveJob:
    route: Path
    driver: str  # a checkpoint path or a reference name
    limits: DriveLimits
    out: Path  # where this (driver, route) result goes


def _policy(driver: str, setting, expert):
    from lit_modules.drive.policies import (
        ConstantVelocityPolicy,
        LoggedExpertPolicy,
        ModelPolicy,
        StopPolicy,
    )

    if driver == "expert_waypoints":
        return LoggedExpertPolicy(expert)
    if driver == "const_vel":
        return ConstantVelocityPolicy()
    if driver == "stop":
        return StopPolicy()
    return ModelPolicy(Path(driver), setting.resolution)


def drive_job(job: DriveJob) -> dict:
    """Drive one route with one driver (in a worker process or here)."""
    from lit_modules.drive.routes import drive, expert_episode, route_setting

    model = job.driver not in REFERENCES
    setting = route_setting(job.route, render=model)
    expert = expert_episode(setting)
    result = drive(setting, expert, _policy(job.driver, setting, expert), job.limits)
    row = {
        "route": result.route,
        "town": setting.meta["town"],
        "weather": setting.meta["weather_id"],
        "ending": result.ending,
        "driving_score": result.score,
        "route_completion": result.completion,
        "penalty": result.penalty,
        "duration_s": result.duration_s,
        "distance_m": result.distance_m,
        "off_road_m": result.off_road_m,
        "steps": result.steps,
        "infractions": [i.to_dict() for i in result.infractions],
        "path": result.path.round(2).tolist(),
    }
    atomic_write_text(job.out, json.dumps(row))
    return row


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
        dm = run_datamodule(run_config, root=str(data))
    else:
        from datamodules.datamodule import LMDriveDataModule

        dm = LMDriveDataModule(root=str(data), images=False)
    dm.prepare_data()
    dm.setup("test")
    if split not in dm.datasets:
        raise ConfigError(f"the dataset has no {split} split", "use --split val or test")
    return [r.path for r in dm.datasets[split].routes]


def write_records(folder: Path, name: str, meta: dict, rows: list[dict]) -> Path:
    rows = sorted(rows, key=lambda r: r["route"])
    table = pa.table(
        {
            **{k: [r[k] for r in rows] for k in rows[0] if k not in ("infractions", "path")},
            "infractions": [json.dumps(r["infractions"]) for r in rows],
            "path": [r["path"] for r in rows],
        }
    )
    meta = {**meta, "driver": name, "drive_provenance": json.dumps(provenance())}
    table = table.replace_schema_metadata({k: str(v) for k, v in meta.items()})
    target = folder / f"{name}.parquet"
    atomic_write(target, lambda tmp: pq.write_table(table, tmp))
    return target


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lit_modules.drive", description=__doc__)
    p.add_argument("--ckpt", action="append", default=[], help="a deployable checkpoint")
    p.add_argument("--reference", nargs="*", default=["expert_waypoints", "const_vel"])
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--split", default="test", choices=("val", "test"))
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--routes", type=int, help="drive only the first N routes of the split")
    p.add_argument("--max-seconds", type=float, help="time limit per route")
    p.add_argument("--workers", type=int, default=1)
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
    limits = DriveLimits(args.max_seconds, HISTORY_STRIDE * (history - 1))
    folder = args.out / RESULTS
    jobs = []
    for driver in drivers:
        name = described[driver][0]
        for route in routes:
            target = folder / name / f"{route.name}.json"
            if not target.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                jobs.append(DriveJob(route, driver, limits, target))
    print(f"{len(drivers)} drivers x {len(routes)} {args.split} routes; {len(jobs)} to drive")
    for row in map_jobs(drive_job, jobs, Engine(args.workers)):
        print(f"{row['route']}: {row['ending']}, score {row['driving_score']:.1f}")
    for driver in drivers:
        name, meta = described[driver]
        rows = [
            json.loads(path.read_text())
            for route in routes
            if (path := folder / name / f"{route.name}.json").exists()
        ]
        if rows:
            records = write_records(folder, name, meta, rows)
            mean = sum(r["driving_score"] for r in rows) / len(rows)
            done = sum(r["ending"] == "completed" for r in rows)
            print(
                f"{name}: driving score {mean:.1f} over {len(rows)} routes, "
                f"{done} completed; {records}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
