"""A PDM-style score on every open-loop test sample (NAVSIM's PDMS and EPDMS).

Each sample's predicted waypoints are unrolled non-reactively over their 3 s at 10 Hz: the
ego follows the predicted path exactly (positions interpolated in time between the 0.5 s
waypoints, heading along the path), while every other road user replays its logged future
from the route's ``actors_data``. The logged expert's own future (the sample's target) is
unrolled the same way, as NAVSIM's human reference. On those poses, with the simulator's
lane map, stop lines and logged light states:

- **NC** no at-fault collision (nuPlan's classification: a moving ego hitting a stopped
  road user, or one with its front, or at the side while between lanes or off them; a
  road user hit from behind is not the ego's fault), 0 or 1 — the simulator has no static
  objects, NAVSIM's 0.5;
- **DAC** drivable-area compliance: no box corner beyond the drivable lanes by more than
  ``OUTSIDE_LANE_M``;
- **DDC** driving-direction compliance: the metres driven against traffic in any 1 s,
  under 2 m → 1, under 6 m → 0.5, else 0;
- **TLC** traffic-light compliance: the front does not cross the stop line of a light that
  is red at that moment;
- **TTC** time to collision within bound: the ego's box pushed ahead at constant speed for
  0, 0.3, 0.6 and 0.9 s meets no road user ahead of it (or, in a junction or between lanes,
  none not behind it);
- **EP** ego progress along the route against the larger of its own and the expert's
  (each counted only while its multipliers are all 1), 1 when that is under 5 m;
- **LK** lane keeping: never more than 0.5 m from the route's lane centre for 2 s running
  outside junctions;
- **C** comfort of the plan and **HC** history comfort (the plan continuing the logged last
  0.5 s): nuPlan's bounds on acceleration, jerk, yaw rate and yaw acceleration.

``PDMS = NC·DAC·(5·TTC + 5·EP + 2·C) / 12`` and
``EPDMS = NC·DAC·DDC·TLC·(5·EP + 5·TTC + 2·LK + 2·HC) / 14``, where in EPDMS a metric the
logged expert itself fails counts 1 (NAVSIM's false-positive filter). Where this differs
from NAVSIM: the horizon is the models' 3 s (NAVSIM: 4 s), the path is followed exactly
(NAVSIM tracks it with an LQR controller; the project's PID brakes bang-bang and would make
every stop uncomfortable), derivatives for comfort are taken between 0.5 s waypoints
(nuPlan: Savitzky-Golay over 0.1 s states), and angles are measured from the ego's centre
(nuPlan: the rear axle). Only routes made by the embedded simulator carry a lane map.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datamodules.constants import WAYPOINT_STEP_S, T
from datamodules.errors import DataError, command
from datamodules.lmdrive.conventions import LightState, gps_to_world
from lit_modules.drive.episode import LaneMap, StopLine
from lit_modules.drive.infractions import (
    OUTSIDE_LANE_M,
    RED_LIGHT_RADIUS_M,
    box_corners,
    boxes_overlap,
    crossed_stop_line,
)
from lit_modules.records import SCORES_SUFFIX

STEP_S = 0.1  # the unrolled poses' spacing (the logs' frame rate)
HORIZON_STEPS = round(T * WAYPOINT_STEP_S / STEP_S)  # 30 steps, 3 s
# NAVSIM's weights and thresholds (navsim/planning/script/config/pdm_scoring).
PDMS_WEIGHTS = {"ttc": 5.0, "ep": 5.0, "c": 2.0}
EPDMS_WEIGHTS = {"ep": 5.0, "ttc": 5.0, "lk": 2.0, "hc": 2.0}
EPDMS_MULTIPLIERS = ("nc", "dac", "ddc", "tlc")
STOPPED_MPS = 5e-2  # a road user or ego slower than this stands (nuPlan)
TTC_STOPPED_MPS = 5e-3  # an ego slower than this cannot be heading into anything (NAVSIM)
TTC_OFFSETS = (0, 3, 6, 9)  # steps ahead the box is pushed at constant speed (1 s window)
AHEAD_DEG, BEHIND_DEG = 30.0, 150.0  # nuPlan's ahead/behind angle tolerances
PROGRESS_MIN_M = 5.0  # below this much progress for anyone, EP is 1
DDC_WINDOW_STEPS = 10  # 1 s
DDC_COMPLIANT_M, DDC_VIOLATION_M = 2.0, 6.0
LK_DEVIATION_M, LK_STEPS = 0.5, 20  # 2 s
# nuPlan's comfort bounds (ego_is_comfortable).
MIN_LON_ACCEL, MAX_LON_ACCEL = -4.05, 2.40  # m/s^2
MAX_ABS_LAT_ACCEL = 4.89  # m/s^2
MAX_ABS_JERK = 8.37  # m/s^3
MAX_ABS_LON_JERK = 4.13  # m/s^3
MAX_ABS_YAW_RATE = 0.95  # rad/s
MAX_ABS_YAW_ACCEL = 1.93  # rad/s^2
NEAR_M = 10.0  # lane segments this close to the unrolled centres are the local map
STILL_M = 0.1  # a waypoint step shorter than this keeps the previous heading
METRICS = ("nc", "dac", "ddc", "tlc", "ttc", "ep", "c", "lk", "hc")


@dataclass(frozen=True)
class RoadUsers:
    """The road users of one logged frame (SUMO frame: x east, y north, yaw from east)."""

    ids: np.ndarray  # [n] actor uids
    xy: np.ndarray  # [n, 2]
    yaw: np.ndarray  # [n]
    length: np.ndarray  # [n]
    width: np.ndarray  # [n]
    speed: np.ndarray  # [n]


@dataclass(frozen=True)
class RouteLog:
    """A logged route in the SUMO frame, frame by frame."""

    ego: np.ndarray  # [F, 3] centre x, y and yaw
    speed: np.ndarray  # [F]
    route_ahead: list[np.ndarray]  # the dense route plan ahead of each frame, [50, 2]
    users: list[RoadUsers]
    lights: list[dict[int, int]]  # light head uid -> LightState
    ego_size: tuple[float, float]  # length, width


@dataclass(frozen=True)
class Unrolled:
    """Poses every ``STEP_S`` from the sample's frame on: [HORIZON_STEPS + 1] each."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray


