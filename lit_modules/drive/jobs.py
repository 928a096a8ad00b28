"""One closed-loop drive as a job: what ``python -m lit_modules.drive`` maps over its worker
processes. It lives outside the package's ``__main__`` because spawned workers import jobs
by module name, and multiprocessing does not re-import a package's ``__main__`` in them."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datamodules.files import atomic_write, atomic_write_text
from datamodules.sim.episode import STEP_S
from lit_modules.drive.episode import DriveLimits, RouteResult
from lit_modules.drive.scenarios import Scenario
from lit_modules.drive.scripted import ScriptedScenario

REFERENCES = ("expert", "expert_waypoints", "const_vel", "stop")
VIDEO_EVERY = 2  # steps per video frame (5 frames per second)


@dataclass(frozen=True)
class DriveJob:
    route: Path
    driver: str  # a checkpoint path or a reference name
    limits: DriveLimits
    out: Path  # where this (driver, route) result goes
    scenario: Scenario | ScriptedScenario | None = None


def _policy(driver: str, setting, expert):
    from lit_modules.drive.policies import (
        ConstantVelocityPolicy,
        LoggedExpertPolicy,
        ModelPolicy,
        StopPolicy,
    )

    if driver in ("expert", "expert_waypoints"):
        return LoggedExpertPolicy(expert)  # never asked for waypoints by ``expert``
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
    director = None
    if isinstance(job.scenario, ScriptedScenario):
        from lit_modules.drive.scripted import Director

        director = Director(job.scenario)
    result = drive(setting, expert, _policy(job.driver, setting, expert), job.limits, director)
    logged = [(f.ego.x, f.ego.y) for f in expert.frames[job.limits.start_frame :]]
    row = result_row(result, setting.meta, logged, job.scenario)
    if director is not None:
        row |= {"fired": director.fired, "params": json.dumps(job.scenario.params)}
    if result.video:
        video = job.out.with_suffix(".webp")
        atomic_write(video, lambda tmp: write_webp(result.video, tmp))
        row["video"] = video.name
    atomic_write_text(job.out, json.dumps(row))
    return row


def write_webp(frames: list, path: Path) -> None:
    """An animated WebP of the front views (Pillow's encoder), at the video frame rate."""
    ms = round(1000 * VIDEO_EVERY * STEP_S)
    frames[0].save(
        path, format="WEBP", save_all=True, append_images=frames[1:], duration=ms, quality=70
    )


def result_row(
    result: RouteResult, meta: dict, logged: list, scenario: Scenario | ScriptedScenario | None
) -> dict:
    """One drive's record row (a scenario's adds its ability, takeover and success)."""
    row = {
        "route": result.route,
        "town": meta["town"],
        "weather": meta["weather_id"],
        "ending": result.ending,
        "driving_score": result.score,
        "route_completion": result.completion,
        "penalty": result.penalty,
        "duration_s": result.duration_s,
        "distance_m": result.distance_m,
        "outside_lanes_m": result.outside_lanes_m,
        "outside_lanes_pct": result.outside_lanes_pct,
        "success": result.success,
        "steps": result.steps,
        "infractions": [i.to_dict() for i in result.infractions],
        "path": result.path.round(2).tolist(),
        "expert_path": np.asarray(logged).round(2).tolist(),
    }
    if isinstance(scenario, Scenario):
        row |= {
            "scenario": scenario.name,
            "ability": scenario.ability,
            "onset": scenario.onset,
            "handover": scenario.handover,
        }
    elif scenario is not None:
        row |= {
            "scenario": scenario.name,
            "ability": scenario.kind,
            "onset": scenario.trigger_frame,
            "handover": scenario.handover,
        }
    return row
