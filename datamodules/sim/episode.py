"""One route of the embedded simulator: SUMO traffic with an expert ego, stepped at 10 Hz.

SUMO runs in-process through ``libsumo`` (one simulation per process). The ego is a
vehicle without driver imperfection on a random route; SUMO's car-following, junction and
traffic-light models make it react to lead vehicles, lights, pedestrians on crossings and
cyclists. Positions here are SUMO network coordinates (x east, y north) of actor *centres*.
"""

from __future__ import annotations

import itertools
import math
import random
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import libsumo
import numpy as np
import sumolib

from datamodules.lmdrive.conventions import FRAME_RATE_HZ, LightState, RoadOption, wrap_angle
from datamodules.sim.demand import BICYCLE, KIND_BY_TYPE, PEDESTRIAN_SIZE, Densities, write_demand
from datamodules.sim.errors import RouteDiscarded, SimError
from datamodules.sim.route_plan import (
    DIRECTION_OPTION,
    LANE_CHANGE_TRANSITION_M,
    DensePlan,
    LaneVisit,
    build_dense_plan,
)

EGO_ID = "ego"
STEP_S = 1.0 / FRAME_RATE_HZ
RENDER_RADIUS_M = 120.0
LEAD_RADIUS_M = 30.0
RED_WAIT_RADIUS_M = 30.0
DEPART_TIMEOUT_S = 20.0

_SUB_VARS = (
    libsumo.VAR_POSITION,
    libsumo.VAR_ANGLE,
    libsumo.VAR_SPEED,
    libsumo.VAR_TYPE,
    libsumo.VAR_SIGNALS,
)
_PERSON_VARS = (libsumo.VAR_POSITION, libsumo.VAR_ANGLE, libsumo.VAR_SPEED)


@dataclass
class Actor:
    """A road user at one frame: centre, heading (radians, counter-clockwise from east),
    size, velocity, all in SUMO coordinates."""

    uid: int
    sumo_id: str
    kind: str  # vehicle | pedestrian | cyclist
    type_id: str
    x: float
    y: float
    yaw: float
    length: float
    width: float
    height: float
    vx: float
    vy: float
    color: int
    braking: bool = False


@dataclass
class LightHead:
    """A traffic-light head on one approach to a signalised junction."""

    uid: int
    tls_id: str
    edge_id: str
    link_index: int
    x: float
    y: float
    yaw: float
    stop_x: float
    stop_y: float
    state: LightState = LightState.RED


@dataclass
class Frame:
    """Everything recorded at one 10 Hz frame."""

    time: float
    ego: Actor
    speed: float
    accel: float
    lane_id: str
    lane_pos: float
    actors: list[Actor]
    light_states: dict[int, LightState]
    leader_id: str | None
    leader_gap: float | None
    leader_kind: str | None
    next_light: tuple[int, float, LightState] | None
    on_junction: bool
    speed_limit: float
    yaw_rate: float = 0.0


@dataclass
class Episode:
    """A finished route: frames, the dense route plan and the light heads of the town."""

    frames: list[Frame]
    plan: DensePlan
    lights: list[LightHead]
    route_edges: list[str]
    densities: Densities
    arrived: bool
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class EpisodeSpec:
    """What one route needs: the town network, seeds, lengths and limits."""

    net_file: Path
    seed: int
    densities: Densities
    route_length_m: tuple[float, float]
    max_frames: int
    min_frames: int
    warmup_s: float
    route_edges: tuple[str, ...] | None = None


def _vehicle_kind(type_id: str) -> str:
    return "cyclist" if type_id == BICYCLE.type_id else "vehicle"


def _heading(angle_deg: float) -> tuple[float, float]:
    """Unit heading of a SUMO navigation angle (clockwise from north)."""
    a = math.radians(angle_deg)
    return math.sin(a), math.cos(a)


