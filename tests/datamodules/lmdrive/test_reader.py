"""The reader on hand-made routes in LMDrive's conventions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from datamodules.constants import CLASS_ID
from datamodules.dataset import SampleRef, SidecarDataset
from datamodules.lmdrive.reader import Route, ego_track, list_routes
from datamodules.sidecar.generator import (
    RouteLabelArrays,
    RouteLabeler,
    build_route_labels,
    label_dir,
)
from tests.support.lmdrive_fixture import FixtureActor, FixtureRoute, straight, turn, write_route


def _route(root, name, fixture, **kw) -> Route:
    write_route(root, name, fixture, **kw)
    return Route(next(i for i in list_routes(root) if i.name == name))


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, math.pi, -math.pi / 2, 0.7])
def test_straight_route_waypoints_are_forward(tmp_path, heading):
    route = _route(
        tmp_path, "routes_town01_short_w3_01_01_00_00_00", FixtureRoute(straight(60, 5.0, heading))
    )
    lab = RouteLabeler(route).frame(10)
    np.testing.assert_allclose(lab.waypoints, [[2.5 * k, 0.0] for k in range(1, 7)], atol=1e-6)
    assert lab.waypoint_mask.all()
    assert route.info.town == "town01" and route.info.weather == 3
    # The target point (15 frames = 7.5 m ahead) is straight ahead as well.
    np.testing.assert_allclose(lab.target_point, [7.5, 0.0], atol=1e-6)
    assert lab.ego[0] == pytest.approx(5.0) and lab.ego[2] == pytest.approx(0.0, abs=1e-9)


def test_waypoints_past_the_end_are_masked_not_repeated(tmp_path):
    route = _route(tmp_path, "r", FixtureRoute(straight(40)))
    lab = RouteLabeler(route).frame(22)
    assert list(lab.waypoint_mask) == [True, True, True, False, False, False]
    np.testing.assert_allclose(lab.waypoints[3:], 0.0)


@pytest.mark.parametrize("left", [True, False])
def test_turns_end_on_the_turn_side(tmp_path, left):
    route = _route(tmp_path, "r", FixtureRoute(turn(80, 5.0, 10.0, left=left)))
    lab = RouteLabeler(route).frame(0)
    final = lab.waypoints[-1]
    assert final[0] > 5.0
    assert (final[1] > 5.0) if left else (final[1] < -5.0)
    # Yaw rate: speed / radius, counter-clockwise positive.
    track = ego_track(route.measurements(), route.path)
    assert track.yaw_rate[5] == pytest.approx((0.5 if left else -0.5), rel=1e-3)


def test_nan_theta_reads_as_zero_like_lmdrive(tmp_path):
    # Heading east with a NaN compass at frame 20: LMDrive's loader uses theta = 0 (north),
    # so the eastward motion appears to the right (-y).
    route = _route(tmp_path, "r", FixtureRoute(straight(60, 5.0, 0.0), theta_nan={20}))
    lab = RouteLabeler(route).frame(20)
    np.testing.assert_allclose(lab.waypoints[0], [0.0, -2.5], atol=1e-6)
    assert np.isfinite(lab.waypoints).all()
    lab = RouteLabeler(route).frame(21)
    np.testing.assert_allclose(lab.waypoints[0], [2.5, 0.0], atol=1e-6)


def test_void_command_and_nan_target(tmp_path):
    path = write_route(tmp_path, "r", FixtureRoute(straight(40), command=-1))
    m = json.loads((path / "measurements" / "0005.json").read_text())
    m["y_command"] = float("nan")
    (path / "measurements" / "0005.json").write_text(json.dumps(m))
    route = Route(list_routes(tmp_path)[0])
    labeler = RouteLabeler(route)
    assert labeler.frame(3).command == 4
    # Heading east at 5 m/s: frame 5 at map (2.5, 0), its target (frame 20) at (10, 0), in
    # GNSS (gps_x, gps_y) = (0, 10). With y_command NaN, LMDrive's loader fills it with the
    # mean of the vector's finite components (0): the target becomes the map origin,
    # 2.5 m behind the ego.
    np.testing.assert_allclose(labeler.frame(5).target_point, [-2.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(labeler.frame(6).target_point, [7.5, 0.0], atol=1e-6)


def test_actor_classes_ego_row_and_frames(tmp_path):
    poses = straight(40, 5.0, math.pi / 2)  # heading north
    actors = []
    for p in poses:
        actors.append(
            {
                "7": FixtureActor(
                    p.x + 3.0, p.y + 10.0, math.pi / 2, 0.0, 5.0
                ),  # car 10 m ahead, 3 m right
                "8": FixtureActor(p.x - 2.0, p.y + 5.0, 0.0, half=(0.9, 0.3)),  # narrow: a cyclist
                "9": FixtureActor(
                    p.x + 6.0, p.y, 0.0, tpe=1, half=(0.2, 0.3)
                ),  # walker to the right
            }
        )
    route = _route(tmp_path, "r", FixtureRoute(poses, actors))
    lab = RouteLabeler(route).frame(5)
    ids = lab.actors.ids
    assert "1" not in ids  # the ego's own row
    by_id = {a: i for i, a in enumerate(ids)}
    assert lab.actors.cls[by_id["7"]] == CLASS_ID["vehicle"]
    assert lab.actors.cls[by_id["8"]] == CLASS_ID["cyclist"]
    assert lab.actors.cls[by_id["9"]] == CLASS_ID["pedestrian"]
    car = by_id["7"]
    np.testing.assert_allclose(lab.actors.xy[car], [10.0, -3.0], atol=1e-6)
    assert lab.actors.yaw[car] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(lab.actors.vel[car], [5.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(lab.actors.xy[by_id["8"]], [5.0, 2.0], atol=1e-6)
    assert lab.actors.yaw[by_id["8"]] == pytest.approx(-math.pi / 2)
    # Nearest first.
    assert list(np.argsort(lab.actors.distance)) == list(range(len(ids)))


def test_actor_future_with_one_leaving_the_radius(tmp_path):
    poses = straight(60, 5.0, math.pi / 2)
    actors = []
    for i, p in enumerate(poses):
        ax, ay = p.x, p.y + 20.0 + 3.0 * i  # 20 m ahead, pulling away by 3 m per frame
        frame = {"5": FixtureActor(p.x + 4.0, p.y + 8.0, math.pi / 2, 0.0, 5.0)}
        if math.hypot(ax - p.x, ay - p.y) <= 50.0:  # LMDrive records actors within 50 m
            frame["6"] = FixtureActor(ax, ay, math.pi / 2, 0.0, 35.0)
        actors.append(frame)
    route = _route(tmp_path, "r", FixtureRoute(poses, actors))
    lab = RouteLabeler(route).frame(0)
    rows = {a: i for i, a in enumerate(lab.actors.ids)}
    steady, leaving = rows["5"], rows["6"]
    assert lab.future_mask[steady].all()
    # The steady actor keeps pace: 8 m ahead of the ego's *current* frame plus the ego's motion.
    np.testing.assert_allclose(
        lab.future[steady, :, 0], [8.0 + 2.5 * k for k in range(1, 7)], atol=1e-6
    )
    np.testing.assert_allclose(lab.future[steady, :, 1], -4.0, atol=1e-6)
    np.testing.assert_allclose(lab.future[steady, :, 2:4], [[0.0, 1.0]] * 6, atol=1e-9)
    # The leaving actor is 20 + 3f m ahead of the ego at frame f, so recorded while f <= 10:
    # its futures at frames 5 and 10 are valid, later ones masked.
    assert list(lab.future_mask[leaving]) == [True, True, False, False, False, False]
    np.testing.assert_allclose(
        lab.future[leaving, :2, 0], [2.5 + 20.0 + 15.0, 5.0 + 20.0 + 30.0], atol=1e-6
    )
    np.testing.assert_allclose(lab.future[leaving, 2:], 0.0)


def test_rgb_full_and_views_give_identical_tensors(tmp_path):
    fixture = FixtureRoute(straight(40))
    views = _route(tmp_path / "a", "routes_town01_short_w0_01_01_00_00_00", fixture, size=(64, 48))
    full = _route(
        tmp_path / "b", "routes_town01_short_w0_01_01_00_00_00", fixture, size=(64, 48), full=True
    )
    assert views.views_mode == "views" and full.views_mode == "full"
    samples = []
    for route in (views, full):
        build_route_labels(route)
        lab = RouteLabelArrays(label_dir(route.path))
        ds = SidecarDataset([route], [lab], [SampleRef(0, 20)], (64, 48), history=3)
        samples.append(ds[0])
        # The batched path decodes straight into the batch buffer: same pixels.
        assert torch.equal(
            ds.__getitems__([0])["inputs"]["images"][0], samples[-1]["inputs"]["images"]
        )
    a, b = samples
    assert a["inputs"]["images"].shape == (3, 4, 3, 48, 64)
    assert torch.equal(a["inputs"]["images"], b["inputs"]["images"])
    for key in ("ego", "command", "target_point"):
        assert torch.equal(a["inputs"][key], b["inputs"][key])
    # Views in order and history oldest first: the fixture codes frame and view in colour.
    img = a["inputs"]["images"].int()
    close = lambda value, expected: abs(int(value) - expected) <= 2  # noqa: E731 - JPEG rounding
    assert (
        close(img[2, 0, 1, 0, 0], 0)
        and close(img[2, 1, 1, 0, 0], 60)
        and close(img[2, 3, 1, 0, 0], 180)
    )
    assert close(img[0, 0, 0, 0, 0], (10 * 37) % 256) and close(img[2, 0, 0, 0, 0], (20 * 37) % 256)


def test_dataset_index_and_scan(tmp_path):
    write_route(tmp_path, "routes_town02_long_w7_01_01_00_00_01", FixtureRoute(straight(40)))
    write_route(tmp_path, "routes_town05_tiny_w12_01_01_00_00_02", FixtureRoute(straight(35)))
    write_route(
        tmp_path, "routes_town05_tiny_w12_01_01_00_00_03", FixtureRoute(straight(20))
    )  # < 32 frames
    scanned = list_routes(tmp_path)
    assert [(r.town, r.weather, r.num_frames) for r in scanned] == [
        ("town02", 7, 40),
        ("town05", 12, 35),
    ]
    (tmp_path / "dataset_index.txt").write_text("routes_town05_tiny_w12_01_01_00_00_02/ 35\n")
    assert [r.name for r in list_routes(tmp_path)] == ["routes_town05_tiny_w12_01_01_00_00_02"]


def test_sim_actors_heights_class_overrides_meta_and_the_ego_row(tmp_path):
    """``sim_actors.json`` gives heights and overrides the inferred class; ``meta.json``
    names town and weather over the folder name; only the row within 1 m of the ego is
    the ego's own; traffic-light rows are scene state, never road users."""
    from datamodules.lmdrive.reader import DEFAULT_HEIGHT_M, parse_town_weather
    from tests.support.lmdrive_fixture import FixtureLight

    poses = straight(40, 5.0, math.pi / 2)  # heading north
    actors = [
        {
            "7": FixtureActor(p.x + 0.6, p.y + 0.5, math.pi / 2),  # 0.78 m away: the ego's row
            "8": FixtureActor(p.x + 0.9, p.y + 0.7, math.pi / 2, half=(0.9, 0.3)),  # 1.14 m
            "9": FixtureActor(p.x - 3.0, p.y + 6.0, 0.0, half=(2.3, 0.9)),
        }
        for p in poses
    ]
    lights = [{"30": FixtureLight(p.x + 2.0, p.y + 20.0, -math.pi / 2)} for p in poses]
    path = write_route(
        tmp_path, "routes_town02_short_w3_01", FixtureRoute(poses, actors, lights=lights)
    )
    # The narrow "8" would be a cyclist; the simulator says it is a pedestrian of 1.6 m.
    (path / "sim_actors.json").write_text(
        json.dumps({"8": {"class": "pedestrian", "height": 1.6}, "9": {"class": "vehicle"}})
    )
    (path / "meta.json").write_text(json.dumps({"town": "town05", "weather_id": 14}))
    info = list_routes(tmp_path)[0]
    assert (info.town, info.weather) == ("town05", 14)
    assert parse_town_weather(path.name) == ("town02", 3)  # without meta.json
    lab = RouteLabeler(Route(info)).frame(5)
    by_id = {a: i for i, a in enumerate(lab.actors.ids)}
    assert set(by_id) == {"8", "9"}  # "1" and "7" within 1 m are ego rows; "30" a light
    assert lab.actors.cls[by_id["8"]] == CLASS_ID["pedestrian"]
    assert lab.actors.size[by_id["8"], 2] == pytest.approx(1.6)
    assert lab.actors.size[by_id["9"], 2] == pytest.approx(DEFAULT_HEIGHT_M["vehicle"])
