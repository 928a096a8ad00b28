"""Scripted scenarios, as Bench2Drive builds its abilities: one interaction, made to happen
through TraCI when the ego reaches a trigger point on its route, whatever the policy did
before — a lead vehicle braking hard, a car cutting in, a stopped obstacle in the lane, a
pedestrian crossing against its light, a red-light runner, a slow queue on the road turned
into, oncoming cars in a left turn.

A scenario is planned from a held-out route's log: the trigger is a frame of the logged
expert's drive where the kind's setting holds (a straight stretch of the right length, a
second lane, a junction of the right type ahead), drawn with its timing and distances from
a seeded generator. Its episode replays the log up to ``LEAD_S`` before the trigger (traffic
exactly as recorded), hands over to the policy, and the script fires the first step the ego's
route progress reaches the trigger's; it is scored over ``AFTER_M`` route metres beyond the
trigger. SUMO's own ego (the ``expert`` reference) drives the same scenarios, and reacts to
the scripted road users as the policy should: the suite's own check is that it passes them.
"""

from __future__ import annotations

import math
import random
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import libsumo
import numpy as np

from datamodules.constants import FRAME_RATE_HZ
from datamodules.sim.episode import EGO_ID
from lit_modules.drive.scenarios import logged_distance, read_log

LEAD_S = 3.0  # the policy takes over this long (at the logged speed) before the trigger
AFTER_M = 60.0  # route metres scored beyond the trigger
MIN_MOVING_MPS = 3.0  # the logged ego is at least this fast at a trigger (it has to react)
SCRIPTED_TYPE = "sedan"  # the scripted vehicles' SUMO type (rendered as any other)
PREFIX = "scripted"  # their SUMO ids start with this
FIRE_WINDOW_S = 60.0  # a script not fired this long after the trigger progress is dropped
GOING_MPS = 1.5  # junction scripts fire once the ego drives on at this speed ...
CONFLICT_M = 8.0  # ... and time their road users to a point this far into the junction


@dataclass(frozen=True)
class ScriptedScenario:
    route: Path
    kind: str
    index: int  # the instance's number among this kind on this route
    trigger_frame: int  # the log frame whose position is the trigger
    handover: int  # the first frame the policy controls
    length_m: float  # route metres scored from the handover
    params: dict = field(default_factory=dict)  # the drawn timing and distances

    @property
    def name(self) -> str:
        return f"{self.route.name}@{self.kind}{self.index}"


@dataclass(frozen=True)
class LogView:
    """What planning needs from a route's log, frame by frame."""

    lane: list[str]  # the logged ego's SUMO lane
    lane_pos: np.ndarray  # its position along that lane (m)
    speed: np.ndarray
    driven: np.ndarray  # metres driven since the start


def log_view(route: Path) -> LogView:
    meas, sim = read_log(route)
    return LogView(
        lane=[s["lane_id"] for s in sim],
        lane_pos=np.array([s["lane_pos"] for s in sim], dtype=np.float64),
        speed=np.array([m["speed"] for m in meas], dtype=np.float64),
        driven=logged_distance(meas),
    )


def _rng(seed: int, route: Path, kind: str) -> random.Random:
    return random.Random(zlib.crc32(f"{seed}/{route.name}/{kind}".encode()))


def _lanes_same_way(net, lane_id: str) -> list:
    """The passenger lanes of a lane's edge."""
    return [ln for ln in net.getLane(lane_id).getEdge().getLanes() if ln.allows("passenger")]


def _straight_triggers(view: LogView, net, ahead_m: float, lanes: int) -> list[int]:
    """Frames where the logged ego is moving on a normal edge of at least ``lanes``
    passenger lanes with at least ``ahead_m`` of it left."""
    out = []
    for f, lane_id in enumerate(view.lane):
        if lane_id.startswith(":") or view.speed[f] < MIN_MOVING_MPS:
            continue
        lane = net.getLane(lane_id)
        if len(_lanes_same_way(net, lane_id)) < lanes:
            continue
        if lane.getLength() - view.lane_pos[f] >= ahead_m:
            out.append(f)
    return out