class TownNetwork:
    """The sumolib view of a town, with light heads and lane shapes, loaded once per worker."""

    def __init__(self, net_file: Path):
        self.net_file = net_file
        try:
            self.net = sumolib.net.readNet(
                str(net_file), withInternal=True, withPedestrianConnections=True
            )
        except Exception as exc:  # sumolib raises whatever its XML parser raises
            raise SimError(
                f"the town network {net_file} cannot be read: {exc}",
                f"delete {net_file.parent} so the town is rebuilt on the next run",
            ) from exc
        self.lane_shapes: dict[str, np.ndarray] = {}
        for edge in self.net.getEdges(withInternal=True):
            for lane in edge.getLanes():
                self.lane_shapes[lane.getID()] = np.asarray(lane.getShape(), dtype=np.float64)
        self.lights = self._light_heads()
        self._head_by_approach = {(h.tls_id, h.edge_id): h for h in self.lights}

    def drivable_edges(self) -> list:
        return [
            e
            for e in self.net.getEdges()
            if not e.isSpecial() and e.allows("passenger") and e.getLength() > 30.0
        ]

    def _light_heads(self) -> list[LightHead]:
        heads = []
        for tls in sorted(self.net.getTrafficLights(), key=lambda t: t.getID()):
            by_edge: dict[str, list] = {}
            for in_lane, out_lane, link_index in tls.getConnections():
                edge = in_lane.getEdge()
                if not in_lane.allows("passenger"):
                    continue
                by_edge.setdefault(edge.getID(), []).append((in_lane, out_lane, link_index))
            for edge_id in sorted(by_edge):
                links = by_edge[edge_id]
                # The head shows the straight-through link of the rightmost road lane.
                links.sort(key=lambda c: (c[0].getIndex(), c[2]))
                straight = [c for c in links if self._direction(c[0], c[1]) == "s"]
                in_lane, _, link_index = (straight or links)[0]
                shape = np.asarray(in_lane.getShape())
                end, prev = shape[-1], shape[-2]
                d = (end - prev) / max(np.linalg.norm(end - prev), 1e-6)
                right = np.array([d[1], -d[0]])
                offset = in_lane.getWidth() / 2.0 + 1.6
                pos = end + right * offset
                heads.append(
                    LightHead(
                        uid=100000 + len(heads),
                        tls_id=tls.getID(),
                        edge_id=edge_id,
                        link_index=link_index,
                        x=float(pos[0]),
                        y=float(pos[1]),
                        yaw=math.atan2(d[1], d[0]),
                        stop_x=float(end[0]),
                        stop_y=float(end[1]),
                    )
                )
        return heads

    @staticmethod
    def _direction(in_lane, out_lane) -> str:
        for conn in in_lane.getOutgoing():
            if conn.getToLane() is out_lane:
                return conn.getDirection()
        return "s"

    def head_for(self, tls_id: str, edge_id: str) -> LightHead | None:
        return self._head_by_approach.get((tls_id, edge_id))

    def connection_option(self, from_lane: str, to_lane: str) -> RoadOption:
        """The RoadOption of driving from one normal lane's edge to another's."""
        lane = self.net.getLane(from_lane)
        to_edge = self.net.getLane(to_lane).getEdge()
        for conn in lane.getOutgoing():
            if conn.getTo() is to_edge:
                return DIRECTION_OPTION.get(conn.getDirection(), RoadOption.STRAIGHT)
        for other in lane.getEdge().getLanes():
            for conn in other.getOutgoing():
                if conn.getTo() is to_edge:
                    return DIRECTION_OPTION.get(conn.getDirection(), RoadOption.STRAIGHT)
        return RoadOption.STRAIGHT


def sumo_args(
    net_file: Path, additional: Path, trips: list[Path], seed: int, log: Path
) -> list[str]:
    """SUMO's options for a route: 10 Hz steps, collisions reported not resolved, all
    demand loaded up front."""
    args = [
        "sumo",
        "--net-file",
        str(net_file),
        "--additional-files",
        str(additional),
        "--step-length",
        f"{STEP_S}",
        "--seed",
        str(seed % 2**31),
        "--no-step-log",
        "true",
        "--no-warnings",
        "true",
        "--duration-log.disable",
        "true",
        "--collision.action",
        "warn",
        "--collision.check-junctions",
        "true",
        "--ignore-route-errors",
        "true",
        "--time-to-teleport",
        "90",
        "--pedestrian.model",
        "striping",
        "--lanechange.duration",
        "2",
        "--default.action-step-length",
        "0.1",
        # Load all demand at start: nothing is parsed after the types are gone at close.
        "--route-steps",
        "0",
        "--error-log",
        str(log),
    ]
    if trips:
        args += ["--route-files", ",".join(str(t) for t in trips)]
    return args


def start_sumo(
    net_file: Path, scratch: Path, seed: int, densities: Densities, end_s: float
) -> None:
    """Write the route's demand and start the process's libsumo instance on it."""
    files = write_demand(net_file, scratch, seed, end_s, densities)
    args = sumo_args(net_file, files[0], files[1:], seed, scratch / "sumo.log")
    try:
        libsumo.start(args)
    except Exception as exc:  # libsumo raises its own TraCIException/FatalTraCIError types
        log = scratch / "sumo.log"
        detail = log.read_text().strip()[-300:] if log.exists() else ""
        raise SimError(
            f"SUMO could not start on {net_file}: {exc} {detail}".strip(),
            "delete the town cache (RU_SIDECAR_CACHE or ~/.cache/ru_sidecar/towns) so the "
            "network is rebuilt, or reinstall eclipse-sumo and libsumo",
        ) from exc


