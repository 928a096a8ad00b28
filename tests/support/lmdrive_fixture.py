"""Hand-made routes in LMDrive's exact conventions, written without the simulator.

Poses are given in a right-handed map frame (x east, y north, heading counter-clockwise
from east); the writer converts them the way LMDrive's data is stored: CARLA world
(x, -y), gps (gps_x = -world_y, gps_y = world_x), compass theta = world_yaw + pi/2.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

VIEWS = ("front", "left", "right", "rear")


@dataclass
class Pose:
    x: float
    y: float
    heading: float  # counter-clockwise from east, radians
    speed: float = 5.0


@dataclass
class FixtureActor:
    x: float
    y: float
    heading: float
    vx: float = 0.0
    vy: float = 0.0
    half: tuple[float, float] = (2.3, 0.9)
    tpe: int = 0


@dataclass
class FixtureLight:
    """A traffic light at map (x, y) facing ``heading``; its trigger volume's centre sits
    at ``trigger`` in the light's local frame (forward, right in CARLA's left-handed
    convention); ``state`` is carla.TrafficLightState (0 red, 1 yellow, 2 green)."""

    x: float
    y: float
    heading: float
    state: int = 0
    trigger: tuple[float, float] = (0.0, 0.0)


@dataclass
class FixtureRoute:
    poses: list[Pose]
    actors: list[dict[str, FixtureActor]] = field(default_factory=list)
    command: int = 4
    theta_nan: set[int] = field(default_factory=set)
    lights: list[dict[str, FixtureLight]] = field(default_factory=list)
    measurements: list[dict] = field(default_factory=list)  # extra fields per frame


def world(x: float, y: float) -> tuple[float, float]:
    return x, -y


def gps(x: float, y: float) -> tuple[float, float]:
    wx, wy = world(x, y)
    return -wy, wx


def compass(heading: float) -> float:
    yaw_world = -heading
    return (yaw_world + math.pi / 2) % (2 * math.pi)


def view_image(frame: int, view: int, w: int, h: int) -> np.ndarray:
    """Flat 16x16 blocks (JPEG-exact per MCU) whose colours encode frame and view."""
    img = np.zeros((h, w, 3), dtype=np.uint8)
    for by in range(0, h, 16):
        for bx in range(0, w, 16):
            img[by : by + 16, bx : bx + 16] = ((frame * 37 + bx) % 256, (view * 60 + by) % 256, 128)
    return img


def write_route(
    root: Path,
    name: str,
    route: FixtureRoute,
    size: tuple[int, int] = (64, 48),
    full: bool = False,
    both: bool = False,
) -> Path:
    """Write a route folder; ``full`` stores only ``rgb_full``, ``both`` stores both forms."""
    path = root / name
    w, h = size
    for sub in ("measurements", "actors_data"):
        (path / sub).mkdir(parents=True, exist_ok=True)
    if not full or both:
        for v in VIEWS:
            (path / f"rgb_{v}").mkdir(exist_ok=True)
    if full or both:
        (path / "rgb_full").mkdir(exist_ok=True)
    n = len(route.poses)
    for i, p in enumerate(route.poses):
        wx, wy = world(p.x, p.y)
        gx, gy = gps(p.x, p.y)
        ahead = [route.poses[min(j, n - 1)] for j in range(i, i + 50, 5)]
        tgt = route.poses[min(i + 15, n - 1)]
        tx, ty = gps(tgt.x, tgt.y)
        theta = float("nan") if i in route.theta_nan else compass(p.heading)
        m = {
            "x": wx,
            "y": wy,
            "theta": theta,
            "speed": p.speed,
            "gps_x": gx,
            "gps_y": gy,
            "command": route.command,
            "x_command": tx,
            "y_command": ty,
            "future_waypoints": [[*gps(a.x, a.y), 4] for a in ahead],
            **(route.measurements[i] if i < len(route.measurements) else {}),
        }
        (path / "measurements" / f"{i:04d}.json").write_text(json.dumps(m))
        yaw_w = -p.heading
        actors = {
            "1": {
                "loc": [wx, wy, 0.0],
                "ori": [math.cos(yaw_w), math.sin(yaw_w), 0.0],
                "box": [2.3, 0.9],
                "vel": [0, 0, 0],
                "tpe": 0,
            }
        }
        for key, a in (route.actors[i] if i < len(route.actors) else {}).items():
            ax, ay = world(a.x, a.y)
            ayaw = -a.heading
            actors[key] = {
                "loc": [ax, ay, 0.0],
                "ori": [math.cos(ayaw), math.sin(ayaw), 0.0],
                "box": list(a.half),
                "vel": [a.vx, -a.vy, 0.0],
                "tpe": a.tpe,
            }
        for key, light in (route.lights[i] if i < len(route.lights) else {}).items():
            lx, ly = world(light.x, light.y)
            lyaw = -light.heading
            actors[key] = {
                "loc": [lx, ly, 0.0],
                "ori": [math.cos(lyaw), math.sin(lyaw), 0.0],
                "sta": light.state,
                "tpe": 2,
                "taigger_loc": [light.trigger[0], light.trigger[1], 0.0],
                "trigger_box": [1.5, 3.5],
            }
        (path / "actors_data" / f"{i:04d}.json").write_text(json.dumps(actors))
        views = [view_image(i, k, w, h) for k in range(4)]
        if not full or both:
            for k, v in enumerate(VIEWS):
                Image.fromarray(views[k]).save(
                    path / f"rgb_{v}" / f"{i:04d}.jpg", quality=95, subsampling=0
                )
        if full or both:
            Image.fromarray(np.concatenate(views, axis=0)).save(
                path / "rgb_full" / f"{i:04d}.jpg", quality=95, subsampling=0
            )
    return path


def straight(
    n: int = 60, speed: float = 5.0, heading: float = 0.0, x0: float = 0.0, y0: float = 0.0
) -> list[Pose]:
    c, s = math.cos(heading), math.sin(heading)
    return [
        Pose(x0 + c * speed * 0.1 * i, y0 + s * speed * 0.1 * i, heading, speed) for i in range(n)
    ]


def turn(n: int = 60, speed: float = 5.0, radius: float = 10.0, left: bool = True) -> list[Pose]:
    """Drive a quarter-circle from heading north, starting at the origin."""
    out = []
    sign = 1.0 if left else -1.0
    for i in range(n):
        a = min(speed * 0.1 * i / radius, math.pi / 2)
        # Centre of the circle at (-r, 0) for a left turn, (r, 0) for a right turn.
        x = -sign * radius + sign * radius * math.cos(a)
        y = radius * math.sin(a)
        out.append(Pose(x, y, math.pi / 2 + sign * a, speed))
    return out


def mixed_route(i: int) -> FixtureRoute:
    """Route ``i`` of a small labelled dataset: turns and straights, a lead car and a walker."""
    poses = (
        turn(45, 5.0, 10.0, left=i % 2 == 0)
        if i % 3 == 0
        else straight(45, 4.0 + i % 3, heading=0.3 * i)
    )
    actors = []
    for p in poses:
        c, s = math.cos(p.heading), math.sin(p.heading)
        actors.append(
            {
                "20": FixtureActor(p.x + 12 * c, p.y + 12 * s, p.heading, p.speed * c, p.speed * s),
                "21": FixtureActor(
                    p.x + 8 * c - 4 * s, p.y + 8 * s + 4 * c, 0.0, tpe=1, half=(0.2, 0.3)
                ),
            }
        )
    return FixtureRoute(poses, actors)


def labelled_dataset(root: Path, n: int = 15) -> Path:
    """``n`` mixed routes over five towns and four weathers, with their sidecar labels."""
    from datamodules.sidecar.build import build_labels

    towns = ("01", "02", "03", "04", "05")
    for i in range(n):
        write_route(
            root, f"routes_town{towns[i % 5]}_short_w{i % 4}_01_01_00_00_{i:02d}", mixed_route(i)
        )
    build_labels(root, workers=1, progress=False)
    return root