class Script:
    """A scenario's road users and their timeline; ``fire`` once at the trigger, then
    ``update`` every step (``t`` seconds since firing)."""

    def __init__(self, scenario: ScriptedScenario):
        self.scenario, self.p = scenario, scenario.params
        self.ids: list[str] = []
        self.route_edges: list[str] = []  # the ego's route, set when the episode binds

    def vid(self, n: int = 0) -> str:
        return f"{PREFIX}_{self.scenario.kind}_{n}"

    def fire(self) -> bool:
        """Place the road users; False when the ego is not where the script can play."""
        raise NotImplementedError

    def update(self, t: float) -> None:
        pass

    def alive(self, vid: str) -> bool:
        return vid in libsumo.vehicle.getIDList()


def add_vehicle(vid: str, edges: list[str], lane: int, front_pos: float, speed: float) -> None:
    """A scripted vehicle inserted with its front at ``front_pos`` on ``lane`` of the first
    edge, following ``edges``, inserted even where SUMO's insertion checks would wait."""
    route = f"{vid}_route"
    libsumo.route.add(route, edges)
    libsumo.vehicle.add(
        vid,
        route,
        typeID=SCRIPTED_TYPE,
        departLane=str(lane),
        departPos=f"{front_pos:.2f}",
        departSpeed=f"{max(speed, 0.0):.2f}",
    )
    libsumo.vehicle.moveTo(vid, f"{edges[0]}_{lane}", front_pos)
    libsumo.vehicle.setSpeed(vid, max(speed, 0.0))


def ego_ahead(route_edges: list[str]) -> tuple[str, int, float, float, list[str]] | None:
    """The ego's edge, lane index, front position, speed and the route's edges from there
    on, while it is on a lane of a normal edge of the route (a policy's ego is placed by
    ``moveToXY``, so SUMO's own route for it says nothing)."""
    lane_id = libsumo.vehicle.getLaneID(EGO_ID)
    edge, _, index = lane_id.rpartition("_")
    if not lane_id or lane_id.startswith(":") or edge not in route_edges:
        return None
    return (
        edge,
        int(index),
        libsumo.vehicle.getLanePosition(EGO_ID),
        libsumo.vehicle.getSpeed(EGO_ID),
        route_edges[route_edges.index(edge) :],
    )


class LeadBrake(Script):
    """A car pulls in ``gap_m`` ahead at the ego's speed, brakes to a stop at ``decel``
    after ``delay_s``, stands ``hold_s`` and drives on (Bench2Drive's HardBrake)."""

    def fire(self) -> bool:
        ego = ego_ahead(self.route_edges)
        if ego is None:
            return False
        edge, lane, front, speed, edges = ego
        length = libsumo.lane.getLength(f"{edge}_{lane}")
        pos = front + self.p["gap_m"] + 4.6
        if pos > length - 1.0:
            return False
        self.speed = max(speed, MIN_MOVING_MPS)
        add_vehicle(self.vid(), edges, lane, pos, self.speed)
        libsumo.vehicle.setLaneChangeMode(self.vid(), 0)
        self.stage = "cruise"
        return True

    def update(self, t: float) -> None:
        vid = self.vid()
        if not self.alive(vid):
            return
        if self.stage == "cruise" and t >= self.p["delay_s"]:
            libsumo.vehicle.setDecel(vid, self.p["decel"])
            libsumo.vehicle.setEmergencyDecel(vid, max(9.0, self.p["decel"]))
            libsumo.vehicle.slowDown(vid, 0.0, self.speed / self.p["decel"])
            self.stage, self.stopped_at = "braking", None
        elif self.stage == "braking" and libsumo.vehicle.getSpeed(vid) < 0.05:
            libsumo.vehicle.setSpeed(vid, 0.0)
            self.stage, self.stopped_at = "standing", t
        elif self.stage == "standing" and t - self.stopped_at >= self.p["hold_s"]:
            libsumo.vehicle.setSpeed(vid, -1.0)
            self.stage = "done"
        elif self.stage == "cruise":
            libsumo.vehicle.setSpeed(vid, self.speed)


