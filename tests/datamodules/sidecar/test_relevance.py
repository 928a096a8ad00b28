"""Relevance C_t on constructed scenes, against values computed by hand from DESIGN §6."""

from __future__ import annotations

import math

import numpy as np
import pytest

from datamodules.constants import W_D, W_L, W_O, W_TTC, W_V, W_VRU
from datamodules.sidecar.relevance import COMPONENTS, point_to_polyline, rank_actors, relevance

FAR_ROUTE = np.array([[0.0, 500.0], [1.0, 500.0]])  # a route nowhere near the actors
FAR_PATH = np.array([[0.0, -500.0], [1.0, -500.0]])


def _score(xy, vel, cls, ego_speed=0.0, route=FAR_ROUTE, path=FAR_PATH, fut=None, fmask=None, k=5):
    xy = np.asarray(xy, float).reshape(-1, 2)
    m = len(xy)
    fut = np.zeros((m, 6, 2)) if fut is None else np.asarray(fut, float)
    fmask = np.zeros((m, 6), bool) if fmask is None else np.asarray(fmask, bool)
    return relevance(
        xy,
        np.asarray(vel, float).reshape(-1, 2),
        np.asarray(cls),
        ego_speed,
        route,
        path,
        fut,
        fmask,
        k,
    )


def _c(r, name):
    return r.components[:, COMPONENTS.index(name)]


def test_distance_alone():
    r = _score([[20.0, 0.0]], [[0.0, 0.0]], [0])
    assert _c(r, "dist")[0] == pytest.approx(math.exp(-1.0))
    for name in ("relvel", "ttc", "lane", "vru", "overlap"):
        assert _c(r, name)[0] == 0.0
    assert r.total[0] == pytest.approx(W_D * math.exp(-1.0))
    assert not r.relevant[0]


def test_closing_speed_and_ttc():
    # Static actor 15 m ahead, ego at 10 m/s: closing speed 10 m/s, TTC 1.5 s.
    r = _score([[15.0, 0.0]], [[0.0, 0.0]], [0], ego_speed=10.0)
    assert _c(r, "relvel")[0] == pytest.approx(1.0)
    assert _c(r, "ttc")[0] == pytest.approx(1.0 - 1.5 / 3.0)
    # Ego at 5 m/s: closing 5 m/s -> relvel 0.5, TTC 3 s -> 0.
    r = _score([[15.0, 0.0]], [[0.0, 0.0]], [0], ego_speed=5.0)
    assert _c(r, "relvel")[0] == pytest.approx(0.5)
    assert _c(r, "ttc")[0] == pytest.approx(0.0)
    # Moving away faster than the ego: nothing closes.
    r = _score([[15.0, 0.0]], [[12.0, 0.0]], [0], ego_speed=10.0)
    assert _c(r, "relvel")[0] == 0.0 and _c(r, "ttc")[0] == 0.0
    # Closing below 0.1 m/s has no TTC.
    r = _score([[2.0, 0.0]], [[0.0, 0.0]], [0], ego_speed=0.05)
    assert _c(r, "ttc")[0] == 0.0


def test_lateral_closing_uses_the_projection():
    # Actor at (0, 10) moving towards the ego at 4 m/s: s = 4, TTC 2.5 s.
    r = _score([[0.0, 10.0]], [[0.0, -4.0]], [0])
    assert _c(r, "relvel")[0] == pytest.approx(0.4)
    assert _c(r, "ttc")[0] == pytest.approx(1.0 - 2.5 / 3.0)
    assert r.relevant[0]


def test_lane_corridor():
    route = np.array([[0.0, 0.0], [50.0, 0.0]])
    r = _score(
        [[20.0, 1.75], [20.0, 3.5], [20.0, 0.0], [60.0, 0.0]],
        np.zeros((4, 2)),
        [0, 0, 0, 0],
        route=route,
    )
    # Half the corridor radius off the route, on its edge, on it, and 10 m past its end.
    np.testing.assert_allclose(_c(r, "lane"), [0.5, 0.0, 1.0, 0.0])


def test_vru_class():
    r = _score([[30.0, 0.0]] * 3, np.zeros((3, 2)), [0, 1, 2])
    np.testing.assert_allclose(_c(r, "vru"), [0.0, 1.0, 1.0])


def test_overlap_with_future_positions():
    path = np.array([[0.0, 0.0], [30.0, 0.0]])
    fut = np.zeros((2, 6, 2))
    fut[0, :, :] = [10.0, 0.7]  # will stand 0.7 m from the logged path
    fmask = np.zeros((2, 6), bool)
    fmask[0, 3] = True
    r = _score(
        [[10.0, 8.0], [10.0, 8.0]], np.zeros((2, 2)), [0, 0], path=path, fut=fut, fmask=fmask
    )
    assert _c(r, "overlap")[0] == pytest.approx(1.0 - 0.7 / 3.5)
    assert _c(r, "overlap")[1] == 0.0  # no valid future, currently 8 m away
    assert r.relevant[0] and not r.relevant[1]


