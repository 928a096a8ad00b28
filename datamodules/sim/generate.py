"""Generate a dataset of LMDrive-layout routes with the embedded simulator.

Each route is a pure function of (dataset seed, route index, preset) and the excluded
datasets' routes, if any: its town, weather, traffic, ego route and images do not depend
on the number of workers or on which worker ran it. Workers are separate processes
(spawned: one libsumo and one EGL context each). Finished routes are skipped when the same
command runs again.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import tempfile
import time
import zlib
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

from datamodules.constants import CLASSES
from datamodules.files import atomic_write_text, output_lock
from datamodules.lmdrive.conventions import (
    ACTOR_RADIUS_M,
    CYCLIST_RULE,
    FRAME_RATE_HZ,
    MIN_ROUTE_FRAMES,
    rig_as_json,
)
from datamodules.parallel import Engine, map_jobs
from datamodules.progress import progress_bar
from datamodules.provenance import git_revision
from datamodules.sim.demand import Densities
from datamodules.sim.dense import has_dense_targets
from datamodules.sim.episode import EpisodeRunner, EpisodeSpec, TownNetwork
from datamodules.sim.errors import RouteDiscarded, SimError
from datamodules.sim.overlap import excluded_fingerprints, read_fingerprint, route_fingerprint
from datamodules.sim.presets import DatasetPreset
from datamodules.sim.towns import build_town, get_town, sumo_version
from datamodules.sim.weather import get_weather
from datamodules.sim.writer import RouteWriter, ahead_points, frame_flags, plan_steps

SIM_VERSION = "1.1"  # 1.1: actors_far/
SUMMARY_FILE = "generation_summary.json"
INDEX_FILE = "dataset_index.txt"
EXCLUDED_REASON = "route in an excluded dataset"


@dataclass(frozen=True)
class RouteJob:
    index: int
    seed: int
    preset: DatasetPreset
    out: Path
    # Fingerprints (datamodules/sim/overlap.py) of routes this dataset must not contain.
    exclude: frozenset[str] = field(default_factory=frozenset)


def route_seed(seed: int, index: int, attempt: int) -> int:
    return zlib.crc32(f"ru-sidecar/{seed}/{index}/{attempt}".encode()) & 0x7FFFFFFF


def route_setting(preset: DatasetPreset, index: int) -> tuple[str, int]:
    """Town and weather of a route: every town in turn, weathers cycling across the towns,
    so any multiple of ``towns x weathers`` routes covers every pair."""
    town = preset.towns[index % len(preset.towns)]
    weather = preset.weathers[(index // len(preset.towns)) % len(preset.weathers)]
    return town, weather


def stamp(seed: int, index: int) -> str:
    """A deterministic stand-in for LMDrive's MM_DD_HH_MM_SS collection time."""
    day, sec = divmod(index, 86400)
    return f"{seed % 12 + 1:02d}_{day % 28 + 1:02d}_{sec // 3600:02d}_{sec // 60 % 60:02d}_{sec % 60:02d}"


def length_class(length_m: float) -> str:
    return "tiny" if length_m < 150.0 else "short" if length_m < 400.0 else "long"


# --- worker ------------------------------------------------------------------------------

_WORKER: dict = {}


def _init_worker() -> None:
    # llvmpipe rasterises in the worker's own thread: the workers already fill the cores.
    os.environ.setdefault("LP_NUM_THREADS", "0")


def town_assets(name: str, resolution: tuple[int, int]):
    """A town's preset, network file, sumolib network and renderer, built once per process
    (generation workers and closed-loop driving alike)."""
    from datamodules.sim.renderer import Renderer, create_context
    from datamodules.sim.scene import build_scene

    key = (name, resolution)
    if key not in _WORKER:
        if "ctx" not in _WORKER:
            _WORKER["ctx"] = create_context()
        town = get_town(name)
        net_file = build_town(town)
        network = TownNetwork(net_file)
        scene = build_scene(network.net, town.number, network.lights)
        renderer = Renderer(scene, *resolution, ctx=_WORKER["ctx"])
        _WORKER[key] = (town, net_file, network, renderer)
        _WORKER.setdefault("gl_renderer", _WORKER["ctx"].info.get("GL_RENDERER", "unknown"))
    return _WORKER[key]


