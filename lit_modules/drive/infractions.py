"""Infractions and scores as the CARLA leaderboard 2.0 and Bench2Drive define them.

Driving score of a route = route completion (%) x infraction penalty, the penalty being
the product of one coefficient per infraction — collision with a pedestrian 0.50, with a
vehicle 0.60 (cyclists ride vehicles in CARLA, so 0.60), with the static layout 0.65,
running a red light 0.70 — and of ``1 - p / 100``, p the share (%) of the route's metres
advanced outside the drivable lanes or against the lane's direction (``OutsideRouteLanes``
of the leaderboard: those metres still count towards completion). A route ends when it is
completed, when the ego is blocked (slower than ``BLOCKED_MPS`` for ``BLOCKED_S``, time
waiting at a red light excepted), when it deviates from the route by more than
``ROUTE_DEVIATION_M``, or at its time limit (``SECONDS_PER_M`` per metre of route plus
``TIMEOUT_BASE_S``, or twice the logged expert's time on it where that is longer); those end the route without a coefficient of their own. A route is a
*success* when it is completed with no infraction of any kind (Bench2Drive). Where SUMO
differs from CARLA (no static meshes, no trigger volumes), the geometry is rebuilt from the
network: see the module's functions.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from enum import StrEnum

import numpy as np

PENALTY = {
    "collision_pedestrian": 0.50,
    "collision_vehicle": 0.60,
    "collision_cyclist": 0.60,
    "collision_layout": 0.65,
    "red_light": 0.70,
}
# Events that cost no coefficient of their own: their metres cost ``1 - p / 100``.
DISTANCE_EVENTS = ("outside_lanes", "wrong_way")


class Ending(StrEnum):
    """How a route ended; the value is what the closed-loop records hold."""

    COMPLETED = "completed"
    BLOCKED = "blocked"
    ROUTE_DEVIATION = "route_deviation"
    TIMEOUT = "timeout"


BLOCKED_S = 60.0  # Bench2Drive (the leaderboard: 180 s)
BLOCKED_MPS = 0.1  # slower than this is standing still (ActorBlockedTest)
ROUTE_DEVIATION_M = 30.0
COMPLETION_MARGIN_M = 3.0  # within this of the route's end counts as completed
SECONDS_PER_M = 0.8  # the route's time limit per metre (leaderboard 1.0's route timeout)
TIMEOUT_BASE_S = 5.0
OUTSIDE_LANE_M = 0.5  # beyond a drivable lane's edge by more than this is outside the lanes
LAYOUT_M = 3.5  # ... and by more than this, into the static layout (curb, buildings)
WRONG_WAY_DEG = 120.0  # heading this far from every lane under the ego: against traffic
COLLISION_REPEAT_S = 5.0  # the same road user counts again after this long (MAX_ID_TIME)
COLLISION_RADIUS_M = 5.0  # no new collision until the ego is this far from the last one
COLLISION_MIN_MPS = 0.1  # a standing ego that is hit commits no infraction
RED_LIGHT_RADIUS_M = 15.0  # lights whose stop line is this close are checked
STOP_LINE_LANE_WIDTHS = 0.6  # the stop line reaches this many lane widths from each lane's centre


@dataclass(frozen=True)
class Infraction:
    kind: str
    time_s: float
    x: float
    y: float
    other: str = ""  # the other road user's simulator id, for collisions

    def to_dict(self) -> dict:
        return asdict(self)


def box_corners(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    """The four corners of an oriented box centred at (x, y)."""
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = length / 2.0, width / 2.0
    local = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals (corners in order)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for ex, ey in edges:
            axis = np.array([-ey, ex])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def penalty(infractions: list[Infraction], outside_pct: float = 0.0) -> float:
    """The product of the infractions' coefficients and of ``1 - outside_pct / 100``."""
    out = 1.0 - min(max(outside_pct, 0.0), 100.0) / 100.0
    for inf in infractions:
        out *= PENALTY.get(inf.kind, 1.0)
    return out


def driving_score(
    completion: float, infractions: list[Infraction], outside_pct: float = 0.0
) -> float:
    """Route completion (0..100) times the infraction penalty."""
    return completion * penalty(infractions, outside_pct)


def route_time_limit(length_m: float) -> float:
    """Seconds a route of ``length_m`` metres may take before it times out."""
    return SECONDS_PER_M * length_m + TIMEOUT_BASE_S


def crossed_stop_line(
    prev: tuple[float, float],
    now: tuple[float, float],
    stop: tuple[float, float],
    yaw: float,
    lateral: tuple[float, float],
) -> bool:
    """Whether a point moved from before a stop line to on or past it: the line through
    ``stop`` across the lane direction ``yaw``, from ``lateral[0]`` to ``lateral[1]``
    metres to the left of ``stop``."""
    d = np.array([math.cos(yaw), math.sin(yaw)])
    n = np.array([-d[1], d[0]])
    a, b = np.subtract(prev, stop), np.subtract(now, stop)
    if not (a @ d < 0.0 <= b @ d):
        return False
    return lateral[0] <= b @ n <= lateral[1]
