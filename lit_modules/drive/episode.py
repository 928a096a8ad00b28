"""One held-out route driven in closed loop.

The route is re-created from its ``meta.json`` (town, weather, route seed and densities, and
the dataset preset's lengths): the expert episode is first re-run as generation ran it,
which gives the dense route plan and the logged expert's path, and checks that the
simulator reproduces the recorded route. Then SUMO restarts with the same seed and traffic;
the ego departs under SUMO for the frames the model's history needs (as every training
sample starts), and from then on a policy drives: each 0.1 s step the four views are
rendered at the ego pose, the policy predicts waypoints, the waypoint PID turns them into
steer, throttle and brake, a kinematic bicycle model moves the ego, and SUMO places it with
``moveToXY`` (``keepRoute=0``: on the nearest lane of any edge) so that every other road user
reacts to it. Command and target point come from LMDrive's route planners, re-planned from
the ego's actual position.

The ego is never placed off SUMO's network (``keepRoute=2``): libsumo 1.28 then keeps stale
junction state for it, and its pedestrian model dereferences it at the next step and
crashes the process (``MSPModel_Striping::addCrossingVehs``). Where the ego drives beyond
the lanes is scored on its own pose by the lane map, not by SUMO's placement; a pose with
no lane within ``PLACE_MATCH_M`` ends the drive as a route deviation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import libsumo
import numpy as np
from PIL import Image

from datamodules.lmdrive.conventions import LightState, wrap_angle
from datamodules.sim.episode import (
    EGO_ID,
    RED_WAIT_RADIUS_M,
    STEP_S,
    Actor,
    Episode,
    EpisodeRunner,
    Frame,
    TownNetwork,
)
from datamodules.sim.route_plan import ExpertPlanners
from datamodules.sim.weather import Weather
from lit_modules.drive.control import Control, EgoState, WaypointController, bicycle_step
from lit_modules.drive.infractions import (
    BLOCKED_MPS,
    BLOCKED_S,
    COLLISION_MIN_MPS,
    COLLISION_RADIUS_M,
    COLLISION_REPEAT_S,
    COMPLETION_MARGIN_M,
    LAYOUT_M,
    OUTSIDE_LANE_M,
    RED_LIGHT_RADIUS_M,
    ROUTE_DEVIATION_M,
    STOP_LINE_LANE_WIDTHS,
    WRONG_WAY_DEG,
    Infraction,
    box_corners,
    boxes_overlap,
    crossed_stop_line,
    driving_score,
    penalty,
    route_time_limit,
)

PLAN_SEARCH_M = 40  # how far along the plan the ego's progress may jump in one step
PLACE_KEEP_ROUTE = 0  # moveToXY: any edge's nearest lane, never off the network
PLACE_MATCH_M = 100.0  # moveToXY's search radius for that lane (SUMO's default)


@dataclass
class Observation:
    """What a policy sees at one step (the deployable inputs, plus the step's index for
    references that replay the log)."""

    step: int
    time_s: float
    state: EgoState
    command: int
    target_point: np.ndarray  # ego frame, metres
    views: list[Image.Image] | None  # the rig's views, when the policy uses images


class Policy(Protocol):
    name: str
    needs_images: bool

    def reset(self) -> None: ...

    def waypoints(self, obs: Observation) -> np.ndarray:
        """Future waypoints [T, 2] in the ego frame, 0.5 s apart."""
        ...


@dataclass
class RouteResult:
    route: str
    ending: str
    completion: float  # % of the logged expert's distance along the route
    penalty: float
    score: float
    infractions: list[Infraction]
    duration_s: float
    distance_m: float
    outside_lanes_m: float  # route metres advanced outside the lanes or against traffic
    outside_lanes_pct: float  # ... as a share of the route metres advanced
    steps: int
    path: np.ndarray = field(repr=False)  # [steps, 2] ego centres, SUMO frame
    video: list[Image.Image] = field(default_factory=list, repr=False)  # front views

    @property
    def success(self) -> bool:
        """Completed with no infraction of any kind (Bench2Drive's success)."""
        return self.ending == "completed" and not self.infractions


def to_ego(points: np.ndarray, state: EgoState) -> np.ndarray:
    """Points of the SUMO frame in the ego frame of ``state`` (x forward, y left)."""
    d = np.asarray(points, dtype=np.float64) - np.array([state.x, state.y])
    c, s = math.cos(state.yaw), math.sin(state.yaw)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


class LaneMap:
    """Where a point lies among the drivable lanes (all lane segments at once): how far
    beyond the nearest lane's edge, whether it drives against every lane under it, whether
    a box lies within one lane."""

    def __init__(self, network: TownNetwork):
        starts, ends, half, internal, lane = [], [], [], [], []
        for edge in network.net.getEdges(withInternal=True):
            for one in edge.getLanes():
                if not one.allows("passenger"):
                    continue
                shape = network.lane_shapes[one.getID()]
                n = len(shape) - 1
                starts.append(shape[:-1])
                ends.append(shape[1:])
                half.append(np.full(n, one.getWidth() / 2.0))
                internal.append(np.full(n, edge.getID().startswith(":")))
                lane.append(np.full(n, len(lane)))
        self._set(
            np.concatenate(starts),
            np.concatenate(ends),
            np.concatenate(half),
            np.concatenate(internal),
            np.concatenate(lane),
        )

    def _set(self, a, b, half, internal, lane) -> None:
        self.a, self.b, self.half, self.internal, self.lane = a, b, half, internal, lane
        self.ab = self.b - self.a
        self.len2 = np.maximum((self.ab**2).sum(1), 1e-9)
        self.heading = np.arctan2(self.ab[:, 1], self.ab[:, 0])
        # Segments are stored lane by lane: where each lane's run begins.
        self.lane_starts = np.flatnonzero(np.diff(lane, prepend=-1) != 0)

    def near(self, points: np.ndarray, radius: float) -> LaneMap:
        """The lanes' segments within ``radius`` of the points' bounding box (a local map
        for many queries in one place)."""
        lo, hi = np.min(points, axis=0) - radius, np.max(points, axis=0) + radius
        seg_lo, seg_hi = np.minimum(self.a, self.b), np.maximum(self.a, self.b)
        keep = np.all((seg_hi >= lo) & (seg_lo <= hi), axis=1)
        local = object.__new__(LaneMap)
        local._set(
            self.a[keep], self.b[keep], self.half[keep], self.internal[keep], self.lane[keep]
        )
        return local

    def beyond_many(self, points: np.ndarray) -> np.ndarray:
        """[N, segments] metres beyond each segment's lane edge (<= 0 on that lane)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
        t = np.clip(((p - self.a) * self.ab).sum(-1) / self.len2, 0.0, 1.0)
        return np.linalg.norm(self.a + t[..., None] * self.ab - p, axis=-1) - self.half

    def within_one_lane(self, on: np.ndarray) -> np.ndarray:
        """For [..., corners, segments] of "on the segment's lane", whether one lane holds
        every corner."""
        if not on.shape[-1]:
            return np.zeros(on.shape[:-2], dtype=bool)
        per_lane = np.logical_or.reduceat(on, self.lane_starts, axis=-1)
        return per_lane.all(axis=-2).any(axis=-1)

    def in_junction(self, points: np.ndarray) -> np.ndarray:
        """Whether each point lies on a lane inside a junction."""
        return ((self.beyond_many(points) <= 0.0) & self.internal).any(axis=1)

    def outside(self, x: float, y: float) -> float:
        """Metres beyond the edge of the nearest drivable lane (<= 0 on a lane)."""
        beyond = self.beyond_many(np.array([x, y]))[0]
        return float(beyond.min()) if len(beyond) else math.inf

    def against_traffic_many(self, points: np.ndarray, yaws: np.ndarray) -> np.ndarray:
        """Per point: on a road lane (not in a junction) whose direction, like that of
        every other lane under the point, is at least ``WRONG_WAY_DEG`` from its yaw."""
        under = self.beyond_many(points) <= 0.0
        off = np.abs((self.heading - np.asarray(yaws)[:, None] + math.pi) % (2 * math.pi) - math.pi)
        wrong = (off >= math.radians(WRONG_WAY_DEG)) | ~under
        return under.any(axis=1) & ~(under & self.internal).any(axis=1) & wrong.all(axis=1)

    def against_traffic(self, x: float, y: float, yaw: float) -> bool:
        """The wrong way (``against_traffic_many`` for one point)."""
        return bool(self.against_traffic_many(np.array([[x, y]]), np.array([yaw]))[0])


@dataclass(frozen=True)
class StopLine:
    """A signalised approach's stop line: through ``stop`` (its rightmost lane's end),
    across the approach direction ``yaw``, spanning ``lateral`` metres to the left."""

    head: int  # the light head's uid
    stop: tuple[float, float]
    yaw: float
    lateral: tuple[float, float]


def stop_lines(network: TownNetwork) -> list[StopLine]:
    """Every light head's stop line, reaching ``STOP_LINE_LANE_WIDTHS`` lane widths beyond
    the centres of its approach's outer lanes (the leaderboard 2.0's line)."""
    out = []
    for head in network.lights:
        lanes = [
            ln for ln in network.net.getEdge(head.edge_id).getLanes() if ln.allows("passenger")
        ]
        widths = [ln.getWidth() for ln in sorted(lanes, key=lambda ln: ln.getIndex())]
        left = sum(widths) - widths[0] / 2.0 - widths[-1] / 2.0  # outer lanes' centres apart
        reach = (-STOP_LINE_LANE_WIDTHS * widths[0], left + STOP_LINE_LANE_WIDTHS * widths[-1])
        out.append(StopLine(head.uid, (head.stop_x, head.stop_y), head.yaw, reach))
    return out


class InfractionMonitor:
    """The leaderboard's criteria, step by step: collisions, red lights, driving outside
    the lanes or against traffic (``lit_modules/drive/infractions.py`` names the rules)."""

    def __init__(self, network: TownNetwork, lane_map: LaneMap):
        self.network, self.lanes = network, lane_map
        self.stop_lines = stop_lines(network)
        self.infractions: list[Infraction] = []
        self.last_hit: dict[str, float] = {}  # road user -> time of its last counted collision
        self.hit_at: tuple[float, float] | None = None  # the last counted collision's place
        self.last_red: int | None = None  # the light head last run
        # While the front is on an approach SUMO reports the ego's own signal link; its last
        # state there is the light the rear's crossing is judged by.
        self.link: dict[int, LightState] = {}
        self.outside = self.wrong_way = self.in_layout = False

    def see_light(self, frame: Frame) -> None:
        """Keep the ego's own signal as SUMO reports it (also over a scenario's replayed
        prefix, so a scenario starting on an approach judges its light by the ego's link,
        not by the head's straight-through signal)."""
        if frame.next_light is not None:
            self.link[frame.next_light[0]] = frame.next_light[2]

    def check(self, frame: Frame, prev: Frame | None, ego: Actor) -> bool:
        """Record this step's infractions; True while the ego is outside the lanes or
        against traffic (the metres it advances then cost ``1 - p / 100``)."""
        t, speed = frame.time, math.hypot(ego.vx, ego.vy)
        self.see_light(frame)
        if self.hit_at is not None and math.dist(self.hit_at, (ego.x, ego.y)) > COLLISION_RADIUS_M:
            self.hit_at = None
        ego_box = box_corners(ego.x, ego.y, ego.yaw, ego.length, ego.width)
        for a in frame.actors:
            if (a.x - ego.x) ** 2 + (a.y - ego.y) ** 2 > 100.0:
                continue
            if boxes_overlap(ego_box, box_corners(a.x, a.y, a.yaw, a.length, a.width)):
                self._collide(f"collision_{a.kind}", t, ego, speed, a.sumo_id)
        if prev is not None:
            self._red_lights(prev, frame, ego)
        beyond = self.lanes.outside(ego.x, ego.y)
        layout = beyond > LAYOUT_M
        if layout and not self.in_layout:
            self._collide("collision_layout", t, ego, speed, "")
        self.in_layout = layout
        outside = beyond > OUTSIDE_LANE_M
        wrong = not outside and self.lanes.against_traffic(ego.x, ego.y, ego.yaw)
        if outside and not self.outside:
            self.infractions.append(Infraction("outside_lanes", t, ego.x, ego.y))
        if wrong and not self.wrong_way:
            self.infractions.append(Infraction("wrong_way", t, ego.x, ego.y))
        self.outside, self.wrong_way = outside, wrong
        return outside or wrong

    def _collide(self, kind: str, t: float, ego: Actor, speed: float, other: str) -> None:
        """A collision counts unless the ego stands still, the same road user was counted
        less than ``COLLISION_REPEAT_S`` ago, or the ego is still within
        ``COLLISION_RADIUS_M`` of the last counted one."""
        if speed < COLLISION_MIN_MPS or self.hit_at is not None:
            return
        if other and t - self.last_hit.get(other, -math.inf) < COLLISION_REPEAT_S:
            return
        self.last_hit[other] = t
        self.hit_at = (ego.x, ego.y)
        self.infractions.append(Infraction(kind, t, ego.x, ego.y, other))

    def _red_lights(self, prev: Frame, frame: Frame, ego: Actor) -> None:
        """The ego's rear crossing, heading along the approach, the stop line of a light
        that is red for the ego's own link (as SUMO last reported it while the front was on
        the approach; the head's state otherwise); once per light until another is run."""
        c, s = math.cos(ego.yaw), math.sin(ego.yaw)
        rear = (ego.x - c * ego.length / 2.0, ego.y - s * ego.length / 2.0)
        pc, ps = math.cos(prev.ego.yaw), math.sin(prev.ego.yaw)
        rear_prev = (prev.ego.x - pc * ego.length / 2.0, prev.ego.y - ps * ego.length / 2.0)
        for line in self.stop_lines:
            if math.dist(line.stop, rear) > RED_LIGHT_RADIUS_M or line.head == self.last_red:
                continue
            if self.link.get(line.head, frame.light_states.get(line.head)) != LightState.RED:
                continue
            if math.cos(ego.yaw - line.yaw) <= 0.0:
                continue
            if crossed_stop_line(rear_prev, rear, line.stop, line.yaw, line.lateral):
                self.last_red = line.head
                self.infractions.append(
                    Infraction("red_light", frame.time, ego.x, ego.y, str(line.head))
                )