class StaticObstacle(Script):
    """A car standing in the ego's lane ``gap_m`` ahead on a road of two lanes or more:
    the ego must change lanes to pass (Bench2Drive's ParkedObstacle)."""

    def fire(self) -> bool:
        ego = ego_ahead(self.route_edges)
        if ego is None:
            return False
        edge, lane, front, _, edges = ego
        length = libsumo.lane.getLength(f"{edge}_{lane}")
        self.pos = front + self.p["gap_m"] + 4.6
        if self.pos > length - 5.0:
            return False
        self.edge, self.lane, self.parked = edge, lane, False
        add_vehicle(self.vid(), edges, lane, self.pos, 0.0)
        libsumo.vehicle.setLaneChangeMode(self.vid(), 0)
        return True

    def update(self, t: float) -> None:
        vid = self.vid()
        if self.parked or not self.alive(vid):
            return
        # A stop at its own place keeps it there, unlike a speed of 0 (a jam SUMO
        # would teleport away).
        libsumo.vehicle.setStop(vid, self.edge, pos=self.pos, laneIndex=self.lane, duration=1e5)
        libsumo.vehicle.setSignals(vid, 1 << 3 | 1 << 1 | 1)  # hazard lights
        self.parked = True


class CutIn(Script):
    """A car in the next lane, ``ahead_m`` ahead and ``faster_mps`` faster, changes into
    the ego's lane once its rear is ``gap_m`` ahead of the ego's front, then brakes by
    ``brake_mps`` (Bench2Drive's ParkingCutIn / HighwayCutIn)."""

    def fire(self) -> bool:
        ego = ego_ahead(self.route_edges)
        if ego is None:
            return False
        edge, lane, front, speed, edges = ego
        lanes = libsumo.edge.getLaneNumber(edge)
        side = lane + 1 if lane + 1 < lanes else lane - 1
        if side < 0 or not _allows_cars(f"{edge}_{side}"):
            return False
        pos = front + self.p["ahead_m"] + 4.6
        if pos > libsumo.lane.getLength(f"{edge}_{side}") - 10.0:
            return False
        self.speed = max(speed, MIN_MOVING_MPS) + self.p["faster_mps"]
        add_vehicle(self.vid(), edges, side, pos, self.speed)
        libsumo.vehicle.setLaneChangeMode(self.vid(), 0)
        self.lane, self.stage = lane, "alongside"
        return True

    def update(self, t: float) -> None:
        vid = self.vid()
        if not self.alive(vid):
            return
        if self.stage == "alongside":
            libsumo.vehicle.setSpeed(vid, self.speed)
            if libsumo.vehicle.getRoadID(vid) != libsumo.vehicle.getRoadID(EGO_ID):
                return
            rear = libsumo.vehicle.getLanePosition(vid) - 4.6
            if rear - libsumo.vehicle.getLanePosition(EGO_ID) >= self.p["gap_m"]:
                libsumo.vehicle.changeLane(vid, self.lane, 3.0)
                self.stage, self.cut_at = "cutting", t
        elif self.stage == "cutting" and t - self.cut_at >= 1.0:
            target = max(self.speed - self.p["brake_mps"], 1.0)
            libsumo.vehicle.slowDown(vid, target, 1.5)
            self.stage = "braked"
        elif self.stage == "braked" and t - self.cut_at >= 4.0:
            libsumo.vehicle.setSpeed(vid, -1.0)
            libsumo.vehicle.setLaneChangeMode(vid, 1621)  # SUMO's default again
            self.stage = "done"


def _allows_cars(lane_id: str) -> bool:
    return "passenger" in libsumo.lane.getAllowed(lane_id) or not libsumo.lane.getAllowed(lane_id)


def ego_going(p: dict) -> tuple[float, float] | None:
    """While the ego is on the scenario's approach, moving (at least ``GOING_MPS``) with
    its light not red or yellow: the metres to the junction's middle (about
    ``CONFLICT_M`` past the approach's end) and its speed."""
    lane_id = libsumo.vehicle.getLaneID(EGO_ID)
    speed = libsumo.vehicle.getSpeed(EGO_ID)
    if lane_id.rpartition("_")[0] != p["approach"] or speed < GOING_MPS:
        return None
    if p.get("tls") and _light_for(p["tls"], p["approach"], p["exit"]) not in "gGo":
        return None
    left = libsumo.lane.getLength(lane_id) - libsumo.vehicle.getLanePosition(EGO_ID)
    return left + CONFLICT_M, speed