def test_weighted_total():
    route = np.array([[0.0, 0.0], [50.0, 0.0]])
    path = np.array([[0.0, 0.0], [40.0, 0.0]])
    r = _score([[15.0, 1.0]], [[0.0, 0.0]], [1], ego_speed=10.0, route=route, path=path)
    d = math.hypot(15.0, 1.0)
    s = 10.0 * 15.0 / d
    expected = (
        W_D * math.exp(-d / 20.0)
        + W_V * min(s / 10.0, 1.0)
        + W_TTC * max(0.0, 1.0 - (d / s) / 3.0)
        + W_L * (1.0 - 1.0 / 3.5)
        + W_VRU * 1.0
        + W_O * (1.0 - 1.0 / 3.5)
    )
    assert r.total[0] == pytest.approx(expected)


def test_ranking_ties_broken_by_distance_and_k():
    # Six identical static pedestrians by the road at different distances, plus two tied.
    xy = [[30.0, 40.0], [10.0, 40.0], [20.0, 40.0], [20.0, -40.0], [5.0, 45.0], [40.0, 40.0]]
    cls = [1] * 6
    r = _score(xy, np.zeros((6, 2)), cls)
    # Scores differ only by c_dist, so the order is by distance; the two at equal
    # distance |(20, +-40)| keep index order.
    d = np.linalg.norm(np.asarray(xy), axis=1)
    assert list(r.ranking) == list(np.lexsort((np.arange(6), d)))
    assert len(r.selected) == 5 and set(r.selected) == set(r.ranking[:5])


def test_exact_ties_go_to_the_nearer_actor():
    total = np.array([2.0, 3.0, 2.0, 3.0, 1.0, 3.0])
    dist = np.array([5.0, 9.0, 4.0, 7.0, 1.0, 7.0])
    ranking, selected = rank_actors(total, dist, k=5)
    # 3.0 at 7 m (index 3, then 5 by index), 3.0 at 9 m, then 2.0 at 4 m, 2.0 at 5 m, 1.0.
    assert list(ranking) == [3, 5, 1, 2, 0, 4]
    assert list(selected) == [3, 5, 1, 2, 0]


def test_fewer_than_k_and_no_actors():
    r = _score([[10.0, 0.0], [20.0, 0.0]], np.zeros((2, 2)), [0, 0])
    assert list(r.selected) == [0, 1, -1, -1, -1]
    empty = relevance(
        np.zeros((0, 2)),
        np.zeros((0, 2)),
        np.zeros(0, int),
        5.0,
        FAR_ROUTE,
        FAR_PATH,
        np.zeros((0, 6, 2)),
        np.zeros((0, 6), bool),
    )
    assert list(empty.selected) == [-1] * 5 and empty.total.shape == (0,)


def test_point_to_polyline():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    np.testing.assert_allclose(
        point_to_polyline(np.array([[5.0, 3.0], [12.0, 5.0], [-3.0, -4.0]]), line), [3.0, 2.0, 5.0]
    )
    assert np.isinf(point_to_polyline(np.array([[1.0, 1.0]]), np.zeros((0, 2)))).all()


def test_the_papers_generator_constants_by_value():
    """The paper's weights, scales and thresholds (Sec. III-E and implementation details),
    written out: a change to any of them must be deliberate, and it restales the labels."""
    from datamodules.constants import GENERATOR_CONSTANTS, generator_hash

    paper = {
        "w_d": 1.0,
        "w_v": 1.5,
        "w_ttc": 1.25,
        "w_l": 0.75,
        "w_vru": 1.5,
        "w_o": 0.5,
        "dist_scale_m": 20.0,
        "ttc_threshold_s": 3.0,
        "min_closing_speed_mps": 0.1,
        "corridor_radius_m": 3.5,
        "k": 5,
        "t": 6,
        "t_a": 6,
    }
    assert {k: GENERATOR_CONSTANTS[k] for k in paper} == paper
    project = {
        "relvel_scale_mps": 10.0,
        "actor_radius_m": 50.0,
        "waypoint_stride": 5,
        "ego_path_frames": 30,
        "max_actors": 64,
        "max_lights": 8,
        "route_points": 10,
        "route_spacing_m": 5.0,
        "stopped_mps": 0.5,
        "min_view_depth_m": 0.1,
    }
    assert {k: GENERATOR_CONSTANTS[k] for k in project} == project
    assert generator_hash() == "eec3b3beb90b9710"
    assert generator_hash({**GENERATOR_CONSTANTS, "w_o": 0.6}) != generator_hash()