def _sumo_light_state(ch: str) -> LightState:
    if ch in "gG":
        return LightState.GREEN
    if ch in "yY":
        return LightState.YELLOW
    if ch in "oO":
        return LightState.OFF
    return LightState.RED


class EpisodeRunner:
    """Runs one route in the process's single libsumo instance."""

    def __init__(self, town: TownNetwork, spec: EpisodeSpec, scratch: Path):
        self.town = town
        self.spec = spec
        self.scratch = scratch
        self.rng = random.Random(spec.seed)
        self.uids: dict[str, int] = {EGO_ID: 1}

    def _uid(self, sumo_id: str) -> int:
        uid = self.uids.get(sumo_id)
        if uid is None:
            uid = self.uids[sumo_id] = len(self.uids) + 1
        return uid

    def _start(self) -> None:
        end = self.spec.warmup_s + DEPART_TIMEOUT_S + self.spec.max_frames * STEP_S + 10.0
        start_sumo(self.spec.net_file, self.scratch, self.spec.seed, self.spec.densities, end)

    def _choose_route(self) -> list[str]:
        if self.spec.route_edges:
            return list(self.spec.route_edges)
        edges = self.town.drivable_edges()
        lo, hi = self.spec.route_length_m
        for _ in range(200):
            a, b = self.rng.sample(edges, 2)
            route = libsumo.simulation.findRoute(a.getID(), b.getID(), vType="ego")
            if route.edges and lo <= route.length <= hi:
                return list(route.edges)
        raise RouteDiscarded("no route of the requested length")

    def run(self) -> Episode:
        self._start()
        try:
            return self._run()
        finally:
            libsumo.close()

    def depart(self) -> list[str]:
        """Warm the traffic up, choose the ego's route and insert the ego at rest; step until
        it departs (then its surroundings are subscribed). The route's edges."""
        for _ in range(round(self.spec.warmup_s / STEP_S)):
            libsumo.simulationStep()
        edges = self._choose_route()
        libsumo.route.add("ego_route", edges)
        first_len = self.town.net.getEdge(edges[0]).getLength()
        depart_pos = self.rng.uniform(5.0, max(6.0, min(first_len - 5.0, 40.0)))
        libsumo.vehicle.add(
            EGO_ID,
            "ego_route",
            typeID="ego",
            departLane="best",
            departPos=f"{depart_pos:.2f}",
            departSpeed="0",
        )
        waited = 0
        while True:
            libsumo.simulationStep()
            if EGO_ID in libsumo.simulation.getDepartedIDList():
                libsumo.vehicle.subscribeContext(
                    EGO_ID, libsumo.CMD_GET_VEHICLE_VARIABLE, RENDER_RADIUS_M, _SUB_VARS
                )
                libsumo.vehicle.subscribeContext(
                    EGO_ID, libsumo.CMD_GET_PERSON_VARIABLE, RENDER_RADIUS_M, _PERSON_VARS
                )
                return edges
            waited += 1
            if waited * STEP_S > DEPART_TIMEOUT_S:
                raise RouteDiscarded("ego never departed")

    def _run(self) -> Episode:
        edges = self.depart()
        frames: list[Frame] = []
        lane_trace: list[tuple[str, float]] = []
        arrived = False
        while len(frames) < self.spec.max_frames:
            if frames:
                libsumo.simulationStep()
            if EGO_ID in libsumo.simulation.getArrivedIDList():
                arrived = True
                break
            if EGO_ID in libsumo.simulation.getStartingTeleportIDList():
                raise RouteDiscarded("ego teleported")
            for col in libsumo.simulation.getCollisions():
                if EGO_ID in (col.collider, col.victim):
                    raise RouteDiscarded("ego collided")
            frame = self.record()
            frames.append(frame)
            lane_trace.append((frame.lane_id, frame.lane_pos))
        if len(frames) < self.spec.min_frames:
            raise RouteDiscarded("route too short")
        for prev, cur in itertools.pairwise(frames):
            cur.yaw_rate = float(wrap_angle(cur.ego.yaw - prev.ego.yaw)) / STEP_S
        if len(frames) > 1:
            frames[0].yaw_rate = frames[1].yaw_rate
        plan = build_dense_plan(self._visits(lane_trace, edges), self.town.lane_shapes)
        return Episode(
            frames=frames,
            plan=plan,
            lights=self.town.lights,
            route_edges=edges,
            densities=self.spec.densities,
            arrived=arrived,
        )

    def record(self) -> Frame:
        t = libsumo.simulation.getTime()
        # Both context subscriptions report into one table; persons lack the vehicle variables.
        nearby = libsumo.vehicle.getContextSubscriptionResults(EGO_ID)
        vehicles = {k: v for k, v in nearby.items() if libsumo.VAR_TYPE in v}
        persons = {k: v for k, v in nearby.items() if libsumo.VAR_TYPE not in v}
        ego_vals = {
            libsumo.VAR_POSITION: libsumo.vehicle.getPosition(EGO_ID),
            libsumo.VAR_ANGLE: libsumo.vehicle.getAngle(EGO_ID),
            libsumo.VAR_SPEED: libsumo.vehicle.getSpeed(EGO_ID),
            libsumo.VAR_TYPE: "ego",
            libsumo.VAR_SIGNALS: libsumo.vehicle.getSignals(EGO_ID),
        }
        ego = self._vehicle(EGO_ID, ego_vals)
        actors = [
            self._vehicle(vid, vals) for vid, vals in sorted(vehicles.items()) if vid != EGO_ID
        ]
        actors += [self._person(pid, vals) for pid, vals in sorted(persons.items())]
        leader = libsumo.vehicle.getLeader(EGO_ID, LEAD_RADIUS_M)
        leader_id, leader_gap, leader_kind = None, None, None
        if leader and leader[0] and leader[1] <= LEAD_RADIUS_M:
            leader_id, leader_gap = leader[0], float(leader[1])
            leader_kind = _vehicle_kind(libsumo.vehicle.getTypeID(leader[0]))
        lane_id = libsumo.vehicle.getLaneID(EGO_ID)
        next_light = None
        for tls_id, _link, dist, state in libsumo.vehicle.getNextTLS(EGO_ID)[:1]:
            edge_id = libsumo.vehicle.getRoadID(EGO_ID)
            head = self.town.head_for(tls_id, edge_id)
            if head is not None:
                next_light = (head.uid, float(dist), _sumo_light_state(state))
        ex, ey = ego.x, ego.y
        r2 = RENDER_RADIUS_M**2
        states: dict[int, LightState] = {}
        programs: dict[str, str] = {}
        for head in self.town.lights:
            if (head.x - ex) ** 2 + (head.y - ey) ** 2 > r2:
                continue
            if head.tls_id not in programs:
                programs[head.tls_id] = libsumo.trafficlight.getRedYellowGreenState(head.tls_id)
            states[head.uid] = _sumo_light_state(programs[head.tls_id][head.link_index])
        if next_light is not None:
            states[next_light[0]] = next_light[2]
        return Frame(
            time=float(t),
            ego=ego,
            speed=float(ego_vals[libsumo.VAR_SPEED]),
            accel=float(libsumo.vehicle.getAcceleration(EGO_ID)),
            lane_id=lane_id,
            lane_pos=float(libsumo.vehicle.getLanePosition(EGO_ID)),
            actors=actors,
            light_states=states,
            leader_id=leader_id,
            leader_gap=leader_gap,
            leader_kind=leader_kind,
            next_light=next_light,
            on_junction=lane_id.startswith(":"),
            speed_limit=float(libsumo.vehicle.getAllowedSpeed(EGO_ID)),
        )

    def _vehicle(self, vid: str, vals: dict) -> Actor:
        type_id = str(vals[libsumo.VAR_TYPE])
        kind = KIND_BY_TYPE.get(type_id) or KIND_BY_TYPE["sedan"]
        fx, fy = vals[libsumo.VAR_POSITION]
        hx, hy = _heading(vals[libsumo.VAR_ANGLE])
        speed = float(vals[libsumo.VAR_SPEED])
        signals = int(vals[libsumo.VAR_SIGNALS])
        return Actor(
            uid=self._uid(vid),
            sumo_id=vid,
            kind="cyclist" if kind.vclass == "bicycle" else "vehicle",
            type_id=kind.type_id,
            x=fx - hx * kind.length / 2.0,
            y=fy - hy * kind.length / 2.0,
            yaw=math.atan2(hy, hx),
            length=kind.length,
            width=kind.width,
            height=kind.height,
            vx=hx * speed,
            vy=hy * speed,
            color=zlib.crc32(vid.encode()) & 0xFFFF,
            braking=bool(signals & 8),
        )

    def _person(self, pid: str, vals: dict) -> Actor:
        x, y = vals[libsumo.VAR_POSITION]
        hx, hy = _heading(vals[libsumo.VAR_ANGLE])
        speed = float(vals[libsumo.VAR_SPEED])
        length, width, height = PEDESTRIAN_SIZE
        return Actor(
            uid=self._uid(pid),
            sumo_id=pid,
            kind="pedestrian",
            type_id="walker",
            x=float(x),
            y=float(y),
            yaw=math.atan2(hy, hx),
            length=length,
            width=width,
            height=height,
            vx=hx * speed,
            vy=hy * speed,
            color=zlib.crc32(pid.encode()) & 0xFFFF,
        )

    def _visits(self, trace: list[tuple[str, float]], route_edges: list[str]) -> list[LaneVisit]:
        """The lane stretches of the ego's route, from its lane trace and the rest of its route."""
        runs: list[list] = []
        for lane_id, pos in trace:
            if runs and runs[-1][0] == lane_id:
                runs[-1][2] = pos
            else:
                runs.append([lane_id, pos, pos])
        lanes = self._continue(runs[-1][0], route_edges)
        for lane_id in lanes:
            runs.append([lane_id, 0.0, 0.0])
        net = self.town.net
        visits: list[LaneVisit] = []
        half = LANE_CHANGE_TRANSITION_M / 2.0
        for i, (lane_id, first_pos, _) in enumerate(runs):
            length = net.getLane(lane_id).getLength()
            start, end = 0.0, length
            option = RoadOption.LANEFOLLOW
            if i == 0:
                start = max(0.0, first_pos - 10.0)
            prev_lane = runs[i - 1][0] if i > 0 else None
            next_lane = runs[i + 1][0] if i + 1 < len(runs) else None
            if prev_lane is not None and _same_edge(prev_lane, lane_id):
                start = first_pos + half
                option = (
                    RoadOption.CHANGELANELEFT
                    if _lane_index(lane_id) > _lane_index(prev_lane)
                    else RoadOption.CHANGELANERIGHT
                )
            if next_lane is not None and _same_edge(next_lane, lane_id):
                end = runs[i + 1][1] - half
            if lane_id.startswith(":"):
                option = self._junction_option(runs, i)
            if i == len(runs) - 1 and not lanes and trace:
                end = length
            visits.append(LaneVisit(lane_id, start, max(start, end), option))
        return visits

    def _junction_option(self, runs: list[list], i: int) -> RoadOption:
        before = next((r[0] for r in reversed(runs[:i]) if not r[0].startswith(":")), None)
        after = next((r[0] for r in runs[i + 1 :] if not r[0].startswith(":")), None)
        if before is None or after is None:
            return RoadOption.STRAIGHT
        return self.town.connection_option(before, after)

    def _continue(self, lane_id: str, route_edges: list[str]) -> list[str]:
        """Lanes that complete the route after the last recorded lane."""
        net = self.town.net
        lane = net.getLane(lane_id)
        if lane_id.startswith(":"):
            outgoing = lane.getOutgoing()
            if not outgoing:
                return []
            lane = outgoing[0].getToLane()
            lanes = [lane.getID()]
        else:
            lanes = []
        edge_id = lane.getEdge().getID()
        if edge_id not in route_edges:
            return lanes
        for next_edge_id in route_edges[route_edges.index(edge_id) + 1 :]:
            next_edge = net.getEdge(next_edge_id)
            candidates = [c for c in lane.getOutgoing() if c.getTo() is next_edge]
            if not candidates:
                candidates = [
                    c
                    for other in lane.getEdge().getLanes()
                    for c in other.getOutgoing()
                    if c.getTo() is next_edge
                ]
            if not candidates:
                break
            conn = candidates[0]
            via = conn.getViaLaneID()
            while via:
                lanes.append(via)
                via_lane = net.getLane(via)
                nxt = [c for c in via_lane.getOutgoing()]
                via = nxt[0].getViaLaneID() if nxt and nxt[0].getViaLaneID() else ""
            lane = conn.getToLane()
            lanes.append(lane.getID())
        return lanes


def _same_edge(a: str, b: str) -> bool:
    return a.rsplit("_", 1)[0] == b.rsplit("_", 1)[0] and not a.startswith(":")


def _lane_index(lane_id: str) -> int:
    return int(lane_id.rsplit("_", 1)[1])