def _light_for(tls: str, approach: str, exit_edge: str) -> str:
    """The signal a car on ``approach`` bound for ``exit_edge`` sees at ``tls``."""
    state = libsumo.trafficlight.getRedYellowGreenState(tls)
    for index, links in enumerate(libsumo.trafficlight.getControlledLinks(tls)):
        for in_lane, out_lane, _ in links:
            if in_lane.rpartition("_")[0] == approach and out_lane.rpartition("_")[0] == exit_edge:
                return state[index]
    return "o"


def _lane_into(edge: str, to_edge: str) -> int:
    """The index of a lane of ``edge`` with a connection to ``to_edge``."""
    for i in range(libsumo.edge.getLaneNumber(edge)):
        if any(
            link[0].rpartition("_")[0] == to_edge for link in libsumo.lane.getLinks(f"{edge}_{i}")
        ):
            return i
    return libsumo.edge.getLaneNumber(edge) - 1


def _foe_approach(p: dict, key: str) -> tuple[float, str, str, int, float] | None:
    """While the ego drives on towards the junction: its time to the junction's middle,
    and the foe approach ``p[key]`` with its straight-through exit, the lane into it and
    that lane's length."""
    ego = ego_going(p)
    if ego is None:
        return None
    left, speed = ego
    edge, exit_edge = p[key], p[f"{key}_exit"]
    lane = _lane_into(edge, exit_edge)
    length = libsumo.lane.getLength(f"{edge}_{lane}")
    return left / max(speed, MIN_MOVING_MPS), edge, exit_edge, lane, length


class Oncoming(Script):
    """Cars ``count`` strong come straight through the junction from the opposite approach
    while the ego turns left across them, spaced ``spacing_s`` apart around the ego's
    arrival (Bench2Drive's SignalizedJunctionLeftTurn)."""

    def fire(self) -> bool:
        timing = _foe_approach(self.p, "opposite")
        if timing is None:
            return False
        eta, edge, exit_edge, lane, length = timing
        v = self.p["speed"]
        placed = 0
        for i in range(self.p["count"]):
            arrive = eta + self.p["offset_s"] + i * self.p["spacing_s"]
            pos = length - v * arrive
            if 5.0 <= pos <= length - 1.0:
                add_vehicle(self.vid(i), [edge, exit_edge], lane, pos, v)
                self.ids.append(self.vid(i))
                placed += 1
        return placed > 0


def _queued_ahead(lane_id: str, pos: float) -> bool:
    """Whether a vehicle stands between ``pos`` and the lane's end (a runner behind a
    queue could not run the light)."""
    return any(
        libsumo.vehicle.getLanePosition(v) > pos
        for v in libsumo.lane.getLastStepVehicleIDs(lane_id)
    )


class RedLightRunner(Script):
    """A car on a crossing approach drives through its red ``lead_s`` before the ego
    reaches the junction (Bench2Drive's OppositeVehicleRunningRedLight)."""

    def fire(self) -> bool:
        timing = _foe_approach(self.p, "crossing")
        if timing is None:
            return False
        eta, edge, exit_edge, lane, length = timing
        v = self.p["speed"]
        pos = length - v * max(eta - self.p["lead_s"], 0.5)
        if pos < 5.0 or _queued_ahead(f"{edge}_{lane}", pos):
            return False
        add_vehicle(self.vid(), [edge, exit_edge], lane, pos, v)
        # Keep safe speed, acceleration and braking; ignore right of way and red lights.
        libsumo.vehicle.setSpeedMode(self.vid(), 7)
        libsumo.vehicle.setLaneChangeMode(self.vid(), 0)
        self.speed = v
        return True

    def update(self, t: float) -> None:
        if self.alive(self.vid()):
            libsumo.vehicle.setSpeed(self.vid(), self.speed)


