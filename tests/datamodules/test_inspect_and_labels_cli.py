"""``python -m datamodules inspect`` and ``build-labels`` on simulator routes and fixtures."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from datamodules.inspection import inspect_sample
from datamodules.lmdrive.conventions import VIEWS
from datamodules.lmdrive.reader import Route, list_routes
from datamodules.sidecar.generator import RouteLabelArrays, label_dir
from tests.support.lmdrive_fixture import FixtureRoute, straight, write_route

ACTOR_KEYS = {
    "id",
    "class",
    "x",
    "y",
    "yaw",
    "length",
    "width",
    "height",
    "vx",
    "vy",
    "distance",
    "view",
    "box",
    "depth",
    "relevance",
    "relevant",
    "selected_rank",
    "future",
    "future_mask",
}


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "datamodules", *args], capture_output=True, text=True, timeout=300
    )


def test_labels_and_inspect_on_simulator_routes(tiny_dataset, tmp_path):
    root, _ = tiny_dataset
    labels = tmp_path / "labels"
    proc = _cli("build-labels", str(root), "--workers", "2", "--labels-dir", str(labels), "--quiet")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["status"] == {"built": 2} and summary["failed_routes"] == []
    assert 0.0 <= summary["coverage@5"] <= 1.0 and 0.0 <= summary["precision@5"] <= 1.0
    again = json.loads(
        _cli("build-labels", str(root), "--labels-dir", str(labels), "--quiet").stdout
    )
    assert again["status"] == {"skipped": 2}

    route = Route(list_routes(root)[0])
    assert route.has_masks
    lab = RouteLabelArrays(label_dir(route.path, labels))
    # True visibility: every actor with a view has pixels of its id in that view's mask.
    from PIL import Image

    checked = 0
    for t in range(0, route.num_frames, 8):
        rows = lab.actor_rows(t)
        with Image.open(route.mask_file(t)) as im:
            mask = np.array(im)
        h = mask.shape[0] // 4
        for aid, view in zip(lab["actor_id"][rows], lab["image_view"][rows], strict=True):
            present = [(mask[v * h : (v + 1) * h] == int(aid)).any() for v in range(4)]
            assert (view >= 0) == any(present)
            if view >= 0:
                assert present[view]
                checked += 1
    assert checked > 0

    frame = 20
    s = inspect_sample(route.path, frame)
    assert set(s) >= {"route_id", "frame", "town", "weather", "inputs", "targets", "actors"}
    assert s["frame"] == frame and s["town"] == "town01"
    assert set(s["inputs"]) >= {"images", "ego", "command", "target_point"}
    assert set(s["inputs"]["images"]) == set(VIEWS) and len(s["inputs"]["images"]["front"]) == 3
    assert s["inputs"]["images"]["front"][-1].endswith(f"rgb_front/{frame:04d}.jpg")
    assert set(s["inputs"]["ego"]) == {"speed", "accel", "yaw_rate"}
    assert len(s["targets"]["waypoints"]) == 6 and len(s["targets"]["waypoint_mask"]) == 6
    for a in s["actors"]:
        assert set(a) == ACTOR_KEYS
        assert a["class"] in ("vehicle", "pedestrian", "cyclist")
        assert set(a["relevance"]) == {"dist", "relvel", "ttc", "lane", "vru", "overlap", "total"}
        assert a["view"] in (*VIEWS, None) and (a["box"] is None) == (a["view"] is None)
        assert len(a["future"]) == 6
    # The labels built offline and inspect agree.
    rows = lab.actor_rows(frame)
    assert [a["id"] for a in s["actors"]] == list(lab["actor_id"][rows])
    np.testing.assert_allclose(
        [a["relevance"]["total"] for a in s["actors"]], lab["relevance"][rows], atol=1e-3
    )

    proc = _cli("inspect", str(route.path), "--frame", str(frame), "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout)["frame"] == frame
    text = _cli("inspect", str(route.path), "--frame", str(frame)).stdout
    assert "waypoints" in text and "actors" in text


def test_inspect_errors(tmp_path):
    path = write_route(tmp_path, "r", FixtureRoute(straight(40)))
    proc = _cli("inspect", str(path), "--frame", "99")
    assert proc.returncode == 2 and "out of range" in proc.stderr and "fix:" in proc.stderr
    proc = _cli("inspect", str(tmp_path), "--frame", "0")
    assert proc.returncode == 2 and "not a route folder" in proc.stderr
    proc = _cli("build-labels", str(tmp_path / "nowhere"))
    assert proc.returncode == 2 and "does not exist" in proc.stderr
