"""A ``tiny`` generation: layout, physics, conventions, renderer/label agreement, determinism."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
from PIL import Image

from datamodules.lmdrive.conventions import (
    CAMERA_RIG,
    MIN_ROUTE_FRAMES,
    VIEWS,
    box_corners,
    gps_to_ego,
    project_to_image,
    world_to_ego,
)
from datamodules.sim.generate import generate
from datamodules.sim.presets import get_preset


def _routes(root: Path) -> list[Path]:
    return sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))


def _load(route: Path, folder: str, i: int) -> dict:
    return json.loads((route / folder / f"{i:04d}.json").read_text())


def test_layout_and_counts(tiny_dataset):
    root, summary = tiny_dataset
    preset = get_preset("tiny")
    routes = _routes(root)
    assert summary["routes_kept"] == len(routes) == preset.routes
    index = (root / "dataset_index.txt").read_text().splitlines()
    assert [line.split()[0] for line in index] == [f"{r.name}/" for r in routes]
    for line, route in zip(index, routes, strict=True):
        meta = json.loads((route / "meta.json").read_text())
        n = meta["num_frames"]
        assert int(line.split()[1]) == n >= MIN_ROUTE_FRAMES
        assert (
            route.name.startswith(f"routes_{meta['town']}_")
            and f"_w{meta['weather_id']}_" in route.name
        )
        for folder in [f"rgb_{v}" for v in VIEWS]:
            files = sorted((route / folder).iterdir())
            assert [f.name for f in files] == [f"{i:04d}.jpg" for i in range(n)]
            with Image.open(files[0]) as im:
                assert im.size == tuple(preset.resolution) and im.mode == "RGB"
        for folder in ("measurements", "actors_data", "sim_state"):
            assert len(list((route / folder).glob("*.json"))) == n
        masks = sorted((route / "instance_full").glob("*.png"))
        assert len(masks) == n
        with Image.open(masks[0]) as im:
            w, h = preset.resolution
            assert im.size == (w, 4 * h)
        m = _load(route, "measurements", 0)
        for key in (
            "x",
            "y",
            "theta",
            "speed",
            "gps_x",
            "gps_y",
            "command",
            "x_command",
            "y_command",
            "future_waypoints",
            "weather_id",
            "weather",
            "is_junction",
            "should_brake",
        ):
            assert key in m
        assert m["weather_id"] == meta["weather_id"]
        assert 1 <= len(m["future_waypoints"]) <= 50
    assert not list(root.glob(".tmp-*"))
    assert summary["frames"] == sum(
        json.loads((r / "meta.json").read_text())["num_frames"] for r in routes
    )


def test_ego_displacement_matches_speed(tiny_dataset):
    root, _ = tiny_dataset
    for route in _routes(root):
        meta = json.loads((route / "meta.json").read_text())
        ms = [_load(route, "measurements", i) for i in range(meta["num_frames"])]
        for a, b in itertools.pairwise(ms):
            step = math.hypot(b["x"] - a["x"], b["y"] - a["y"])
            # Within one 0.1 s step the speed moves monotonically between its two samples,
            # so the distance covered lies between what either speed gives.
            lo, hi = sorted((a["speed"] * 0.1, b["speed"] * 0.1))
            assert lo - 0.01 - 0.03 * hi <= step <= hi + 0.01 + 0.03 * hi
            assert 0.0 <= b["speed"] < 25.0


def test_world_gps_theta_to_ego_frame(tiny_dataset):
    """Forward motion is +x in the canonical frame from both the world and the GNSS path."""
    root, _ = tiny_dataset
    checked = 0
    for route in _routes(root):
        meta = json.loads((route / "meta.json").read_text())
        n = meta["num_frames"]
        for i in range(0, n - 5):
            m0, m1 = _load(route, "measurements", i), _load(route, "measurements", i + 5)
            if m0["speed"] < 2.0 or m1["speed"] < 2.0:
                continue
            local = gps_to_ego(
                np.array([m1["gps_x"], m1["gps_y"]]),
                np.array([m0["gps_x"], m0["gps_y"]]),
                m0["theta"],
            )[0]
            travelled = math.hypot(m1["x"] - m0["x"], m1["y"] - m0["y"])
            assert local[0] > 0.8 * travelled
            assert abs(local[1]) < 0.5 * travelled + 0.2
            world = world_to_ego(
                np.array([m1["x"], m1["y"]]),
                np.array([m0["x"], m0["y"]]),
                m0["theta"] - math.pi / 2,
            )
            np.testing.assert_allclose(world[0], local, atol=1e-3)
            # The route's future waypoints lie ahead as well.
            fw = np.array(m0["future_waypoints"])[:, :2]
            ahead = gps_to_ego(fw, np.array([m0["gps_x"], m0["gps_y"]]), m0["theta"])
            assert ahead[-1, 0] > 0
            checked += 1
    assert checked > 10


def test_boxes_agree_with_instance_masks(tiny_dataset):
    """Projected 3-D boxes contain every pixel the renderer gave the actor, in every view."""
    root, _ = tiny_dataset
    w, h = get_preset("tiny").resolution
    compared = 0
    for route in _routes(root):
        meta = json.loads((route / "meta.json").read_text())
        sim = json.loads((route / "sim_actors.json").read_text())
        for i in range(0, meta["num_frames"], 4):
            m = _load(route, "measurements", i)
            actors = _load(route, "actors_data", i)
            with Image.open(route / "instance_full" / f"{i:04d}.png") as im:
                ids = np.array(im).astype(np.int64)
            ego_xy = np.array([m["x"], m["y"]])
            yaw_c = m["theta"] - math.pi / 2
            for key, a in actors.items():
                if a["tpe"] == 2 or key == meta["ego_id"]:
                    continue
                info = sim[key]
                centre = world_to_ego(np.array(a["loc"][:2]), ego_xy, yaw_c)[0]
                ori = world_to_ego(np.array(a["ori"][:2]), np.zeros(2), yaw_c)[0]
                yaw = math.atan2(ori[1], ori[0])
                corners = box_corners(
                    centre[0], centre[1], yaw, 2 * a["box"][0], 2 * a["box"][1], 0.0, info["height"]
                )
                for v, cam in enumerate(CAMERA_RIG):
                    view = ids[v * h : (v + 1) * h]
                    rows, cols = np.nonzero(view == int(key))
                    if len(rows) == 0:
                        continue
                    uv, depth = project_to_image(corners, cam, w, h)
                    assert np.all(depth > 0), f"actor {key} seen in {cam.name} but behind it"
                    tol = 1.0
                    assert cols.min() + 0.5 >= np.nanmin(uv[:, 0]) - tol
                    assert cols.max() + 0.5 <= np.nanmax(uv[:, 0]) + tol
                    assert rows.min() + 0.5 >= np.nanmin(uv[:, 1]) - tol
                    assert rows.max() + 0.5 <= np.nanmax(uv[:, 1]) + tol
                    compared += 1
    assert compared > 20


def test_generation_is_deterministic(tiny_dataset, tmp_path):
    """Same seed and version: identical records and images, whatever the worker count."""
    root, _ = tiny_dataset
    again = tmp_path / "again"
    generate(again, get_preset("tiny"), seed=0, workers=2, progress=False)
    first, second = _routes(root), _routes(again)
    assert [r.name for r in first] == [r.name for r in second]
    for a, b in zip(first, second, strict=True):
        files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
        files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
        assert files_a == files_b
        for rel in files_a:
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), f"{a.name}/{rel} differs"


def test_rerun_skips_finished_routes(tiny_dataset):
    root, _ = tiny_dataset
    before = {p: p.stat().st_mtime_ns for p in root.glob("*/meta.json")}
    summary = generate(root, get_preset("tiny"), seed=0, workers=1, progress=False)
    assert summary["routes_skipped_existing"] == len(before)
    assert {p: p.stat().st_mtime_ns for p in root.glob("*/meta.json")} == before


def test_a_second_generation_in_one_process_is_the_same(tiny_dataset, tmp_path):
    """The in-process renderer stays usable across generate() calls (the EGL probe must not
    leave its context no longer current)."""
    root, _ = tiny_dataset
    again = tmp_path / "again"
    generate(again, get_preset("tiny"), seed=0, workers=1, progress=False)
    for a, b in zip(_routes(root), _routes(again), strict=True):
        for rel in sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file()):
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), f"{a.name}/{rel} differs"


def test_excluded_routes_are_drawn_again(tiny_dataset, tmp_path):
    """Seed 0 again, excluding the seed-0 dataset: every first attempt is refused, and the
    dataset written shares no route with it; rerunning keeps it."""
    from datamodules.sim.generate import EXCLUDED_REASON
    from datamodules.sim.overlap import dataset_fingerprints

    root, _ = tiny_dataset
    out = tmp_path / "disjoint"
    preset = get_preset("tiny").with_overrides(routes=1)
    summary = generate(out, preset, seed=0, workers=1, progress=False, exclude=(root,))
    assert summary["discarded_attempts"][EXCLUDED_REASON] >= 1
    assert summary["excluded"] == {"roots": [str(root)], "routes": 2}
    assert not set(dataset_fingerprints(out)) & set(dataset_fingerprints(root))
    again = generate(out, preset, seed=0, workers=1, progress=False, exclude=(root,))
    assert again["routes_skipped_existing"] == 1