class Jaywalker(Script):
    """A pedestrian walks onto the crossing over the ego's exit road against its light,
    from the ``side`` end, at ``walk_mps``, after ``delay_s`` (Bench2Drive's
    DynamicObjectCrossing / PedestrianCrossing)."""

    def fire(self) -> bool:
        if ego_going(self.p) is None:
            return False
        a, b = (np.asarray(pt, dtype=np.float64) for pt in self.p["crossing_shape"])
        self.start, self.end = (a, b) if self.p["side"] == 0 else (b, a)
        self.pid, self.placed = f"{PREFIX}_{self.scenario.kind}", False
        return True

    def update(self, t: float) -> None:
        if t < self.p["delay_s"]:
            return
        if not self.placed:
            # A person in a walking stage (moving one that waits crashes SUMO), then held
            # on the crossing step by step.
            side = self.p["sidewalk"]
            libsumo.person.add(self.pid, side, 1.0, typeID="walker")
            libsumo.person.appendWalkingStage(self.pid, [side], 10.0)
            self.placed = True
        if self.pid not in libsumo.person.getIDList():
            return
        walked = (t - self.p["delay_s"]) * self.p["walk_mps"]
        span = float(np.linalg.norm(self.end - self.start))
        if walked > span + 1.0:
            libsumo.person.remove(self.pid)
            return
        x, y = self.start + (self.end - self.start) * min(walked / span, 1.0)
        heading = math.degrees(math.atan2(*(self.end - self.start)))  # clockwise from north
        libsumo.person.moveToXY(self.pid, self.p["crossing"], x, y, angle=heading, keepRoute=2)


class SlowFlow(Script):
    """A slow queue of ``count`` cars, ``spacing_m`` apart at ``speed``, on the road the
    ego turns into (Bench2Drive's MergerIntoSlowTraffic)."""

    def fire(self) -> bool:
        if ego_going(self.p) is None:
            return False
        edge = self.p["exit"]
        lane = self.p["exit_lane"]
        length = libsumo.lane.getLength(f"{edge}_{lane}")
        for i in range(self.p["count"]):
            pos = self.p["first_m"] + i * self.p["spacing_m"]
            if pos <= length - 5.0:
                add_vehicle(self.vid(i), [edge], lane, pos, self.p["speed"])
                libsumo.vehicle.setLaneChangeMode(self.vid(i), 0)
                self.ids.append(self.vid(i))
        return bool(self.ids)

    def update(self, t: float) -> None:
        for vid in self.ids:
            if self.alive(vid):
                libsumo.vehicle.setMaxSpeed(vid, self.p["speed"])


TRIGGER_M = (25.0, 40.0)  # junction kinds trigger this far before the junction


def _heading_in(edge) -> float:
    """The direction an edge enters its end node (radians)."""
    shape = np.asarray(edge.getShape(), dtype=np.float64)
    d = shape[-1] - shape[-2]
    return math.atan2(d[1], d[0])


def _turn(edge, to_edge) -> str | None:
    """SUMO's direction letter of the connection from ``edge`` into ``to_edge``."""
    for lane in edge.getLanes():
        for conn in lane.getOutgoing():
            if conn.getTo() is to_edge:
                return conn.getDirection()
    return None


def _through(edge) -> str | None:
    """The edge a car on ``edge`` reaches going straight through the junction."""
    for lane in edge.getLanes():
        for conn in lane.getOutgoing():
            if conn.getDirection() == "s" and conn.getTo().allows("passenger"):
                return conn.getTo().getID()
    return None


def _approaches(node, approach) -> list[tuple[float, object]]:
    """The other road approaches of a junction with their angle to ``approach`` (deg)."""
    own = _heading_in(approach)
    out = []
    for edge in node.getIncoming():
        if edge is approach or edge.getFunction() or not edge.allows("passenger"):
            continue
        off = math.degrees((_heading_in(edge) - own + math.pi) % (2 * math.pi) - math.pi)
        out.append((abs(off), edge))
    return out


