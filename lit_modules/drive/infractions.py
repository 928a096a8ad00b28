"""Infractions and scores as the CARLA leaderboard (1.0) defines them.

Driving score of a route = route completion (%) x infraction penalty, the penalty being
the product of one coefficient per infraction: collision with a pedestrian 0.50, with a
vehicle 0.60 (cyclists ride vehicles in CARLA, so 0.60), with the static layout 0.65,
running a red light 0.70 (leaderboard.autoagents / ``RouteScenario`` coefficients). Route
completion does not count the distance driven off the road. A route ends when it is
completed, when the ego is blocked (no progress for ``BLOCKED_S``), when it deviates from
the route by more than ``ROUTE_DEVIATION_M``, or at the time limit; those end the route
without a coefficient of their own.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

PENALTY = {
    "collision_pedestrian": 0.50,
    "collision_vehicle": 0.60,
    "collision_cyclist": 0.60,
    "collision_layout": 0.65,
    "red_light": 0.70,
}
ENDINGS = ("completed", "blocked", "route_deviation", "timeout")
BLOCKED_S = 30.0
BLOCKED_PROGRESS_M = 0.5  # less progress than this over BLOCKED_S is blocked
ROUTE_DEVIATION_M = 30.0
COMPLETION_MARGIN_M = 3.0  # within this of the route's end counts as completed
OFF_ROAD_M = 1.0  # beyond a drivable lane's edge by more than this is off the road
LAYOUT_M = 3.5  # ... and by more than this, into the static layout (curb, buildings)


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


def penalty(infractions: list[Infraction]) -> float:
    out = 1.0
    for inf in infractions:
        out *= PENALTY.get(inf.kind, 1.0)
    return out


def driving_score(completion: float, infractions: list[Infraction]) -> float:
    """Route completion (0..100) times the infraction penalty."""
    return completion * penalty(infractions)
