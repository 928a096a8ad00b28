"""LMDrive's frame conventions on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from datamodules.lmdrive.conventions import (
    CAMERA_RIG,
    RoadOption,
    clean_compass,
    compass_from_world_yaw,
    ego_to_gps,
    gps_to_ego,
    gps_to_world,
    intrinsics,
    normalize_command,
    project_to_image,
    sumo_angle_to_world_yaw,
    sumo_to_world,
    world_to_ego,
    world_to_gps,
)


def _pose_from_sumo(x, y, angle_deg):
    """What the writer stores for an ego at SUMO (x, y) heading ``angle_deg`` (nav angle)."""
    wx, wy = sumo_to_world(x, y)
    yaw_c = sumo_angle_to_world_yaw(angle_deg)
    gx, gy = world_to_gps(wx, wy)
    return np.array([float(gx), float(gy)]), compass_from_world_yaw(yaw_c), (wx, wy), yaw_c


@pytest.mark.parametrize("angle", [0.0, 90.0, 180.0, 270.0, 33.0, 301.0])
def test_forward_motion_is_plus_x(angle):
    gps0, theta, _, _ = _pose_from_sumo(10.0, 20.0, angle)
    a = math.radians(angle)  # SUMO: clockwise from north, heading (sin a, cos a)
    gps1, _, _, _ = _pose_from_sumo(10.0 + 5 * math.sin(a), 20.0 + 5 * math.cos(a), angle)
    local = gps_to_ego(gps1, gps0, theta)[0]
    np.testing.assert_allclose(local, [5.0, 0.0], atol=1e-9)


def test_compass_is_sumo_angle():
    # LMDrive's compass: 0 = north, clockwise; SUMO's navigation angle is the same.
    for angle in (0.0, 45.0, 90.0, 200.0):
        _, theta, _, _ = _pose_from_sumo(0, 0, angle)
        assert theta == pytest.approx(math.radians(angle))


def test_left_turn_ends_at_plus_y():
    # Heading north, then turning left onto a westbound street 12 m up and 10 m across.
    gps0, theta, _, _ = _pose_from_sumo(100.0, 100.0, 0.0)
    gps_end, _, _, _ = _pose_from_sumo(90.0, 112.0, 270.0)
    x, y = gps_to_ego(gps_end, gps0, theta)[0]
    assert x == pytest.approx(12.0) and y == pytest.approx(10.0)


def test_right_turn_ends_at_minus_y():
    gps0, theta, _, _ = _pose_from_sumo(0.0, 0.0, 90.0)  # heading east
    gps_end, _, _, _ = _pose_from_sumo(8.0, -9.0, 180.0)  # then south
    x, y = gps_to_ego(gps_end, gps0, theta)[0]
    assert x == pytest.approx(8.0) and y == pytest.approx(-9.0)


def test_nan_theta_is_zero_as_in_lmdrive():
    assert clean_compass(float("nan")) == 0.0
    assert clean_compass(None) == 0.0
    gps0 = np.array([0.0, 0.0])
    np.testing.assert_allclose(
        gps_to_ego(np.array([3.0, 0.0]), gps0, float("nan")),
        gps_to_ego(np.array([3.0, 0.0]), gps0, 0.0),
    )


def test_gps_ego_round_trip():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(20, 2)) * 30
    ego = np.array([5.0, -7.0])
    for theta in (0.0, 1.0, 4.0):
        back = ego_to_gps(gps_to_ego(pts, ego, theta), ego, theta)
        np.testing.assert_allclose(back, pts, atol=1e-9)
    gx, gy = world_to_gps(*gps_to_world(pts[:, 0], pts[:, 1]))
    np.testing.assert_allclose(np.stack([gx, gy], 1), pts)


def test_world_and_gps_paths_agree():
    gps0, theta, w0, yaw_c = _pose_from_sumo(50.0, 60.0, 123.0)
    pts_sumo = np.array([[55.0, 61.0], [40.0, 70.0], [50.0, 50.0]])
    world = np.array([sumo_to_world(*p) for p in pts_sumo])
    gps = np.stack(world_to_gps(world[:, 0], world[:, 1]), axis=1)
    np.testing.assert_allclose(
        world_to_ego(world, np.array(w0), yaw_c), gps_to_ego(gps, gps0, theta), atol=1e-9
    )


def test_commands():
    assert normalize_command(-1) is RoadOption.LANEFOLLOW
    assert normalize_command(None) is RoadOption.LANEFOLLOW
    assert normalize_command(99) is RoadOption.LANEFOLLOW
    assert normalize_command(1) is RoadOption.LEFT
    assert normalize_command(6.0) is RoadOption.CHANGELANERIGHT


def test_intrinsics_and_projection():
    k = intrinsics(800, 600)
    f = 800 / (2 * math.tan(math.radians(50)))
    np.testing.assert_allclose(k, [[f, 0, 400], [0, f, 300], [0, 0, 1]])
    front, left, right, rear = CAMERA_RIG
    # Straight ahead at camera height: image centre of the front view, depth 10 m.
    uv, depth = project_to_image(np.array([[11.3, 0.0, 2.3]]), front, 800, 600)
    np.testing.assert_allclose(uv[0], [400, 300])
    np.testing.assert_allclose(depth, [10.0])
    # One metre to the left at 10 m depth moves f/10 pixels left.
    uv, _ = project_to_image(np.array([[11.3, 1.0, 2.3]]), front, 800, 600)
    assert uv[0, 0] == pytest.approx(400 - f / 10)
    # The left camera (CARLA yaw -60) looks to +y of the ego frame.
    p = np.array([[1.3 + 10 * math.cos(math.radians(60)), 10 * math.sin(math.radians(60)), 2.3]])
    uv, depth = project_to_image(p, left, 800, 600)
    np.testing.assert_allclose(uv[0], [400, 300], atol=1e-9)
    assert depth[0] == pytest.approx(10.0)
    _, depth = project_to_image(p, right, 800, 600)
    assert depth[0] < 0
    uv, depth = project_to_image(np.array([[-11.3, 0.0, 2.3]]), rear, 800, 600)
    np.testing.assert_allclose(uv[0], [400, 300], atol=1e-9)
    np.testing.assert_allclose(depth, [10.0])  # the rear camera sits at x = -1.3
