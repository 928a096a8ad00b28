"""LMDrive's on-disk conventions, in one place, shared by the simulator's writer and the reader.

Three frames meet here:

* the CARLA-style world of the files: x east, y south (left-handed), yaw clockwise from +x;
* LMDrive's GNSS frame: ``gps_x = -world_y`` (north), ``gps_y = world_x`` (east), with the
  compass ``theta = world_yaw + pi/2`` (0 = north, clockwise);
* the project's canonical ego frame: x forward, y left, z up, yaw counter-clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from datamodules.constants import FRAME_RATE_HZ  # noqa: F401 - LMDrive's rate, named here too

VIEWS: tuple[str, ...] = ("front", "left", "right", "rear")
LMDRIVE_IMAGE_SIZE = (800, 600)
MIN_ROUTE_FRAMES = 32
ACTOR_RADIUS_M = 50.0
LIGHT_RADIUS_M = 70.0
FUTURE_WAYPOINTS = 50
FUTURE_WAYPOINT_SPACING_M = 1.0
TARGET_MIN_DISTANCE_M = 7.5
TARGET_MAX_DISTANCE_M = 25.0
EGO_ROW_RADIUS_M = 1.0
CYCLIST_MAX_HALF_WIDTH_M = 0.6
CYCLIST_RULE = (
    "tpe 0 (vehicle) with half-width box[1] < 0.6 m is a cyclist: CARLA marks bicycles as "
    "vehicles, and two-wheelers are far narrower than any car"
)


class RoadOption(IntEnum):
    """CARLA's RoadOption values as LMDrive stores them."""

    VOID = -1
    LEFT = 1
    RIGHT = 2
    STRAIGHT = 3
    LANEFOLLOW = 4
    CHANGELANELEFT = 5
    CHANGELANERIGHT = 6


# The options a route carries through (and, in the simulator, before) a junction.
JUNCTION_OPTIONS = frozenset({RoadOption.LEFT, RoadOption.RIGHT, RoadOption.STRAIGHT})


def normalize_command(value: int | float | None) -> RoadOption:
    """VOID, missing or unknown commands become LANEFOLLOW, as LMDrive's loader does."""
    try:
        option = RoadOption(int(value))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return RoadOption.LANEFOLLOW
    return RoadOption.LANEFOLLOW if option is RoadOption.VOID else option


class ActorType(IntEnum):
    """The ``tpe`` codes of ``actors_data``."""

    VEHICLE = 0
    WALKER = 1
    TRAFFIC_LIGHT = 2


class LightState(IntEnum):
    """carla.TrafficLightState values, stored as ``sta``."""

    RED = 0
    YELLOW = 1
    GREEN = 2
    OFF = 3
    UNKNOWN = 4


@dataclass(frozen=True)
class Camera:
    """One camera of the LMDrive collection rig, relative to the vehicle centre.

    ``yaw_carla_deg`` is clockwise seen from above (CARLA), so the left camera is -60.
    """

    name: str
    x: float
    y: float
    z: float
    yaw_carla_deg: float
    fov_deg: float = 100.0

    @property
    def yaw_ego_rad(self) -> float:
        """Yaw in the canonical ego frame (counter-clockwise, +y left)."""
        return math.radians(-self.yaw_carla_deg)


CAMERA_RIG: tuple[Camera, ...] = (
    Camera("front", 1.3, 0.0, 2.3, 0.0),
    Camera("left", 1.3, 0.0, 2.3, -60.0),
    Camera("right", 1.3, 0.0, 2.3, 60.0),
    Camera("rear", -1.3, 0.0, 2.3, 180.0),
)


def intrinsics(width: int, height: int, fov_deg: float = 100.0) -> np.ndarray:
    """Pinhole intrinsics of the rig: cx = W/2, cy = H/2, f = W / (2 tan(fov/2))."""
    f = width / (2.0 * math.tan(math.radians(fov_deg) / 2.0))
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def ego_to_camera(points_ego: np.ndarray, cam: Camera) -> np.ndarray:
    """Canonical ego-frame points ``[N, 3]`` into a camera's frame (x forward, y left, z up)."""
    p = np.asarray(points_ego, dtype=np.float64).reshape(-1, 3) - np.array([cam.x, -cam.y, cam.z])
    c, s = math.cos(cam.yaw_ego_rad), math.sin(cam.yaw_ego_rad)
    return np.stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1], p[:, 2]], axis=-1)