@dataclass
class _Tally:
    """What an episode has driven so far: route progress (plan index), the best of it, the
    part of it outside the lanes or against traffic, the last time the ego moved or waited
    at a red light."""

    path: list[tuple[float, float]] = field(default_factory=list)
    progress: int = 0
    best: int = 0
    moving_at: float = 0.0
    outside_m: float = 0.0
    distance: float = 0.0
    step: int = 0
    elapsed: float = 0.0

    def account(
        self, plan: np.ndarray, state: EgoState, outside: bool, elapsed: float, at_red: bool
    ) -> None:
        self.progress = _advance(plan, self.progress, state)
        if self.progress > self.best and outside:
            self.outside_m += self.progress - self.best
        self.best = max(self.best, self.progress)
        self.path.append((state.x, state.y))
        self.elapsed = elapsed
        if state.speed >= BLOCKED_MPS or at_red:
            self.moving_at = elapsed

    def blocked(self) -> bool:
        return self.elapsed - self.moving_at >= BLOCKED_S


@dataclass(frozen=True)
class DriveLimits:
    """Where an episode starts and ends. A scenario (``start_frame`` > 0) replays the logged
    expert in SUMO up to ``start_frame`` unscored and unrendered, so traffic and route
    planners are exactly where the recording had them; SUMO then drives the
    ``warm_frames`` history frames the model observes, and the policy is scored over
    ``length_m`` metres of the route from its handover (``start_frame + warm_frames``)."""

    max_seconds: float | None = None  # default: the route's length-based time limit
    warm_frames: int = 0  # frames SUMO drives before the policy (the model's history)
    start_frame: int = 0  # the first frame of a scenario (its history), replayed up to
    length_m: float | None = None  # route metres to drive from the start (None: to its end)
    video_every: int = 0  # keep the front view every n-th policy step (0: no video)
    sumo_drives: bool = False  # SUMO's own ego drives throughout (the ``expert`` reference)

    @property
    def handover(self) -> int:
        """The first frame the policy controls."""
        return self.start_frame + self.warm_frames