def _world_to_sumo(x: float, y: float) -> tuple[float, float]:
    return float(x), -float(y)


def _users(rows: dict, ego_id: str) -> RoadUsers:
    keep = [(k, v) for k, v in rows.items() if v.get("tpe") in (0, 1) and k != ego_id]
    if not keep:
        empty = np.zeros(0)
        return RoadUsers(empty.astype(int), np.zeros((0, 2)), empty, empty, empty, empty)
    return RoadUsers(
        ids=np.array([int(k) for k, _ in keep]),
        xy=np.array([_world_to_sumo(*v["loc"][:2]) for _, v in keep]),
        yaw=np.array([math.atan2(-v["ori"][1], v["ori"][0]) for _, v in keep]),
        length=np.array([2.0 * v["box"][0] for _, v in keep]),
        width=np.array([2.0 * v["box"][1] for _, v in keep]),
        speed=np.array([math.hypot(v["vel"][0], v["vel"][1]) for _, v in keep]),
    )


def load_route_log(route: Path) -> RouteLog:
    """A simulator-made route's log, by path when a file is unreadable."""
    route = Path(route)
    try:
        meta = json.loads((route / "meta.json").read_text())
        sizes = json.loads((route / "sim_actors.json").read_text())
        ego_id = str(meta["ego_id"])
        measurements = sorted((route / "measurements").glob("*.json"))
        ego, speed, ahead, users, lights = [], [], [], [], []
        for path in measurements:
            m = json.loads(path.read_text())
            rows = json.loads((route / "actors_data" / path.name).read_text())
            far = route / "actors_far" / path.name
            if far.exists():
                rows = {**json.loads(far.read_text()), **rows}
            x, y = _world_to_sumo(m["x"], m["y"])
            ego.append((x, y, math.pi / 2.0 - float(m["theta"])))
            speed.append(float(m["speed"]))
            gps = np.asarray(m["future_waypoints"], dtype=np.float64)[:, :2]
            wx, wy = gps_to_world(gps[:, 0], gps[:, 1])
            ahead.append(np.concatenate([[[x, y]], np.stack([wx, -wy], axis=1)]))
            users.append(_users(rows, ego_id))
            lights.append({int(k): int(v["sta"]) for k, v in rows.items() if v.get("tpe") == 2})
    except (OSError, KeyError, ValueError, IndexError) as exc:
        raise DataError(
            f"{route}: unreadable for the PDM score ({exc!r})",
            "regenerate the route with python -m datamodules.sim generate",
            route,
        ) from None
    ego_size = (float(sizes[ego_id]["length"]), float(sizes[ego_id]["width"]))
    return RouteLog(np.array(ego), np.array(speed), ahead, users, lights, ego_size)