def project_to_image(
    points_ego: np.ndarray, cam: Camera, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates ``[N, 2]`` (u right, v down, origin at the top-left corner) and depth
    along the camera axis ``[N]``; points behind the camera get NaN pixels."""
    pc = ego_to_camera(points_ego, cam)
    k = intrinsics(width, height, cam.fov_deg)
    depth = pc[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = k[0, 2] - k[0, 0] * pc[:, 1] / depth
        v = k[1, 2] - k[1, 1] * pc[:, 2] / depth
    behind = depth <= 0
    u[behind] = np.nan
    v[behind] = np.nan
    return np.stack([u, v], axis=-1), depth


def box_corners(x, y, yaw, length, width, z_bottom, height) -> np.ndarray:
    """The 8 corners ``[8, 3]`` of an upright box in whichever frame (x, y, yaw) are given."""
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for dx in (-length / 2, length / 2):
        for dy in (-width / 2, width / 2):
            for z in (z_bottom, z_bottom + height):
                out.append((x + c * dx - s * dy, y + s * dx + c * dy, z))
    return np.asarray(out, dtype=np.float64)


def rig_as_json() -> list[dict]:
    """The rig as written to ``meta.json``."""
    return [
        {"name": c.name, "x": c.x, "y": c.y, "z": c.z, "yaw": c.yaw_carla_deg, "fov": c.fov_deg}
        for c in CAMERA_RIG
    ]


# --- world <-> GNSS / compass -------------------------------------------------------------


def world_to_gps(x: np.ndarray | float, y: np.ndarray | float) -> tuple:
    """CARLA world (x east, y south) to LMDrive's GNSS metres (gps_x north, gps_y east)."""
    return -np.asarray(y, dtype=np.float64), np.asarray(x, dtype=np.float64)


def gps_to_world(gps_x: np.ndarray | float, gps_y: np.ndarray | float) -> tuple:
    return np.asarray(gps_y, dtype=np.float64), -np.asarray(gps_x, dtype=np.float64)


def compass_from_world_yaw(yaw_carla_rad: float) -> float:
    """LMDrive's IMU compass: 0 = north, clockwise, wrapped to [0, 2pi)."""
    return (yaw_carla_rad + math.pi / 2.0) % (2.0 * math.pi)


def clean_compass(theta: float | None) -> float:
    """NaN or missing compass readings are 0, as in LMDrive's loader."""
    if theta is None:
        return 0.0
    theta = float(theta)
    return 0.0 if math.isnan(theta) else theta


def gps_to_ego(points_gps: np.ndarray, ego_gps: np.ndarray, theta: float) -> np.ndarray:
    """GNSS points to the canonical ego frame (x forward, y left).

    LMDrive rotates offsets by R(pi/2 + theta) transposed, giving a local frame with +x right
    and forward -y; canonical is (-y_local, -x_local).
    """
    pts = np.asarray(points_gps, dtype=np.float64).reshape(-1, 2) - np.asarray(ego_gps)[:2]
    a = math.pi / 2.0 + clean_compass(theta)
    c, s = math.cos(a), math.sin(a)
    local_x = c * pts[:, 0] + s * pts[:, 1]
    local_y = -s * pts[:, 0] + c * pts[:, 1]
    return np.stack([-local_y, -local_x], axis=-1)


def ego_to_gps(points_ego: np.ndarray, ego_gps: np.ndarray, theta: float) -> np.ndarray:
    """Inverse of :func:`gps_to_ego`."""
    pts = np.asarray(points_ego, dtype=np.float64).reshape(-1, 2)
    local_x, local_y = -pts[:, 1], -pts[:, 0]
    a = math.pi / 2.0 + clean_compass(theta)
    c, s = math.cos(a), math.sin(a)
    gx = c * local_x - s * local_y
    gy = s * local_x + c * local_y
    return np.stack([gx, gy], axis=-1) + np.asarray(ego_gps)[:2]


def world_to_ego(
    points_world: np.ndarray, ego_world: np.ndarray, ego_yaw_carla_rad: float
) -> np.ndarray:
    """CARLA world points to the canonical ego frame of an ego at ``ego_world`` with CARLA yaw."""
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 2) - np.asarray(ego_world)[:2]
    # Flip to a right-handed world (y north), where the ego's yaw is counter-clockwise.
    dx, dy = pts[:, 0], -pts[:, 1]
    yaw = -ego_yaw_carla_rad
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def world_vector_to_ego(vectors_world: np.ndarray, ego_yaw_carla_rad: float) -> np.ndarray:
    """Rotate CARLA-world vectors (velocities, headings) into the canonical ego frame."""
    v = np.asarray(vectors_world, dtype=np.float64).reshape(-1, 2)
    return world_to_ego(v, np.zeros(2), ego_yaw_carla_rad)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap to (-pi, pi]."""
    return -((-np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi)


# --- SUMO -> CARLA-style world --------------------------------------------------------------


def sumo_to_world(x: float, y: float) -> tuple[float, float]:
    """SUMO network coordinates (x east, y north) to the CARLA-style world (y south)."""
    return x, -y


def sumo_angle_to_world_yaw(angle_deg: float) -> float:
    """SUMO's navigation angle (degrees clockwise from north) to CARLA yaw in radians."""
    return math.radians(angle_deg - 90.0)