class ClosedLoopRunner(EpisodeRunner):
    """Re-runs a route's traffic with the ego under a policy's control."""

    def __init__(
        self,
        town: TownNetwork,
        spec,
        scratch: Path,
        expert: Episode,
        policy: Policy,
        lane_map: LaneMap,
        renderer=None,
        weather: Weather | None = None,
        limits: DriveLimits = DriveLimits(),
        director=None,
    ):
        super().__init__(town, spec, scratch)
        self.expert, self.policy, self.lane_map = expert, policy, lane_map
        self.director = director  # a scripted scenario's (``scripted.Director``), if any
        self.renderer, self.weather, self.limits = renderer, weather, limits
        self.lights = {h.uid: h for h in town.lights}
        self.plan = expert.plan.points
        points = [(f.ego.x, f.ego.y) for f in expert.frames]
        # A scenario (start_frame > 0) is scored from its handover: the metres SUMO's
        # expert drives during the history frames are not the policy's, and its length
        # is measured from there. A whole route is scored from its start.
        scored = limits.handover if limits.start_frame else 0
        self.origin = _progress_of(self.plan, points[: scored + 1]) if scored else 0
        self.goal = _progress_of(self.plan, points)
        if limits.length_m is not None:
            self.goal = min(self.goal, self.origin + int(limits.length_m))
        # The length rule, or twice the logged expert's own time over the same stretch
        # where that is longer (queues, lights, yielding): a policy as slow as the log
        # never times out.
        expert_s = _frames_to(self.plan, points[scored:], self.origin, self.goal) * STEP_S
        self.max_s = limits.max_seconds or max(
            route_time_limit(self.goal - self.origin), 2.0 * expert_s
        )
        if director is not None:
            trigger = director.scenario.trigger_frame
            director.bind(_progress_of(self.plan, points[: trigger + 1]), expert.route_edges)
        self.video: list[Image.Image] = []

    def run(self) -> RouteResult:  # type: ignore[override]
        self._start()
        try:
            return self._drive()
        finally:
            libsumo.close()

    def _drive(self) -> RouteResult:
        self.depart()
        self.policy.reset()
        planners = ExpertPlanners(self.expert.plan)
        controller = WaypointController()
        monitor = InfractionMonitor(self.town, self.lane_map)
        state: EgoState | None = None
        prev = self._replay_prefix(planners, monitor)
        handover = self.limits.handover
        tally = _Tally(progress=self.origin, best=self.origin, step=self.limits.start_frame)
        t0 = libsumo.simulation.getTime()
        while True:
            frame = self.record()
            sumo = tally.step < handover or self.limits.sumo_drives
            if state is None or sumo or tally.step == handover:
                yaw_rate = (
                    0.0 if prev is None else wrap_angle(frame.ego.yaw - prev.ego.yaw) / STEP_S
                )
                state = EgoState(
                    frame.ego.x, frame.ego.y, frame.ego.yaw, frame.speed, frame.accel, yaw_rate
                )
            ego = _with_pose(frame.ego, state)
            frame.ego = ego
            off = monitor.check(frame, prev, ego)
            tally.account(self.plan, state, off, frame.time - t0, _waiting_at_red(frame))
            if self.director is not None:
                self.director.step(tally.elapsed, tally.best)
            ending = self._ending(tally, state)
            if ending is not None:
                break
            obs = self._observe(tally.step, tally.elapsed, frame, state, planners)
            if sumo:
                if hasattr(self.policy, "observe"):
                    self.policy.observe(obs)  # the model's history
                libsumo.simulationStep()  # SUMO's expert drives the history frames
            else:
                control = controller.step(self.policy.waypoints(obs), state.speed)
                try:
                    state = self._move(state, control, ego)
                except libsumo.TraCIException:
                    ending = "route_deviation"  # no lane within PLACE_MATCH_M of the ego
                    break
                libsumo.simulationStep()
            last = tally.path[-1]
            tally.distance += float(np.hypot(state.x - last[0], state.y - last[1]))
            prev, tally.step = frame, tally.step + 1
            if EGO_ID not in libsumo.vehicle.getIDList():
                ending = "route_deviation"  # SUMO lost the ego (left the network)
                break
        return self._result(ending, tally, monitor.infractions)

    def _replay_prefix(self, planners: ExpertPlanners, monitor: InfractionMonitor) -> Frame | None:
        """SUMO's expert drives up to the scenario's start; the route planners and the
        monitor's view of the ego's signals follow it."""
        frame = None
        for _ in range(self.limits.start_frame):
            frame = self.record()
            planners.step(np.array([frame.ego.x, frame.ego.y]))
            monitor.see_light(frame)
            libsumo.simulationStep()
        return frame

    def _ending(self, tally: _Tally, state: EgoState) -> str | None:
        """Why the episode ends at this frame, or None while it goes on."""
        if tally.best >= self.goal - COMPLETION_MARGIN_M:
            return "completed"
        if np.hypot(*(self.plan[tally.progress] - (state.x, state.y))) > ROUTE_DEVIATION_M:
            return "route_deviation"
        if tally.blocked():
            return "blocked"
        if tally.elapsed >= self.max_s:
            return "timeout"
        return None

    def _result(self, ending: str, tally: _Tally, infractions: list) -> RouteResult:
        driven = self.goal if ending == "completed" else min(tally.best, self.goal)
        advanced = max(0.0, driven - self.origin)
        completion = 100.0 * advanced / max(self.goal - self.origin, 1.0)
        outside_pct = 100.0 * min(tally.outside_m, advanced) / advanced if advanced else 0.0
        return RouteResult(
            route="",
            ending=ending,
            completion=round(completion, 3),
            penalty=penalty(infractions, outside_pct),
            score=round(driving_score(completion, infractions, outside_pct), 3),
            infractions=infractions,
            duration_s=round(tally.elapsed, 2),
            distance_m=round(tally.distance, 2),
            outside_lanes_m=round(tally.outside_m, 2),
            outside_lanes_pct=round(outside_pct, 3),
            steps=tally.step - self.limits.start_frame,
            path=np.asarray(tally.path),
            video=self.video,
        )

    def _observe(self, step, elapsed, frame: Frame, state: EgoState, planners) -> Observation:
        plan = planners.step(np.array([state.x, state.y]))
        views = None
        if self.policy.needs_images and self.renderer is not None:
            heads = [(self.lights[u], s) for u, s in sorted(frame.light_states.items())]
            rgb = self.renderer.render(
                frame.ego, frame.actors, heads, self.weather, masks=False
            ).rgb
            h = rgb.shape[0] // 4
            views = [Image.fromarray(rgb[i * h : (i + 1) * h]) for i in range(4)]
            every = self.limits.video_every
            if every and step >= self.limits.handover and step % every == 0:
                self.video.append(views[0])
        return Observation(
            step=step,
            time_s=elapsed,
            state=state,
            command=int(plan.command),
            target_point=to_ego(np.asarray(plan.target), state),
            views=views,
        )

    def _move(self, state: EgoState, control: Control, ego: Actor) -> EgoState:
        nxt = bicycle_step(state, control, STEP_S)
        hx, hy = math.cos(nxt.yaw), math.sin(nxt.yaw)
        front = (nxt.x + hx * ego.length / 2.0, nxt.y + hy * ego.length / 2.0)
        angle = (90.0 - math.degrees(nxt.yaw)) % 360.0  # SUMO: clockwise from north
        libsumo.vehicle.moveToXY(
            EGO_ID,
            "",
            -1,
            front[0],
            front[1],
            angle,
            keepRoute=PLACE_KEEP_ROUTE,
            matchThreshold=PLACE_MATCH_M,
        )
        libsumo.vehicle.setSpeed(EGO_ID, nxt.speed)
        return nxt