def unroll(plan: np.ndarray, pose: np.ndarray, speed: float) -> Unrolled:
    """Poses along ``plan`` (ego-frame waypoints, 0.5 s apart) every ``STEP_S``: positions
    interpolated in time from the ego's, heading along each waypoint step (kept through
    steps shorter than ``STILL_M``), speed that step's length over its time."""
    pts = np.concatenate([np.zeros((1, 2)), np.asarray(plan, dtype=np.float64).reshape(T, 2)])
    steps = np.diff(pts, axis=0)
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    headings = np.zeros(T)
    last = 0.0
    for j in range(T):
        if lengths[j] >= STILL_M:
            last = math.atan2(steps[j, 1], steps[j, 0])
        headings[j] = last
    t = np.arange(HORIZON_STEPS + 1) * STEP_S
    knots = np.arange(T + 1) * WAYPOINT_STEP_S
    local = np.stack([np.interp(t, knots, pts[:, 0]), np.interp(t, knots, pts[:, 1])], axis=1)
    seg = np.clip(np.ceil(t / WAYPOINT_STEP_S - 1e-9).astype(int) - 1, 0, T - 1)
    yaw_local = np.where(t == 0, 0.0, headings[seg])
    v = np.where(t == 0, speed, lengths[seg] / WAYPOINT_STEP_S)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x = pose[0] + c * local[:, 0] - s * local[:, 1]
    y = pose[1] + s * local[:, 0] + c * local[:, 1]
    return Unrolled(x, y, pose[2] + yaw_local, v)


def comfortable(plan: np.ndarray, before: np.ndarray | None = None) -> bool:
    """nuPlan's comfort bounds on the waypoint path (ego frame, 0.5 s apart), derivatives
    between waypoints; ``before``, the ego's logged position 0.5 s ago, adds the step
    into the plan (history comfort)."""
    pts = np.concatenate([np.zeros((1, 2)), np.asarray(plan, dtype=np.float64).reshape(T, 2)])
    if before is not None:
        pts = np.concatenate([np.asarray(before, dtype=np.float64).reshape(1, 2), pts])
    vel = np.diff(pts, axis=0) / WAYPOINT_STEP_S
    speed = np.hypot(vel[:, 0], vel[:, 1])
    heading = np.zeros(len(vel))
    last = 0.0
    for j, (vx, vy) in enumerate(vel):
        if speed[j] * WAYPOINT_STEP_S >= STILL_M:
            last = math.atan2(vy, vx)
        heading[j] = last
    accel = np.diff(vel, axis=0) / WAYPOINT_STEP_S
    lon = np.diff(speed) / WAYPOINT_STEP_S
    yaw_rate = np.diff(np.unwrap(heading)) / WAYPOINT_STEP_S
    lat = (speed[1:] + speed[:-1]) / 2.0 * yaw_rate
    jerk = np.diff(accel, axis=0) / WAYPOINT_STEP_S
    checks = (
        np.all((lon >= MIN_LON_ACCEL) & (lon <= MAX_LON_ACCEL)),
        np.all(np.abs(lat) <= MAX_ABS_LAT_ACCEL),
        np.all(np.hypot(jerk[:, 0], jerk[:, 1]) <= MAX_ABS_JERK),
        np.all(np.abs(np.diff(lon) / WAYPOINT_STEP_S) <= MAX_ABS_LON_JERK),
        np.all(np.abs(yaw_rate) <= MAX_ABS_YAW_RATE),
        np.all(np.abs(np.diff(yaw_rate) / WAYPOINT_STEP_S) <= MAX_ABS_YAW_ACCEL),
    )
    return bool(all(checks))


def _bearing_off(pose_x, pose_y, pose_yaw, other: np.ndarray) -> float:
    """Degrees between the ego's heading and the direction to ``other``."""
    to = math.atan2(other[1] - pose_y, other[0] - pose_x)
    return abs(math.degrees((to - pose_yaw + math.pi) % (2 * math.pi) - math.pi))