def _existing(job: RouteJob, town_id: str, weather_id: int) -> tuple[Path | None, list[Path]]:
    """The finished route of this job, and finished ones to make again: without the dense
    targets the preset asks for, or holding an excluded route."""
    pattern = f"routes_{town_id}_*_w{weather_id}_{stamp(job.seed, job.index)}"
    done, stale = None, []
    for path in sorted(job.out.glob(pattern)):
        if (path / "meta.json").exists():
            if (job.preset.dense_targets and not has_dense_targets(path)) or (
                job.exclude and read_fingerprint(path) in job.exclude
            ):
                stale.append(path)
            elif done is None:
                done = path
    return done, stale


@dataclass(frozen=True)
class Attempt:
    """The attempt that produced an episode, and what the earlier ones cost."""

    seed: int
    number: int
    discarded: Counter
    timing: Counter


def run_route(job: RouteJob) -> dict:
    """Simulate, render and write one route; returns its statistics."""
    preset = job.preset
    town_name, weather_id = route_setting(preset, job.index)
    town = get_town(town_name)
    done, stale = _existing(job, town.town_id, weather_id)
    if done is not None:
        meta = json.loads((done / "meta.json").read_text())
        return {**meta["stats"], "skipped": True, "discarded": {}, "timing": {}}
    # Removed first: the new route may take another name (its length class), and a route
    # that breaks the preset's promise must not stay beside it.
    for path in stale:
        shutil.rmtree(path)
    weather = get_weather(weather_id)
    town, net_file, network, renderer = town_assets(town_name, preset.resolution)
    discarded: Counter = Counter()
    timing = Counter()
    for attempt in range(preset.attempts):
        rseed = route_seed(job.seed, job.index, attempt)
        rng = random.Random(rseed)
        dens = Densities(
            vehicles=rng.uniform(*town.vehicle_density),
            pedestrians=rng.uniform(*town.pedestrian_density),
            bicycles=rng.uniform(*town.bicycle_density),
        )
        spec = EpisodeSpec(
            net_file=net_file,
            seed=rseed,
            densities=dens,
            route_length_m=preset.route_length_m,
            max_frames=preset.max_frames,
            min_frames=preset.min_frames,
            warmup_s=preset.warmup_s,
        )
        t0 = time.perf_counter()
        scratch = Path(tempfile.mkdtemp(prefix="ru-sidecar-sumo-"))
        try:
            episode = EpisodeRunner(network, spec, scratch).run()
        except RouteDiscarded as exc:
            discarded[exc.reason] += 1
            continue
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
            timing["sumo_s"] += time.perf_counter() - t0
        if job.exclude and (
            route_fingerprint({"town": town.town_id, "ego_route_edges": episode.route_edges})
            in job.exclude
        ):
            discarded[EXCLUDED_REASON] += 1
            continue
        return _write_route(
            job, town, weather, renderer, episode, Attempt(rseed, attempt, discarded, timing)
        )
    return {"kept": False, "discarded": dict(discarded), "timing": dict(timing), "frames": 0}


class RouteTally:
    """What a route's frames add up to: actors within 50 m by class, the interaction flags,
    and every actor's class and size (``sim_actors.json``)."""

    def __init__(self) -> None:
        self.counts = {c: 0 for c in CLASSES}
        self.flags: Counter = Counter()
        self.sim_actors: dict[str, dict] = {}

    def add(self, frame, flags) -> None:
        self.flags["lead_vehicle"] += flags.lead_vehicle
        self.flags["red_light_wait"] += flags.red_light_wait
        self.flags["vru_yield"] += flags.vru_yield
        r2 = ACTOR_RADIUS_M**2
        for a in (frame.ego, *frame.actors):
            if str(a.uid) not in self.sim_actors:
                self.sim_actors[str(a.uid)] = {
                    "class": a.kind,
                    "type": a.type_id,
                    "sumo_id": a.sumo_id,
                    "length": a.length,
                    "width": a.width,
                    "height": a.height,
                }
            if a is not frame.ego and (a.x - frame.ego.x) ** 2 + (a.y - frame.ego.y) ** 2 <= r2:
                self.counts[a.kind] += 1


