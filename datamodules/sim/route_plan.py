"""The ego's map route as LMDrive's route planners see it.

The dense plan is the centre line of the lanes the ego's route uses (junction connections
included, lane changes as short transitions), resampled at 1 m, each point carrying its
RoadOption. Two planners run over it exactly as LMDrive's expert does: one with
min/max distance 4/50 m over the dense plan gives ``command`` and ``future_waypoints``;
one with 7.5/25 m over the plan downsampled to option changes and every 50 m gives the
target point and ``gt_command``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from datamodules.lmdrive.conventions import (
    FUTURE_WAYPOINT_SPACING_M,
    TARGET_MAX_DISTANCE_M,
    TARGET_MIN_DISTANCE_M,
    RoadOption,
)

# A junction's turn option applies this far before its entry (the "set distance").
COMMAND_PRE_JUNCTION_M = 15.0
# A lane change is announced this far before the ego crosses into the new lane ...
LANE_CHANGE_PRE_M = 12.0
# ... and its dense-plan transition from one centre line to the other is this long.
LANE_CHANGE_TRANSITION_M = 10.0
WAYPOINT_PLANNER_DISTANCES = (4.0, 50.0)
DOWNSAMPLE_M = 50.0

DIRECTION_OPTION = {
    "s": RoadOption.STRAIGHT,
    "l": RoadOption.LEFT,
    "L": RoadOption.LEFT,
    "t": RoadOption.LEFT,
    "r": RoadOption.RIGHT,
    "R": RoadOption.RIGHT,
}


@dataclass(frozen=True)
class LaneVisit:
    """A stretch of one lane on the route: ``[start, end]`` metres along the lane."""

    lane_id: str
    start: float
    end: float
    option: RoadOption = RoadOption.LANEFOLLOW


def _cut(shape: np.ndarray, start: float, end: float) -> np.ndarray:
    """The part of a polyline between two arc lengths."""
    seg = np.linalg.norm(np.diff(shape, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    start, end = max(0.0, start), min(float(s[-1]), end)
    if end <= start:
        return np.empty((0, 2))
    inner = shape[(s > start) & (s < end)]
    first = np.array([np.interp(start, s, shape[:, 0]), np.interp(start, s, shape[:, 1])])
    last = np.array([np.interp(end, s, shape[:, 0]), np.interp(end, s, shape[:, 1])])
    return np.vstack([first, inner, last])


def resample(points: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` metres along a polyline, and the source segment index of each."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    ts = np.arange(0.0, s[-1] + 1e-9, spacing)
    xs = np.interp(ts, s, points[:, 0])
    ys = np.interp(ts, s, points[:, 1])
    idx = np.clip(np.searchsorted(s, ts, side="right") - 1, 0, len(points) - 2)
    return np.stack([xs, ys], axis=-1), idx


@dataclass
class DensePlan:
    """The 1 m route points (SUMO network coordinates) and their RoadOption."""

    points: np.ndarray
    options: np.ndarray

    @property
    def length(self) -> float:
        return float(len(self.points) - 1) * FUTURE_WAYPOINT_SPACING_M


def build_dense_plan(visits: list[LaneVisit], lane_shapes: dict[str, np.ndarray]) -> DensePlan:
    """Join the lane stretches into one 1 m plan with per-point options.

    Consecutive stretches on different lanes of the same edge are a lane change: the plan
    moves across over ``LANE_CHANGE_TRANSITION_M`` (the stretches are already cut to leave
    that gap) and the points from ``LANE_CHANGE_PRE_M`` before the crossing through the
    transition carry CHANGELANELEFT/RIGHT, marked by the caller in ``LaneVisit.option``.
    """
    pieces, piece_opts = [], []
    for visit in visits:
        part = _cut(lane_shapes[visit.lane_id], visit.start, visit.end)
        if len(part) == 0:
            continue
        if pieces and np.linalg.norm(pieces[-1][-1] - part[0]) < 1e-6:
            part = part[1:]
            if len(part) == 0:
                continue
        pieces.append(part)
        piece_opts.append(np.full(len(part), int(visit.option)))
    points = np.vstack(pieces)
    opts = np.concatenate(piece_opts)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-6])
    points, opts = points[keep], opts[keep]
    dense, seg_idx = resample(points, FUTURE_WAYPOINT_SPACING_M)
    # A resampled point takes the option of the source segment it lies on (its end vertex).
    options = opts[np.minimum(seg_idx + 1, len(opts) - 1)]
    return DensePlan(dense, _spread_options(options))


def _spread_options(options: np.ndarray) -> np.ndarray:
    """Extend junction options ``COMMAND_PRE_JUNCTION_M`` back over the preceding lane-follow points,
    and lane-change options ``LANE_CHANGE_PRE_M`` back."""
    out = options.copy()
    n = len(options)
    turn = {int(RoadOption.LEFT), int(RoadOption.RIGHT), int(RoadOption.STRAIGHT)}
    change = {int(RoadOption.CHANGELANELEFT), int(RoadOption.CHANGELANERIGHT)}
    for i in range(1, n):
        cur, prev = int(options[i]), int(options[i - 1])
        if cur != prev and (cur in turn or cur in change):
            back = COMMAND_PRE_JUNCTION_M if cur in turn else LANE_CHANGE_PRE_M
            j = i - 1
            lo = max(0, i - round(back / FUTURE_WAYPOINT_SPACING_M))
            while j >= lo and int(out[j]) == int(RoadOption.LANEFOLLOW):
                out[j] = cur
                j -= 1
    return out


def downsample(plan: DensePlan, every_m: float = DOWNSAMPLE_M) -> list[int]:
    """Indices kept by the leaderboard's ``downsample_route``: option changes, every
    ``every_m`` metres, and the last point."""
    keep, dist = [], 0.0
    for i in range(len(plan.points)):
        if i == 0 or i == len(plan.points) - 1:
            keep.append(i)
            dist = 0.0
            continue
        dist += float(np.linalg.norm(plan.points[i] - plan.points[i - 1]))
        if (
            plan.options[i] != plan.options[i - 1]
            or plan.options[i] != plan.options[i + 1]
            or dist > every_m
        ):
            keep.append(i)
            dist = 0.0
    return keep


class RoutePlanner:
    """LMDrive's RoutePlanner over a list of plan nodes (indices into a dense plan).

    Each step pops the nodes up to the farthest one within ``min_distance`` of the ego
    (looking no farther than ``max_distance`` along the route), keeping at least two.
    """

    def __init__(
        self, nodes: list[int], points: np.ndarray, min_distance: float, max_distance: float
    ):
        self.route: deque[int] = deque(nodes)
        self.points = points
        self.min_distance = min_distance
        self.max_distance = max_distance

    def run_step(self, position: np.ndarray) -> deque[int]:
        if len(self.route) <= 2:
            return self.route
        to_pop, farthest, cumulative = 0, -np.inf, 0.0
        route = list(self.route)
        for i in range(1, len(route)):
            if cumulative > self.max_distance:
                break
            cumulative += float(np.linalg.norm(self.points[route[i]] - self.points[route[i - 1]]))
            distance = float(np.linalg.norm(self.points[route[i]] - position))
            if distance <= self.min_distance and distance > farthest:
                farthest, to_pop = distance, i
        for _ in range(to_pop):
            if len(self.route) > 2:
                self.route.popleft()
        return self.route


@dataclass(frozen=True)
class PlanStep:
    """What the planners give for one frame (points in SUMO network coordinates)."""

    command: RoadOption
    gt_command: RoadOption
    target: np.ndarray
    near_node: np.ndarray
    future: np.ndarray
    future_options: np.ndarray


class ExpertPlanners:
    """Both of LMDrive's planners over one dense plan."""

    def __init__(self, plan: DensePlan, future_count: int = 50):
        self.plan = plan
        self.future_count = future_count
        self.waypoints = RoutePlanner(
            list(range(len(plan.points))), plan.points, *WAYPOINT_PLANNER_DISTANCES
        )
        self.commands = RoutePlanner(
            downsample(plan), plan.points, TARGET_MIN_DISTANCE_M, TARGET_MAX_DISTANCE_M
        )

    def step(self, position: np.ndarray) -> PlanStep:
        wp = list(self.waypoints.run_step(position))
        cmd = list(self.commands.run_step(position))
        near = wp[1] if len(wp) > 1 else wp[0]
        far = cmd[1] if len(cmd) > 1 else cmd[0]
        future = wp[: self.future_count]
        return PlanStep(
            command=RoadOption(int(self.plan.options[near])),
            gt_command=RoadOption(int(self.plan.options[cmd[0]])),
            target=self.plan.points[far],
            near_node=self.plan.points[near],
            future=self.plan.points[future],
            future_options=self.plan.options[future],
        )
