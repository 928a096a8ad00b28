"""The route ahead of the privileged scene state (``route``, ``route_mask``,
``route_scalars``) on hand-made LMDrive-convention routes with hand-computed expectations,
its batch keys, and the labels it restales."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from datamodules.constants import (
    GENERATOR_CONSTANTS,
    LIGHT_FEATURES,
    MAX_LIGHTS,
    ROUTE_HORIZON_M,
    ROUTE_POINTS,
    ROUTE_SCALARS,
    generator_hash,
)
from datamodules.dataset import SampleRef, SidecarDataset
from datamodules.lmdrive.conventions import RoadOption
from datamodules.lmdrive.reader import Route, list_routes
from datamodules.sidecar.generator import (
    RouteLabelArrays,
    build_route_labels,
    label_dir,
    label_status,
    read_header,
)
from datamodules.sidecar.route_ahead import route_ahead_labels
from tests.support.lmdrive_fixture import FixtureLight, FixtureRoute, gps, straight, write_route

NONE = (ROUTE_HORIZON_M, 1.0)  # a distance with nothing ahead: the cap and its flag
LEFT, FOLLOW, CHANGE = int(RoadOption.LEFT), int(RoadOption.LANEFOLLOW), 5


def _build(root, name: str, fixture: FixtureRoute, edit=None) -> RouteLabelArrays:
    path = write_route(root, name, fixture)
    if edit is not None:
        edit(path)
    build_route_labels(Route(next(i for i in list_routes(root) if i.path == path)))
    return RouteLabelArrays(label_dir(path))


def _frame(lab: RouteLabelArrays, t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (
        np.asarray(lab["route"][t]),
        np.asarray(lab["route_mask"][t]),
        np.asarray(lab["route_scalars"][t]),
    )


@pytest.mark.parametrize("heading", [0.0, 0.3, math.pi / 2, -2.0])
def test_a_straight_route_every_5_m_masked_past_its_end(tmp_path, heading):
    """The fixture's route points are the poses every 5 frames (2.5 m at 5 m/s) from the
    ego's own (dropped: not ahead of it) to 22.5 m, repeated where the route ends."""
    lab = _build(tmp_path, "r", FixtureRoute(straight(60, 5.0, heading)))
    route, mask, scalars = _frame(lab, 10)
    assert mask.tolist() == [True] * 4 + [False] * 6
    np.testing.assert_allclose(
        route[:4], [[5.0, 0.0], [10.0, 0.0], [15.0, 0.0], [20.0, 0.0]], atol=1e-4
    )
    assert not route[4:].any()
    np.testing.assert_array_equal(scalars, [*NONE, *NONE])  # no junction option, no light
    # Near the end: points at 2.5, 5 and 7 m (then the last pose again): one point.
    assert _frame(lab, 45)[1].tolist() == [True] + [False] * 9
    np.testing.assert_allclose(_frame(lab, 45)[0][0], [5.0, 0.0], atol=1e-4)
    # At 2.5 and 4.5 m only: the route does not reach 5 m.
    assert not _frame(lab, 50)[1].any()


def _turning_route(n: int = 40) -> FixtureRoute:
    """At frame 0 the ego is at the map origin heading north, so an ego-frame point (x, y)
    is the map point (-y, x). Its route: one point behind and one at the ego (dropped), 2 m
    steps to 20 m ahead, then a left turn, 2 m steps to 28 m to the left; a lane change at
    6 m, LEFT from 14 m. The light "40" governs the ego with its stop line at (16, 0.5); the
    nearer "41" does not. Frame 1 has an empty route, frame 2 none at all; at frame 3 (the
    ego 1.5 m north of the origin) the light governing it stands past its 20 m route."""
    pts = [(-1.0, 0.0), (0.0, 0.0)] + [(float(x), 0.0) for x in range(2, 21, 2)]
    pts += [(20.0, float(y)) for y in range(2, 29, 2)]
    opts = [FOLLOW, FOLLOW] + [
        CHANGE if x == 6 else LEFT if x >= 14 else FOLLOW for x in range(2, 21, 2)
    ]
    opts += [LEFT] * 14
    future = [[*gps(-y, x), o] for (x, y), o in zip(pts, opts, strict=True)]
    far = [[*gps(0.0, 1.5 + x), FOLLOW] for x in range(1, 21)]
    extra = [{} for _ in range(n)]
    extra[0] = {"future_waypoints": future, "affected_light_id": 40}
    extra[1] = {"future_waypoints": []}
    extra[3] = {"future_waypoints": far, "affected_light_id": 42}
    lights = [{} for _ in range(n)]
    lights[0] = {"40": FixtureLight(-0.5, 16.0, -math.pi / 2), "41": FixtureLight(3.0, 8.0, 0.0)}
    lights[3] = {"42": FixtureLight(0.0, 1.5 + 30.0, -math.pi / 2)}
    return FixtureRoute(straight(n, 5.0, math.pi / 2), lights=lights, measurements=extra)


def _drop_route(path) -> None:
    m = path / "measurements" / "0002.json"
    m.write_text(
        json.dumps({k: v for k, v in json.loads(m.read_text()).items() if k != "future_waypoints"})
    )