def _write_route(job: RouteJob, town, weather, renderer, episode, attempt: Attempt) -> dict:
    preset = job.preset
    name = (
        f"routes_{town.town_id}_{length_class(episode.plan.length)}_w{weather.weather_id}_"
        f"{stamp(job.seed, job.index)}"
    )
    writer = RouteWriter(job.out, name, preset.masks, preset.dense_targets)
    lights = {h.uid: h for h in episode.lights}
    tally = RouteTally()
    timing = attempt.timing
    try:
        for i, (frame, step) in enumerate(zip(episode.frames, plan_steps(episode), strict=True)):
            flags = frame_flags(frame, ahead_points(step))
            tally.add(frame, flags)
            t0 = time.perf_counter()
            heads = [(lights[u], s) for u, s in sorted(frame.light_states.items())]
            out = renderer.render(
                frame.ego,
                frame.actors,
                heads,
                weather,
                masks=preset.masks,
                dense=preset.dense_targets,
            )
            t1 = time.perf_counter()
            writer.write_frame(
                i, frame, step, flags, weather, lights, out.rgb, out.ids, out.depth, out.layout
            )
            timing["render_s"] += t1 - t0
            timing["write_s"] += time.perf_counter() - t1
        stats = {
            "kept": True,
            "frames": len(episode.frames),
            "actors": tally.counts,
            "flags": dict(tally.flags),
            "arrived": episode.arrived,
        }
        writer.finish(
            route_meta(job, name, town, weather, episode, attempt, stats), tally.sim_actors
        )
    except BaseException:
        writer.abort()
        raise
    return {**stats, "discarded": dict(attempt.discarded), "timing": dict(timing)}


def route_meta(job: RouteJob, name: str, town, weather, episode, attempt: Attempt, stats) -> dict:
    """``meta.json``: where, when and how the route was made."""
    preset = job.preset
    return {
        "route": name,
        "route_index": job.index,
        "town": town.town_id,
        "town_name": town.name,
        "town_layout": town.layout,
        "weather_id": weather.weather_id,
        "weather": weather.name,
        "dataset_seed": job.seed,
        "route_seed": attempt.seed,
        "attempt": attempt.number,
        "preset": preset.name,
        "frame_rate_hz": FRAME_RATE_HZ,
        "num_frames": len(episode.frames),
        "resolution": list(preset.resolution),
        "camera_rig": rig_as_json(),
        "ego_id": str(episode.frames[0].ego.uid),
        "ego_route_edges": episode.route_edges,
        "route_length_m": round(episode.plan.length, 2),
        "arrived": episode.arrived,
        "densities": asdict(episode.densities),
        "instance_masks": preset.masks,
        "conventions": {
            "world": "CARLA-style: x east, y south (left-handed), yaw clockwise from +x",
            "loc_z": "vehicles: bottom of the body; walkers: centre",
            "cyclists": CYCLIST_RULE,
            "instance_full": "uint16 PNG, views stacked front/left/right/rear, pixel = actor id, 0 = none",
            "actors_far": "actors_data rows of the road users beyond 50 m and within 120 m",
            "ego_drawn": False,
        },
        "versions": {
            "simulator": SIM_VERSION,
            "sumo": sumo_version(),
            "renderer": _WORKER.get("gl_renderer", "unknown"),
            "git_revision": git_revision(),
        },
        "stats": stats,
    }


# --- orchestration -----------------------------------------------------------------------