def _with_pose(ego: Actor, state: EgoState) -> Actor:
    """The ego actor at the controlled pose (SUMO's record of it lags by the mapping)."""
    c, s = math.cos(state.yaw), math.sin(state.yaw)
    return Actor(
        **{
            **ego.__dict__,
            "x": state.x,
            "y": state.y,
            "yaw": state.yaw,
            "vx": c * state.speed,
            "vy": s * state.speed,
        }
    )


def _advance(plan: np.ndarray, progress: int, state: EgoState) -> int:
    """The plan index (metres, 1 m apart) nearest the ego within the next stretch."""
    window = plan[progress : progress + PLAN_SEARCH_M]
    d = np.hypot(window[:, 0] - state.x, window[:, 1] - state.y)
    return progress + int(np.argmin(d))


def _progress_of(plan: np.ndarray, points: list[tuple[float, float]]) -> int:
    progress = 0
    for x, y in points:
        progress = _advance(plan, progress, EgoState(x, y, 0.0, 0.0))
    return progress


def _frames_to(plan: np.ndarray, points: list[tuple[float, float]], origin: int, goal: int) -> int:
    """How many of ``points`` (the logged expert from a start) it takes to reach ``goal``."""
    progress = origin
    for i, (x, y) in enumerate(points):
        progress = _advance(plan, progress, EgoState(x, y, 0.0, 0.0))
        if progress >= goal - COMPLETION_MARGIN_M:
            return i + 1
    return len(points)


def _waiting_at_red(frame: Frame) -> bool:
    if frame.next_light is None:
        return False
    _, dist, light = frame.next_light
    return light == LightState.RED and dist < RED_WAIT_RADIUS_M