def _junction_setting(kind: str, approach, exit_edge, net) -> dict | None:
    """The fixed part of a junction kind's parameters (edge ids, crossing geometry), or
    None where the junction does not offer it."""
    node = approach.getToNode()
    turn = _turn(approach, exit_edge)
    base = {"approach": approach.getID()}
    if kind == "unprotected_left":
        if turn != "l":
            return None
        for off, edge in _approaches(node, approach):
            through = _through(edge)
            if off > 150.0 and through:
                return base | {"opposite": edge.getID(), "opposite_exit": through}
        return None
    if kind == "red_light_runner":
        if node.getType() != "traffic_light":
            return None
        for off, edge in sorted(_approaches(node, approach), key=lambda x: x[1].getID()):
            through = _through(edge)
            if 60.0 <= off <= 120.0 and through:
                return base | {"crossing": edge.getID(), "crossing_exit": through}
        return None
    if kind == "pedestrian_crossing":
        for edge in net.getEdges(withInternal=True):
            if edge.getFunction() != "crossing" or not edge.getID().startswith(f":{node.getID()}_"):
                continue
            if exit_edge in edge.getCrossingEdges():
                shape = [list(map(float, pt)) for pt in edge.getLanes()[0].getShape()]
                return base | {
                    "crossing": edge.getID(),
                    "crossing_shape": [shape[0], shape[-1]],
                    "sidewalk": exit_edge.getID(),
                }
        return None
    if kind == "merge_flow":
        if turn not in ("l", "r"):
            return None
        for lane in approach.getLanes():
            for conn in lane.getOutgoing():
                if conn.getTo() is exit_edge:
                    index = conn.getToLane().getIndex()
                    return base | {"exit": exit_edge.getID(), "exit_lane": index}
        return None
    raise KeyError(kind)


def _junction_triggers(kind: str):
    """Frames where the logged ego is ``TRIGGER_M`` before a junction it later drives
    into, the junction offering the kind; one per approach (the script waits there for
    the ego to drive on at a light it does not have to stop at)."""

    def where(view: LogView, net, route_edges: list[str], rng: random.Random):
        out, seen = [], set()
        want = rng.uniform(*TRIGGER_M)
        for f, lane_id in enumerate(view.lane):
            if lane_id.startswith(":"):
                continue
            edge_id = lane_id.rpartition("_")[0]
            left = net.getLane(lane_id).getLength() - view.lane_pos[f]
            if edge_id in seen or left > want or left < TRIGGER_M[0]:
                continue
            if not any(lane.startswith(":") for lane in view.lane[f:]):
                continue  # the log ends before the junction
            if edge_id not in route_edges or route_edges[-1] == edge_id:
                continue
            exit_edge = net.getEdge(route_edges[route_edges.index(edge_id) + 1])
            fixed = _junction_setting(kind, net.getEdge(edge_id), exit_edge, net)
            if fixed is not None:
                node = net.getEdge(edge_id).getToNode()
                tls = node.getID() if node.getType() == "traffic_light" else ""
                fixed = fixed | {"exit": exit_edge.getID(), "tls": tls}
                seen.add(edge_id)
                out.append((f, fixed))
        return out

    return where


def _straight(ahead_m: float, lanes: int):
    def where(view: LogView, net, route_edges: list[str], rng: random.Random):
        return [(f, {}) for f in _straight_triggers(view, net, ahead_m, lanes)]

    return where


@dataclass(frozen=True)
class Kind:
    """A scripted scenario type: where it can trigger, its drawn parameters, its script."""

    name: str
    script: type[Script]
    where: object  # (log view, network, route edges, rng) -> [(frame, fixed params)]
    draw: object  # rng -> drawn params


