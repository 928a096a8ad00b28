"""Traffic lights in the privileged scene state and the per-frame interaction tags, on
hand-made LMDrive-convention routes with hand-computed expectations."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from datamodules.constants import TAGS
from datamodules.lmdrive.reader import Route, list_routes
from datamodules.sidecar.generator import RouteLabelArrays, build_route_labels, label_dir
from tests.support.lmdrive_fixture import (
    FixtureActor,
    FixtureLight,
    FixtureRoute,
    straight,
    write_route,
)


def _labels(root, route: FixtureRoute, name="routes_town01_short_w0_00") -> RouteLabelArrays:
    path = write_route(root, name, route)
    build_route_labels(Route(next(i for i in list_routes(root) if i.path == path)))
    return RouteLabelArrays(label_dir(path))


def test_light_stop_line_state_and_governing_flag_in_the_ego_frame(tmp_path):
    poses = straight(60, 5.0, heading=math.pi / 2)  # north from the origin, 0.5 m per frame
    # A light 30 m north, 2 m east, facing the ego (south); its trigger volume 3 m ahead of
    # it and 1 m to its right (CARLA's local frame): the stop line is at map (1, 27).
    light = FixtureLight(2.0, 30.0, -math.pi / 2, state=0, trigger=(3.0, 1.0))
    far = FixtureLight(-40.0, 60.0, 0.0, state=2)
    route = FixtureRoute(
        poses,
        lights=[{"30": light, "31": far}] * 60,
        measurements=[{"affected_light_id": 30}] * 60,
    )
    lab = _labels(tmp_path, route)
    t = 10  # the ego at map (0, 5), heading north: x forward = north, y left = west
    lights, mask = np.asarray(lab["lights"][t]), np.asarray(lab["light_mask"][t])
    assert mask.tolist() == [True, True] + [False] * 6
    np.testing.assert_allclose(lights[0], [22.0, -1.0, 0.0, -1.0, 1, 0, 0, 1], atol=1e-4)
    # The other light: stop line at its own position (no trigger offset), green, not the ego's.
    np.testing.assert_allclose(lights[1, :2], [55.0, 40.0], atol=1e-4)
    np.testing.assert_array_equal(lights[1, 4:], [0, 0, 1, 0])
    assert not lights[2:].any()


def test_tags_from_lmdrive_flags(tmp_path):
    poses = straight(60, 5.0)
    poses[20:30] = [type(p)(p.x, p.y, p.heading, 0.0) for p in poses[20:30]]
    flags = [{} for _ in range(60)]
    flags[12] = {"is_junction": True, "is_vehicle_present": [7]}
    flags[25] = {"is_red_light_present": [30]}
    flags[40] = {"is_pedestrian_present": [9]}
    lab = _labels(tmp_path, FixtureRoute(poses, measurements=flags, command=1))
    tags = {name: np.asarray(lab["tags"])[:, i] for i, name in enumerate(TAGS)}
    assert tags["lead_vehicle"].nonzero()[0].tolist() == [12]
    assert tags["junction"].nonzero()[0].tolist() == [12]
    assert tags["red_light"].nonzero()[0].tolist() == [25]
    assert tags["vru_yield"].nonzero()[0].tolist() == [40]
    assert tags["turn_command"].all()  # RoadOption LEFT on every frame
    stopped = tags["stopped"].nonzero()[0]
    assert stopped.tolist() == list(range(20, 30))  # the logged speed is 0 there
    free = tags["free"]
    assert not free[[12, 25, 40]].any() and not free[stopped].any() and free[5]


def test_tags_prefer_the_simulator_flags(tmp_path):
    poses = straight(60, 5.0)
    flags = [{"is_vehicle_present": [1]} for _ in range(60)]  # LMDrive's lists say otherwise
    path = write_route(
        tmp_path, "routes_town01_short_w0_01", FixtureRoute(poses, measurements=flags)
    )
    (path / "sim_state").mkdir()
    for i in range(60):
        sim = {"lead_vehicle": i == 3, "red_light_wait": i == 4, "vru_yield": i == 5}
        (path / "sim_state" / f"{i:04d}.json").write_text(json.dumps(sim))
    build_route_labels(Route(list_routes(tmp_path)[0]))
    tags = np.asarray(RouteLabelArrays(label_dir(path))["tags"])
    assert tags[:, TAGS.index("lead_vehicle")].nonzero()[0].tolist() == [3]
    assert tags[:, TAGS.index("red_light")].nonzero()[0].tolist() == [4]
    assert tags[:, TAGS.index("vru_yield")].nonzero()[0].tolist() == [5]


def test_actor_futures_by_existence_with_the_far_rows(tmp_path):
    """An actor 45 m ahead driving away leaves LMDrive's 50 m radius; its future stays
    known from ``actors_far/`` (the simulator's extra rows), and only from there."""
    poses = straight(60, 2.0)
    actors = [
        {"5": FixtureActor(p.x + 45.0 + 1.0 * i, p.y, 0.0, vx=12.0)} for i, p in enumerate(poses)
    ]
    near = [
        {k: a for k, a in f.items() if a.x - p.x <= 50.0}
        for f, p in zip(actors, poses, strict=True)
    ]
    path = write_route(tmp_path, "routes_town01_short_w0_02", FixtureRoute(poses, near))
    without = _future_mask(path)
    (path / "actors_far").mkdir()
    for i, (f, p) in enumerate(zip(actors, poses, strict=True)):
        rows = {
            k: {
                "loc": [a.x, -a.y, 0.0],
                "ori": [1.0, 0.0, 0.0],
                "box": [2.3, 0.9],
                "vel": [a.vx, 0.0, 0.0],
                "tpe": 0,
            }
            for k, a in f.items()
            if a.x - p.x > 50.0
        }
        (path / "actors_far" / f"{i:04d}.json").write_text(json.dumps(rows))
    with_far = _future_mask(path)
    assert not without[0].all() and with_far[0].all()
    assert with_far.sum() > without.sum()


def _future_mask(path) -> np.ndarray:
    build_route_labels(Route(next(i for i in list_routes(path.parent) if i.path == path)))
    lab = RouteLabelArrays(label_dir(path))
    rows = lab.actor_rows(0)
    return np.asarray(lab["actor_future_mask"][rows])


@pytest.mark.parametrize("interface", ["sim_state", "sim_state_ru", "sim_state_dyn"])
def test_lights_reach_only_the_interfaces_that_take_them(interface):
    from lit_modules.interfaces import get_interface

    takes = "lights" in get_interface(interface).privileged_keys
    assert takes == (interface != "sim_state_ru")