def _check_output(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise SimError(
            f"cannot write to the output folder {out}: {exc.strerror or exc}",
            "pass --out pointing to a writable folder",
        ) from exc


def _clean_partial(out: Path) -> None:
    for tmp in out.glob(".tmp-routes_*"):
        shutil.rmtree(tmp, ignore_errors=True)


def write_index(out: Path) -> int:
    """Rewrite ``dataset_index.txt`` from the complete routes under ``out`` (LMDrive's rule:
    ``<route_dir>/ <num_frames>``, routes under 32 frames left out)."""
    lines = []
    for route in sorted(p for p in out.iterdir() if p.is_dir() and (p / "meta.json").exists()):
        frames = len(list((route / "measurements").glob("*.json")))
        if frames >= MIN_ROUTE_FRAMES:
            lines.append(f"{route.name}/ {frames}\n")
    atomic_write_text(out / INDEX_FILE, "".join(lines))
    return len(lines)


def summarize(
    results: list[dict],
    preset: DatasetPreset,
    seed: int,
    seconds: float,
    engine: str,
    excluded: dict | None = None,
) -> dict:
    kept = [r for r in results if r.get("kept")]
    frames = sum(r["frames"] for r in kept)
    discarded = Counter()
    for r in results:
        discarded.update(r.get("discarded", {}))
    actors = {c: sum(r["actors"][c] for r in kept) for c in CLASSES}
    flags = Counter()
    timing = Counter()
    for r in kept:
        flags.update(r["flags"])
    for r in results:
        timing.update(r.get("timing", {}))
    per_frame = {c: round(actors[c] / frames, 3) if frames else 0.0 for c in CLASSES}
    shares = {
        k: round(flags[k] / frames, 4) if frames else 0.0
        for k in ("lead_vehicle", "red_light_wait", "vru_yield")
    }
    generated = sum(r["frames"] for r in kept if not r.get("skipped"))
    extra = {"dense_targets": True} if preset.dense_targets else {}
    if excluded:
        extra["excluded"] = excluded
    return {
        "preset": preset.name,
        "seed": seed,
        "engine": engine,
        "routes_requested": len(results),
        "routes_kept": len(kept),
        "routes_failed": len(results) - len(kept),
        "failed_jobs": [
            {"route_index": r["job"].index, "error": r["error"]}
            for r in results
            if r.get("status") == "failed"
        ],
        "routes_skipped_existing": sum(1 for r in kept if r.get("skipped")),
        "discarded_attempts": dict(sorted(discarded.items())),
        "frames": frames,
        "actors_per_frame": per_frame,
        "shares": {
            "ego_follows_lead_vehicle_30m": shares["lead_vehicle"],
            "ego_waits_at_red_light": shares["red_light_wait"],
            "ego_yields_to_pedestrian_or_cyclist": shares["vru_yield"],
        },
        "seconds": round(seconds, 2),
        "frames_generated": generated,
        "frames_per_second": round(generated / seconds, 2) if seconds > 0 else 0.0,
        "timing_s": {k: round(v, 2) for k, v in sorted(timing.items())},
        "resolution": list(preset.resolution),
        "towns": list(preset.towns),
        "weathers": list(preset.weathers),
        "versions": {
            "simulator": SIM_VERSION,
            "sumo": sumo_version(),
            "git_revision": git_revision(),
        },
        **extra,
    }


def generate(
    out: Path,
    preset: DatasetPreset,
    seed: int,
    workers: int = 1,
    progress: bool = True,
    ray: str | None = None,
    exclude: tuple[Path, ...] = (),
) -> dict:
    """Generate ``preset.routes`` routes into ``out`` with ``workers`` local processes or as
    Ray tasks (``ray``: an address, ``auto`` or ``local``); returns the summary (also written
    there). A route is a function of (seed, index, preset) only: every engine writes the
    same bytes. A route also in one of the ``exclude`` datasets is re-drawn (the next
    attempt), so the output shares no route with them."""
    from datamodules.errors import DataError
    from datamodules.sim.renderer import create_context

    try:
        engine = Engine(workers, ray)
    except DataError as exc:
        raise SimError(exc.problem, exc.fix) from None
    out = Path(out)
    if "ctx" not in _WORKER:
        # Fail early without EGL. Not once this process renders: releasing a second
        # context leaves the cached one no longer current, and its frames unrendered.
        create_context().release()
    for name in preset.towns:
        TownNetwork(build_town(get_town(name)))
    _check_output(out)
    with output_lock(out, "sim generate"):
        return _generate_locked(out, preset, seed, engine, progress, exclude)


def _generate_locked(
    out: Path, preset: DatasetPreset, seed: int, engine, progress: bool, exclude: tuple
) -> dict:
    """:func:`generate` holding the output folder's lock: the partial routes it cleans up
    can only be its own or a dead process's."""
    from datamodules.errors import DataError

    _clean_partial(out)
    excluded = excluded_fingerprints(exclude)
    jobs = [RouteJob(i, seed, preset, out, frozenset(excluded)) for i in range(preset.routes)]
    results: list[dict] = []
    t0 = time.perf_counter()
    bar = progress_bar(len(jobs), f"generate {preset.name}", "routes", progress)
    try:
        for res in map_jobs(run_route, jobs, engine, initializer=_init_worker):
            results.append(res)
            _progress(bar, results)
    except DataError as exc:
        raise SimError(exc.problem, exc.fix) from None
    except BaseException:
        _clean_partial(out)
        raise
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    write_index(out)
    summary = summarize(
        results,
        preset,
        seed,
        seconds,
        engine.label,
        {"roots": [str(p) for p in exclude], "routes": len(excluded)} if exclude else None,
    )
    atomic_write_text(out / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
    return summary


def _progress(bar, results: list[dict]) -> None:
    bar.update(1)
    kept = sum(1 for r in results if r.get("kept"))
    bar.set_postfix(
        kept=kept, failed=len(results) - kept, frames=sum(r.get("frames", 0) for r in results)
    )