def _along(polyline: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length of each point's projection onto the polyline, and its distance to it."""
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    len2 = np.maximum((ab**2).sum(1), 1e-9)
    arc = np.concatenate([[0.0], np.cumsum(np.sqrt(len2))])
    p = np.asarray(points, dtype=np.float64)[:, None, :]
    t = np.clip(((p - a) * ab).sum(-1) / len2, 0.0, 1.0)
    d = np.linalg.norm(a + t[..., None] * ab - p, axis=-1)
    best = d.argmin(axis=1)
    rows = np.arange(len(points))
    return arc[best] + t[rows, best] * np.sqrt(len2[best]), d[rows, best]


class Scorer:
    """Scores unrolled poses of one route against its log, lane map and stop lines."""

    def __init__(self, log: RouteLog, lanes: LaneMap, stop_lines: list[StopLine]):
        self.log, self.lanes, self.stop_lines = log, lanes, stop_lines
        self.human: dict[int, dict[str, float]] = {}  # the expert's metrics per frame
        self.length, self.width = log.ego_size
        self.reach = math.hypot(self.length, self.width) / 2.0

    def _users_at(self, frame: int) -> RoadUsers:
        return self.log.users[min(frame, len(self.log.users) - 1)]

    def _hits(self, cx: float, cy: float, yaw: float, frame: int) -> list[int]:
        """Indices of the road users at ``frame`` whose box overlaps the ego's box centred
        at (cx, cy) with heading ``yaw``."""
        users = self._users_at(frame)
        if not len(users.ids):
            return []
        reach = self.reach + np.hypot(users.length, users.width) / 2.0
        near = np.flatnonzero(np.hypot(users.xy[:, 0] - cx, users.xy[:, 1] - cy) < reach)
        if not len(near):
            return []
        box = box_corners(cx, cy, yaw, self.length, self.width)
        return [
            int(i)
            for i in near
            if boxes_overlap(
                box,
                box_corners(*users.xy[i], users.yaw[i], users.length[i], users.width[i]),
            )
        ]

    def _areas(self, u: Unrolled, lanes: LaneMap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per pose: a box corner beyond the drivable lanes, the box not within one lane
        (between lanes or off them), the centre in a junction."""
        corners = np.stack(
            [
                box_corners(u.x[k], u.y[k], u.yaw[k], self.length, self.width)
                for k in range(len(u.x))
            ]
        )
        beyond = lanes.beyond_many(corners.reshape(-1, 2))
        nearest = beyond.min(axis=1) if beyond.shape[1] else np.full(len(beyond), np.inf)
        off = (nearest > OUTSIDE_LANE_M).reshape(len(u.x), 4).any(axis=1)
        spread = ~lanes.within_one_lane(beyond.reshape(len(u.x), 4, -1) <= 0.0)
        junction = lanes.in_junction(np.stack([u.x, u.y], axis=1))
        return off, spread | off, junction

    def metrics(self, u: Unrolled, frame: int) -> dict[str, float]:
        """Every metric but EP (which needs the other trajectory) and the comfort terms,
        with the raw progress (m) along the route."""
        centres = np.stack([u.x, u.y], axis=1)
        lanes = self.lanes.near(centres, NEAR_M)
        off, spread, junction = self._areas(u, lanes)
        nc, excluded = self._no_at_fault_collision(u, frame, spread)
        ttc = self._ttc(u, frame, spread | junction, excluded)
        ahead = self.log.route_ahead[min(frame, len(self.log.route_ahead) - 1)]
        along, lateral = _along(ahead, np.stack([u.x, u.y], axis=1))
        return {
            "nc": nc,
            "dac": 0.0 if off.any() else 1.0,
            "ddc": _ddc(u, lanes),
            "tlc": self._tlc(u, frame),
            "ttc": ttc,
            "lk": _lane_keeping(lateral, junction),
            "progress": float(max(0.0, along[-1] - along[0])),
        }

    def _no_at_fault_collision(self, u: Unrolled, frame: int, spread: np.ndarray):
        """0 at the first at-fault collision; the users hit at the start or not at fault
        are left out of later checks (and of TTC)."""
        users0 = self._users_at(frame)
        excluded = {int(users0.ids[i]) for i in self._hits(u.x[0], u.y[0], u.yaw[0], frame)}
        score = 1.0
        for k in range(len(u.x)):
            users = self._users_at(frame + k)
            for i in self._hits(u.x[k], u.y[k], u.yaw[k], frame + k):
                uid = int(users.ids[i])
                if uid in excluded:
                    continue
                if u.speed[k] <= STOPPED_MPS:
                    excluded.add(uid)  # a standing ego is hit: not its fault
                    continue
                if users.speed[i] < STOPPED_MPS or self._front_hit(u, k, users, i):
                    score = 0.0
                elif _bearing_off(u.x[k], u.y[k], u.yaw[k], users.xy[i]) > BEHIND_DEG:
                    excluded.add(uid)  # hit from behind
                elif spread[k]:
                    score = 0.0
                else:
                    excluded.add(uid)
        return score, excluded

    def _front_hit(self, u: Unrolled, k: int, users: RoadUsers, i: int) -> bool:
        """The user's box meets the ego's front bumper (a 0.2 m strip at its front)."""
        if _bearing_off(u.x[k], u.y[k], u.yaw[k], users.xy[i]) > BEHIND_DEG:
            return False
        c, s = math.cos(u.yaw[k]), math.sin(u.yaw[k])
        fx, fy = u.x[k] + c * (self.length / 2.0 - 0.1), u.y[k] + s * (self.length / 2.0 - 0.1)
        strip = box_corners(fx, fy, u.yaw[k], 0.2, self.width)
        theirs = box_corners(*users.xy[i], users.yaw[i], users.length[i], users.width[i])
        return boxes_overlap(strip, theirs)

    def _ttc(self, u: Unrolled, frame: int, loose: np.ndarray, excluded: set[int]) -> float:
        """0 when the box pushed ahead at constant speed meets a road user ahead (or, in a
        junction or between lanes, one not behind) within 1 s."""
        seen = set(excluded)
        for k in range(len(u.x) - max(TTC_OFFSETS)):
            if u.speed[k] < TTC_STOPPED_MPS:
                continue
            c, s = math.cos(u.yaw[k]), math.sin(u.yaw[k])
            for dk in TTC_OFFSETS:
                shift = u.speed[k] * dk * STEP_S
                cx, cy = u.x[k] + c * shift, u.y[k] + s * shift
                users = self._users_at(frame + k + dk)
                for i in self._hits(cx, cy, u.yaw[k], frame + k + dk):
                    uid = int(users.ids[i])
                    if uid in seen:
                        continue
                    off = _bearing_off(u.x[k], u.y[k], u.yaw[k], users.xy[i])
                    if off < AHEAD_DEG or (loose[k] and off <= BEHIND_DEG):
                        return 0.0
                    seen.add(uid)
        return 1.0

    def _tlc(self, u: Unrolled, frame: int) -> float:
        """0 when the front crosses, heading along the approach, the stop line of a light
        that is red at that moment."""
        c, s = np.cos(u.yaw), np.sin(u.yaw)
        fx, fy = u.x + c * self.length / 2.0, u.y + s * self.length / 2.0
        lines = [
            line
            for line in self.stop_lines
            if np.hypot(fx - line.stop[0], fy - line.stop[1]).min() <= RED_LIGHT_RADIUS_M
        ]
        for k in range(1, len(u.x)):
            states = self.log.lights[min(frame + k, len(self.log.lights) - 1)]
            for line in lines:
                if states.get(line.head) != LightState.RED:
                    continue
                if math.dist(line.stop, (fx[k], fy[k])) > RED_LIGHT_RADIUS_M:
                    continue
                if math.cos(u.yaw[k] - line.yaw) <= 0.0:
                    continue
                if crossed_stop_line(
                    (fx[k - 1], fy[k - 1]), (fx[k], fy[k]), line.stop, line.yaw, line.lateral
                ):
                    return 0.0
        return 1.0


def _ddc(u: Unrolled, lanes: LaneMap) -> float:
    """Metres against traffic within any 1 s: < 2 m → 1, < 6 m → 0.5, else 0."""
    step = np.concatenate([[0.0], np.hypot(np.diff(u.x), np.diff(u.y))])
    against = lanes.against_traffic_many(np.stack([u.x, u.y], axis=1), u.yaw)
    oncoming = np.where(against, step, 0.0)
    window = max(oncoming[max(0, k - DDC_WINDOW_STEPS) : k + 1].sum() for k in range(len(step)))
    if window < DDC_COMPLIANT_M:
        return 1.0
    return 0.5 if window < DDC_VIOLATION_M else 0.0


def _lane_keeping(lateral: np.ndarray, junction: np.ndarray) -> float:
    """0 when the centre stays more than ``LK_DEVIATION_M`` off the route's lane centre for
    ``LK_STEPS`` poses running, junctions interrupting the count."""
    run = 0
    for d, j in zip(lateral, junction, strict=True):
        run = 0 if j or d <= LK_DEVIATION_M else run + 1
        if run >= LK_STEPS:
            return 0.0
    return 1.0


def _progress_score(mine: float, mine_ok: bool, other: float, other_ok: bool) -> float:
    """EP: progress over the best of the compliant ones (1 when that is under 5 m)."""
    norm = max(mine * mine_ok, other * other_ok)
    return float(np.clip(mine / norm, 0.0, 1.0)) if norm > PROGRESS_MIN_M else 1.0


def pdms(m: dict[str, float]) -> float:
    weighted = sum(w * m[k] for k, w in PDMS_WEIGHTS.items()) / sum(PDMS_WEIGHTS.values())
    return m["nc"] * m["dac"] * weighted


def epdms(agent: dict[str, float], human: dict[str, float]) -> float:
    """EPDMS with NAVSIM's filter: a metric the human fails counts 1 for the agent."""
    f = {k: 1.0 if human[k] == 0.0 else agent[k] for k in (*EPDMS_MULTIPLIERS, *EPDMS_WEIGHTS)}
    weighted = sum(w * f[k] for k, w in EPDMS_WEIGHTS.items()) / sum(EPDMS_WEIGHTS.values())
    return float(np.prod([f[k] for k in EPDMS_MULTIPLIERS]) * weighted)


def logged_plan(log: RouteLog, frame: int) -> np.ndarray:
    """The logged expert's waypoints from ``frame`` (ego frame, 0.5 s apart): a sample's
    target."""
    stride = round(WAYPOINT_STEP_S / STEP_S)
    idx = np.minimum(frame + stride * np.arange(1, T + 1), len(log.ego) - 1)
    return _to_ego(log.ego[idx, :2], log.ego[frame])


def _to_ego(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = np.asarray(points, dtype=np.float64).reshape(-1, 2) - pose[:2]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


def plan_metrics(scorer: Scorer, frame: int, plan: np.ndarray) -> dict[str, float]:
    """Every metric but EP of one plan from ``frame``, with its raw progress."""
    log = scorer.log
    pose = log.ego[frame]
    m = scorer.metrics(unroll(plan, pose, float(log.speed[frame])), frame)
    back = frame - round(WAYPOINT_STEP_S / STEP_S)
    m["c"] = float(comfortable(plan))
    m["hc"] = float(comfortable(plan, _to_ego(log.ego[back, :2], pose) if back >= 0 else None))
    return m


def score_sample(scorer: Scorer, frame: int, pred: np.ndarray, target: np.ndarray) -> dict:
    """Every metric, PDMS and EPDMS of one sample's prediction (and the expert's PDMS);
    the expert's metrics are kept per frame for the route's other records."""
    a = plan_metrics(scorer, frame, pred)
    if frame not in scorer.human:
        scorer.human[frame] = plan_metrics(scorer, frame, target)
    h = dict(scorer.human[frame])
    a_ok, h_ok = (all(m[k] == 1.0 for k in EPDMS_MULTIPLIERS) for m in (a, h))
    a["ep"] = _progress_score(a["progress"], a_ok, h["progress"], h_ok)
    h["ep"] = _progress_score(h["progress"], h_ok, a["progress"], a_ok)
    return {
        **{k: a[k] for k in METRICS},
        "progress_m": a["progress"],
        "pdms": pdms(a),
        "epdms": epdms(a, h),
        "expert_pdms": pdms(h),
    }


_TOWNS: dict[int, tuple[LaneMap, list[StopLine]]] = {}


def town_geometry(route: Path) -> tuple[LaneMap, list[StopLine]]:
    """The lane map and stop lines of a simulator-made route's town (once per process)."""
    from lit_modules.drive.episode import stop_lines
    from lit_modules.drive.routes import lane_map, town_network

    network = town_network(route)
    if id(network) not in _TOWNS:
        _TOWNS[id(network)] = (lane_map(network), stop_lines(network))
    return _TOWNS[id(network)]


@dataclass(frozen=True)
class RouteJob:
    route: Path
    samples: dict[str, list[dict]]  # records file name -> its rows on this route


def score_route(job: RouteJob) -> dict:
    """Every sample of one route in every records file (in a worker process or here)."""
    lanes, lines = town_geometry(job.route)
    scorer = Scorer(load_route_log(job.route), lanes, lines)
    return {
        "route": job.route.name,
        "rows": {
            name: [
                {
                    "sample_id": r["sample_id"],
                    "route_id": r["route_id"],
                    "frame": r["frame"],
                    **score_sample(scorer, r["frame"], np.array(r["pred"]), np.array(r["target"])),
                }
                for r in rows
            ]
            for name, rows in job.samples.items()
        },
    }


def pdm_path(records: Path) -> Path:
    """Where a records file's PDM scores go: beside it."""
    return records.with_name(records.name.removesuffix(".parquet") + SCORES_SUFFIX)


def score_records(files: list[Path], data: Path, workers: int = 1) -> list[Path]:
    """Score every sample of the records files; each ``<records>.pdm.parquet`` is written
    atomically with the provenance and the source records' name."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from datamodules.files import atomic_write
    from datamodules.parallel import Engine, map_jobs
    from lit_modules.provenance import provenance

    columns = ["sample_id", "route_id", "frame", "pred", "target"]
    by_route: dict[str, dict[str, list[dict]]] = {}
    for path in files:
        for r in pq.read_table(path, columns=columns).to_pylist():
            by_route.setdefault(r["route_id"], {}).setdefault(path.name, []).append(r)
    jobs = [RouteJob(Path(data) / route, samples) for route, samples in sorted(by_route.items())]
    scored: dict[str, list[dict]] = {p.name: [] for p in files}
    for done in map_jobs(score_route, jobs, Engine(workers)):
        if done.get("status") == "failed":
            raise DataError(f"PDM scoring failed: {done['error']}", "see the error", data)
        for name, rows in done["rows"].items():
            scored[name].extend(rows)
    # Derived from the records as the report is: the scorer's own revision is recorded,
    # apart from the training, evaluation and driving provenance publishing checks.
    meta = {"pdm_provenance": json.dumps(provenance()), "horizon_s": str(HORIZON_STEPS * STEP_S)}
    out = []
    for path in files:
        rows = sorted(scored[path.name], key=lambda r: r["sample_id"])
        table = pa.Table.from_pylist(rows).replace_schema_metadata({**meta, "records": path.name})
        target = pdm_path(path)
        atomic_write(target, lambda tmp, table=table: pq.write_table(table, tmp))
        out.append(target)
    return out


@command
def main(argv: list[str] | None = None) -> int:
    """``python -m lit_modules.drive.pdm RECORDS... --data ROOT [--workers N] [--force]``:
    the PDM-style score of every sample of each records file (a file, or a folder's
    ``*_test.parquet``), beside it as ``<records>.pdm.parquet``."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m lit_modules.drive.pdm", description=main.__doc__)
    p.add_argument("records", nargs="+", type=Path)
    p.add_argument("--data", type=Path, required=True, help="the dataset the records are of")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--force", action="store_true", help="score again files already scored")
    args = p.parse_args(argv)
    files = []
    for path in args.records:
        found = sorted(path.glob("*_test.parquet")) if path.is_dir() else [path]
        if not found or not all(f.exists() for f in found):
            raise DataError(f"{path}: no records", "pass records files or their folder", path)
        files += [f for f in found if args.force or not _up_to_date(f)]
    if not files:
        print("every records file is scored already (--force scores them again)")
        return 0
    import pyarrow.parquet as pq

    for out in score_records(files, args.data, args.workers):
        t = pq.read_table(out, columns=["pdms", "epdms"])
        print(
            f"{out.name}: PDMS {np.mean(t['pdms'].to_numpy()):.3f}, "
            f"EPDMS {np.mean(t['epdms'].to_numpy()):.3f} over {t.num_rows} samples"
        )
    return 0


def _up_to_date(records: Path) -> bool:
    out = pdm_path(records)
    return out.exists() and out.stat().st_mtime >= records.stat().st_mtime


if __name__ == "__main__":
    import sys

    sys.exit(main())