KINDS: dict[str, Kind] = {
    k.name: k
    for k in (
        Kind(
            "lead_brake",
            LeadBrake,
            _straight(ahead_m=45.0, lanes=1),
            lambda r: {
                "gap_m": r.uniform(12.0, 20.0),
                "delay_s": r.uniform(1.0, 2.5),
                "decel": r.uniform(4.0, 6.0),
                "hold_s": r.uniform(2.0, 5.0),
            },
        ),
        Kind(
            "cut_in",
            CutIn,
            _straight(ahead_m=60.0, lanes=2),
            lambda r: {
                "ahead_m": r.uniform(2.0, 6.0),
                "faster_mps": r.uniform(2.0, 4.0),
                "gap_m": r.uniform(5.0, 9.0),
                "brake_mps": r.uniform(1.0, 3.0),
            },
        ),
        Kind(
            "static_obstacle",
            StaticObstacle,
            _straight(ahead_m=55.0, lanes=2),
            lambda r: {"gap_m": r.uniform(25.0, 40.0)},
        ),
        Kind(
            "pedestrian_crossing",
            Jaywalker,
            _junction_triggers("pedestrian_crossing"),
            lambda r: {
                "side": r.randint(0, 1),
                "walk_mps": r.uniform(1.2, 1.8),
                "delay_s": r.uniform(0.0, 1.5),
            },
        ),
        Kind(
            "red_light_runner",
            RedLightRunner,
            _junction_triggers("red_light_runner"),
            lambda r: {"speed": r.uniform(9.0, 12.0), "lead_s": r.uniform(0.6, 1.2)},
        ),
        Kind(
            "merge_flow",
            SlowFlow,
            _junction_triggers("merge_flow"),
            lambda r: {
                "count": r.randint(3, 5),
                "speed": r.uniform(1.0, 2.5),
                "spacing_m": r.uniform(9.0, 13.0),
                "first_m": r.uniform(3.0, 6.0),
            },
        ),
        Kind(
            "unprotected_left",
            Oncoming,
            _junction_triggers("unprotected_left"),
            lambda r: {
                "count": r.randint(2, 3),
                "speed": r.uniform(8.0, 11.0),
                "offset_s": r.uniform(-1.5, 0.5),
                "spacing_s": r.uniform(1.5, 2.5),
            },
        ),
    )
}


def plan_scripted(
    route: Path,
    net,
    route_edges: list[str],
    kinds: list[str],
    per_route: int,
    seed: int,
    warm_frames: int,
) -> list[ScriptedScenario]:
    """``per_route`` instances of each kind on a route where it can play: triggers drawn
    among the frames where it can (apart by ``AFTER_M`` of driving; with fewer such places
    than instances, places are used again with other draws of timing and distances), each
    leaving the history before its handover and ``AFTER_M`` of logged route after it."""
    view = log_view(route)
    lead = round(LEAD_S * FRAME_RATE_HZ)
    out = []
    for name in kinds:
        kind = KINDS[name]
        rng = _rng(seed, route, name)
        ok = [
            (f, fixed)
            for f, fixed in kind.where(view, net, route_edges, rng)
            if f - lead >= warm_frames and view.driven[-1] - view.driven[f] >= AFTER_M
        ]
        rng.shuffle(ok)
        chosen: list[tuple[int, dict]] = []
        for f, fixed in ok:
            if all(abs(view.driven[f] - view.driven[c]) >= AFTER_M for c, _ in chosen):
                chosen.append((f, fixed))
            if len(chosen) == per_route:
                break
        # Fewer places than instances: the places again, with timings drawn anew.
        places = list(chosen)
        while places and len(chosen) < per_route:
            chosen.append(places[len(chosen) % len(places)])
        for i, (f, fixed) in enumerate(sorted(chosen, key=lambda c: c[0])):
            handover = f - lead
            length = float(view.driven[f] - view.driven[handover]) + AFTER_M
            params = fixed | kind.draw(rng)
            out.append(ScriptedScenario(route, name, i, f, handover, length, params))
    return out


class Director:
    """Runs one scripted scenario inside a closed-loop episode: fires its script the first
    step the ego's route progress reaches the trigger's (and the ego is where the script
    can play), then updates it every step."""

    def __init__(self, scenario: ScriptedScenario):
        self.scenario = scenario
        self.script = KINDS[scenario.kind].script(scenario)
        self.trigger_m: int | None = None
        self.fired_at: float | None = None
        self.reached_at: float | None = None

    def bind(self, trigger_m: int, route_edges: list[str]) -> None:
        """The plan index (route metres) of the trigger, and the ego's route edges."""
        self.trigger_m = trigger_m
        self.script.route_edges = list(route_edges)

    def step(self, elapsed: float, progress: int) -> None:
        if self.fired_at is not None:
            self.script.update(elapsed - self.fired_at)
            return
        if self.trigger_m is None or progress < self.trigger_m:
            return
        if self.reached_at is None:
            self.reached_at = elapsed
        if elapsed - self.reached_at <= FIRE_WINDOW_S and self.script.fire():
            self.fired_at = elapsed

    @property
    def fired(self) -> bool:
        return self.fired_at is not None