def test_a_turning_route_with_its_junction_and_stop_line_by_hand(tmp_path):
    lab = _build(tmp_path, "routes_town01_short_w0_00", _turning_route(), edit=_drop_route)
    route, mask, scalars = _frame(lab, 0)
    # Along the curve (origin, 2 m, ..., 20 m ahead, then left): 5 ... 20 m straight, then
    # 25 ... 45 m are 5 ... 25 m to the left; the route's 48 m do not reach 50 m.
    expected = [(5.0 * k, 0.0) for k in range(1, 5)] + [(20.0, 5.0 * k) for k in range(1, 6)]
    assert mask.tolist() == [True] * 9 + [False]
    np.testing.assert_allclose(route[:9], expected, atol=1e-4)
    assert not route[9].any()
    # The junction: the first point with LEFT, RIGHT or STRAIGHT (the lane change at 6 m is
    # none), 14 m along; the governing stop line projects onto the route 16 m along.
    np.testing.assert_allclose(scalars, [14.0, 0.0, 16.0, 0.0], atol=1e-4)
    # An empty or absent future_waypoints: no route point, nothing ahead.
    for t in (1, 2):
        route, mask, scalars = _frame(lab, t)
        assert not mask.any() and not route.any()
        np.testing.assert_array_equal(scalars, [*NONE, *NONE])
    # The governing stop line 30 m ahead, past the 20 m the route covers: none ahead.
    np.testing.assert_allclose(_frame(lab, 3)[2], [*NONE, *NONE], atol=1e-4)


def _lights(stop_xy=None) -> tuple[np.ndarray, np.ndarray]:
    table, mask = np.zeros((MAX_LIGHTS, LIGHT_FEATURES)), np.zeros(MAX_LIGHTS, dtype=bool)
    if stop_xy is not None:
        table[0, :2], table[0, -1], mask[0] = stop_xy, 1.0, True
    return table, mask


def test_distances_along_the_curve_and_their_cap():
    """A 1 m route from 1 m to 55 m ahead with LEFT from 52 m: beyond the 50 m horizon, the
    cap and its flag; a stop line beside the route at 30 m, or behind the ego (at it: 0)."""
    xs = np.arange(1.0, 56.0)
    points = np.stack([xs, np.zeros_like(xs)], axis=1)
    options = np.where(xs >= 52, LEFT, FOLLOW)
    r = route_ahead_labels(points, options, *_lights((30.0, -2.0)))
    assert r.mask.all() and r.points.shape == (ROUTE_POINTS, 2)
    np.testing.assert_allclose(r.points[:, 0], 5.0 * np.arange(1, 11))
    np.testing.assert_allclose(r.scalars, [*NONE, 30.0, 0.0])
    options = np.where(xs >= 50, LEFT, FOLLOW)  # exactly at the horizon: still ahead
    np.testing.assert_allclose(
        route_ahead_labels(points, options, *_lights()).scalars, [50.0, 0.0, *NONE]
    )
    behind = route_ahead_labels(points, options, *_lights((-3.0, 0.5)))
    np.testing.assert_allclose(behind.scalars[2:], [0.0, 0.0])
    assert len(r.scalars) == len(ROUTE_SCALARS)


def test_the_route_reaches_every_sample_of_the_batch(tmp_path):
    path = write_route(tmp_path, "routes_town01_short_w0_00", _turning_route())
    info = next(i for i in list_routes(tmp_path) if i.path == path)
    build_route_labels(Route(info))
    route, lab = Route(info), RouteLabelArrays(label_dir(path))
    ds = SidecarDataset(
        [route], [lab], [SampleRef(0, 10), SampleRef(0, 20)], (32, 24), 2, images=False
    )
    sc = ds.__getitems__([0, 1])["sidecar"]
    assert sc["route"].shape == (2, ROUTE_POINTS, 2) and sc["route_mask"].shape == (2, ROUTE_POINTS)
    assert sc["route_scalars"].shape == (2, len(ROUTE_SCALARS))
    assert sc["route_mask"].dtype == torch.bool and sc["route"].dtype == torch.float32
    np.testing.assert_array_equal(sc["route"][1].numpy(), lab["route"][20])
    # Camera-free rows keep their one-byte black images.
    images = ds.__getitems__([0, 1])["inputs"]["images"]
    assert images.untyped_storage().nbytes() == 1


def test_labels_without_the_route_are_stale(tmp_path):
    """Labels of version 2 (traffic lights and tags, no route) hash as they did, and are
    reported stale."""
    old = {k: v for k, v in GENERATOR_CONSTANTS.items() if not k.startswith("route_")}
    assert generator_hash({**old, "version": 2}) == "a19472837d2bfa97" != generator_hash()
    path = write_route(tmp_path, "routes_town01_short_w0_00", FixtureRoute(straight(40)))
    route = Route(next(i for i in list_routes(tmp_path) if i.path == path))
    build_route_labels(route)
    assert label_status(route) == "ok"
    header = label_dir(path) / "header.json"
    h = read_header(label_dir(path))
    header.write_text(json.dumps({**h, "generator_hash": "a19472837d2bfa97", "constants": old}))
    for name in ("route", "route_mask", "route_scalars"):
        (label_dir(path) / f"{name}.npy").unlink()
    assert label_status(route) == "stale"
