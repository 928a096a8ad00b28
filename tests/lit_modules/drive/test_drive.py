"""Closed-loop driving: the controller and the bicycle model by hand, infractions and scores
with the leaderboard's coefficients, and real SUMO routes of the ``tiny`` preset driven by
the logged expert's waypoints, by a policy that never moves and by a trained model."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from datamodules.errors import DataError
from datamodules.lmdrive.conventions import LightState
from datamodules.sim.episode import Actor, Frame
from lit_modules.config import ConfigError
from lit_modules.drive import __main__ as drive_cli
from lit_modules.drive.control import (
    MAX_ACCEL,
    MAX_BRAKE_DECEL,
    PID,
    TURN_WINDOW,
    Control,
    EgoState,
    WaypointController,
    bicycle_step,
)
from lit_modules.drive.episode import DriveLimits, InfractionMonitor
from lit_modules.drive.infractions import (
    PENALTY,
    Infraction,
    box_corners,
    boxes_overlap,
    driving_score,
    penalty,
)
from lit_modules.drive.jobs import write_webp


def test_pid_and_controller_by_hand():
    pid = PID(1.0, 2.0, 3.0, window=4)
    assert pid.step(1.0) == pytest.approx(1.0 + 2.0 * 0.25 + 3.0 * 1.0)
    assert pid.step(1.0) == pytest.approx(1.0 + 2.0 * 0.5 + 0.0)
    straight = np.stack([2.0 * np.arange(1, 7), np.zeros(6)], axis=1)  # 2 m per 0.5 s
    c = WaypointController().step(straight, speed=0.0)
    # desired 4 m/s; speed error clipped to 0.25: 5*0.25 + 0.5*0.25/10 + 1*0.25 > 0.75
    assert c.desired_speed == pytest.approx(4.0) and c.throttle == 0.75 and not c.brake
    assert c.steer == 0.0  # no steering at standstill
    left = np.array([[2.0, 2.0], [2.0, 2.0]] + [[2.0, 2.0]] * 4)
    c = WaypointController().step(left, speed=5.0)
    # aim (2, 2): 45 degrees / 90 = 0.5 -> 1.25*0.5 + 0.75*0.5/10 (1 s at 10 Hz) + 0.3*0.5
    assert TURN_WINDOW == 10
    assert c.steer == pytest.approx(0.625 + 0.0375 + 0.15) and c.brake  # 0 m/s desired
    fast = WaypointController().step(straight, speed=4.5)  # 4.5 > 1.1 * 4
    assert fast.brake and fast.throttle == 0.0


def test_bicycle_model_by_hand():
    s = bicycle_step(EgoState(0.0, 0.0, 0.0, 0.0), Control(0.0, 0.75, False, 4.0), 0.1)
    assert s.speed == pytest.approx(MAX_ACCEL * 0.1)
    assert s.x == pytest.approx(MAX_ACCEL * 0.1 / 2 * 0.1) and s.y == 0.0
    s = bicycle_step(EgoState(0.0, 0.0, math.pi / 2, 0.5), Control(0.0, 0.0, True, 0.0), 0.1)
    assert s.speed == 0.0 and s.accel == pytest.approx(-0.5 / 0.1)  # never backwards
    assert MAX_BRAKE_DECEL * 0.1 > 0.5 and s.y == pytest.approx(0.25 * 0.1) and abs(s.x) < 1e-12
    left = bicycle_step(EgoState(0.0, 0.0, 0.0, 5.0), Control(0.5, 0.0, False, 5.0), 0.1)
    assert left.yaw > 0 and left.y > 0 and left.yaw_rate > 0  # positive steer turns left


def test_boxes_penalties_and_scores_by_hand():
    a = box_corners(0.0, 0.0, 0.0, 4.0, 2.0)
    assert np.allclose(a[0], [2.0, 1.0]) and np.allclose(a[2], [-2.0, -1.0])
    assert boxes_overlap(a, box_corners(3.9, 0.0, 0.0, 4.0, 2.0))
    assert not boxes_overlap(a, box_corners(4.1, 0.0, 0.0, 4.0, 2.0))
    # Rotated 45 degrees its corner reaches (2 + 1) / sqrt(2) = 2.12 m back along x, so it
    # touches the first box while its centre is within 2 + 2.12 = 4.12 m.
    assert boxes_overlap(a, box_corners(4.0, 0.0, math.pi / 4, 4.0, 2.0))
    assert not boxes_overlap(a, box_corners(4.3, 0.0, math.pi / 4, 4.0, 2.0))
    inf = [Infraction("collision_pedestrian", 1.0, 0, 0), Infraction("red_light", 2.0, 0, 0)]
    assert penalty(inf) == pytest.approx(0.5 * 0.7)
    assert driving_score(80.0, inf) == pytest.approx(28.0)
    assert driving_score(100.0, []) == 100.0
    assert PENALTY["collision_vehicle"] == 0.60 and PENALTY["collision_layout"] == 0.65


def _actor(sumo_id, kind, x, y, yaw=0.0, length=4.6, width=1.9, speed=0.0) -> Actor:
    vx, vy = speed * math.cos(yaw), speed * math.sin(yaw)
    return Actor(1, sumo_id, kind, "sedan", x, y, yaw, length, width, 1.5, vx, vy, 0)


def _frame(ego, actors, lane="", lights=None, t=10.0) -> Frame:
    return Frame(
        t, ego, 0.0, 0.0, lane, 0.0, actors, lights or {}, None, None, None, None, False, 13.9
    )


@pytest.fixture(scope="module")
def grid_town(town_cache):
    from datamodules.sim.episode import TownNetwork
    from datamodules.sim.towns import build_town, get_town
    from lit_modules.drive.episode import LaneMap

    network = TownNetwork(build_town(get_town("grid")))
    return network, LaneMap(network)


def _approach(network):
    """The first light head, its stop line, and a unit vector along its approach."""
    from lit_modules.drive.episode import stop_lines

    head = network.lights[0]
    line = next(ln for ln in stop_lines(network) if ln.head == head.uid)
    return head, line, np.array([math.cos(head.yaw), math.sin(head.yaw)])


def test_a_red_light_is_run_when_the_rear_crosses_the_stop_line_once_per_light(grid_town):
    network, lanes = grid_town
    head, line, d = _approach(network)
    stop = np.array(line.stop)

    def ego_with_rear_at(s: float, yaw: float = head.yaw) -> Actor:  # s metres past the line
        centre = stop + d * (s + 2.3)  # half of the 4.6 m car ahead of its rear
        return _actor("ego", "vehicle", *centre, yaw=yaw, speed=3.0)

    def drive(monitor, rears, light, yaw=head.yaw) -> list[str]:
        prev = None
        for i, s in enumerate(rears):
            ego = ego_with_rear_at(s, yaw)
            frame = _frame(ego, [], lights={head.uid: light}, t=10.0 + 0.1 * i)
            monitor.check(frame, prev, ego)
            prev = frame
        return [i.kind for i in monitor.infractions]

    # The front is 3.6 m past the line at the first frame; only the rear's crossing counts.
    assert drive(InfractionMonitor(network, lanes), [-1.0, -0.2], LightState.RED) == []
    red = InfractionMonitor(network, lanes)
    assert drive(red, [-1.0, -0.2, 0.3, 1.0], LightState.RED) == ["red_light"]
    assert red.infractions[0].other == str(head.uid)
    # Back behind the line and across it again: the same light is not counted twice.
    assert drive(red, [-0.5, 0.5], LightState.RED) == ["red_light"]
    assert drive(InfractionMonitor(network, lanes), [-1.0, 1.0], LightState.GREEN) == []
    assert drive(InfractionMonitor(network, lanes), [-1.0, 1.0], LightState.YELLOW) == []
    # A green arrow for the ego's own link (SUMO's next light while the front was on the
    # approach) while the head shows the straight-through red: no infraction.
    arrow = InfractionMonitor(network, lanes)
    approach = _frame(ego_with_rear_at(-5.0), [], lights={head.uid: LightState.GREEN})
    approach.next_light = (head.uid, 0.4, LightState.GREEN)
    arrow.check(approach, None, approach.ego)
    assert drive(arrow, [-1.0, 1.0], LightState.RED) == []
    backwards = head.yaw + math.pi  # rear and heading reversed: leaving the junction
    assert drive(InfractionMonitor(network, lanes), [-1.0, 1.0], LightState.RED, backwards) == []
    assert line.lateral[0] == pytest.approx(-0.6 * 3.2, abs=0.5) and line.lateral[1] > 0


def test_collisions_count_again_after_five_seconds_and_five_metres(grid_town):
    network, lanes = grid_town
    head, _, d = _approach(network)
    x, y = np.array([head.stop_x, head.stop_y]) - d * 20.0  # on the approach, on the road
    monitor = InfractionMonitor(network, lanes)

    def step(t, ego, *others):
        monitor.check(_frame(ego, list(others), t=t), None, ego)
        return [(i.kind, i.other) for i in monitor.infractions]

    moving = _actor("ego", "vehicle", x, y, head.yaw, speed=2.0)
    lead = _actor("lead", "vehicle", x + 2.0 * d[0], y + 2.0 * d[1], head.yaw)
    assert step(10.0, moving, lead) == [("collision_vehicle", "lead")]
    assert len(step(12.0, moving, lead)) == 1  # 2 s later, still there: the same collision
    away = _actor("ego", "vehicle", x - 6.0 * d[0], y - 6.0 * d[1], head.yaw, speed=2.0)
    step(14.0, away)  # 6 m from it: the radius clears
    assert len(step(14.5, moving, lead)) == 1  # but lead was counted only 4.5 s ago
    walker = _actor("walker", "pedestrian", x - 1.0 * d[0], y - 1.0 * d[1], length=0.5, width=0.5)
    assert step(15.2, moving, lead, walker)[1:] == [("collision_vehicle", "lead")]
    assert len(step(15.3, moving, walker)) == 2  # within 5 m of the last collision
    step(16.0, away)
    still = _actor("ego", "vehicle", x, y, head.yaw, speed=0.05)
    assert len(step(21.0, still, walker)) == 2  # a standing ego is hit: no infraction
    assert step(21.1, moving, walker)[-1] == ("collision_pedestrian", "walker")
    assert penalty(monitor.infractions) == pytest.approx(0.6 * 0.6 * 0.5)


def test_outside_the_lanes_and_against_traffic_by_hand(grid_town):
    network, lanes = grid_town
    head, _, d = _approach(network)
    centre = np.array([head.stop_x, head.stop_y]) - d * 20.0  # the rightmost lane's centre
    right = np.array([d[1], -d[0]])
    road = [ln for ln in network.net.getEdge(head.edge_id).getLanes() if ln.allows("passenger")]
    half = road[0].getWidth() / 2.0
    assert lanes.outside(*centre) == pytest.approx(-half, abs=0.05)
    assert not lanes.against_traffic(*centre, head.yaw)
    assert lanes.against_traffic(*centre, head.yaw + math.pi)  # the wrong way
    assert lanes.against_traffic(*centre, head.yaw + math.radians(125))
    assert not lanes.against_traffic(*centre, head.yaw + math.radians(115))
    monitor = InfractionMonitor(network, lanes)
    kinds = []
    for t, off, yaw in [
        (1, 0.0, 0.0),
        (2, half + 0.4, 0.0),
        (3, half + 0.6, 0.0),
        (4, half + 0.7, 0.0),
        (5, 0.0, math.pi),
        (6, 0.0, math.pi),
        (7, 0.0, 0.0),
    ]:
        p = centre + right * off
        ego = _actor("ego", "vehicle", *p, yaw=head.yaw + yaw, speed=3.0)
        kinds.append(monitor.check(_frame(ego, [], t=t), None, ego))
    assert kinds == [False, False, True, True, True, True, False]
    assert [i.kind for i in monitor.infractions] == ["outside_lanes", "wrong_way"]
    # Far beyond any lane: into the static layout, once until it leaves.
    far = _actor("ego", "vehicle", *(centre + right * 50.0), yaw=head.yaw, speed=3.0)
    off = InfractionMonitor(network, lanes)
    for t in (1.0, 2.0):
        assert off.check(_frame(far, [], t=t), None, far)
    assert [i.kind for i in off.infractions] == ["collision_layout", "outside_lanes"]


def test_blocked_time_limit_scores_and_success_by_hand():
    from lit_modules.drive.episode import _Tally
    from lit_modules.drive.infractions import BLOCKED_S, route_time_limit

    plan = np.stack([np.arange(100.0), np.zeros(100)], axis=1)
    tally = _Tally()
    for i in range(600):  # 59.9 s standing still
        tally.account(plan, EgoState(0.0, 0.0, 0.0, 0.05), False, 0.1 * i, False)
    assert not tally.blocked() and BLOCKED_S == 60.0
    tally.account(plan, EgoState(0.0, 0.0, 0.0, 0.05), False, 60.0, False)
    assert tally.blocked()
    waiting = _Tally()
    for i in range(1200):  # two minutes, the first at a red light
        waiting.account(plan, EgoState(0.0, 0.0, 0.0, 0.0), False, 0.1 * i, i < 600)
    assert waiting.elapsed - waiting.moving_at == pytest.approx(60.0) and waiting.blocked()
    crawling = _Tally()
    for i in range(1000):
        crawling.account(plan, EgoState(0.0, 0.0, 0.0, 0.1), False, 0.1 * i, False)
    assert not crawling.blocked()
    assert route_time_limit(100.0) == pytest.approx(85.0)  # 0.8 s per metre plus 5 s
    inf = [Infraction("collision_vehicle", 1.0, 0, 0)]
    assert driving_score(100.0, inf, 20.0) == pytest.approx(100.0 * 0.6 * 0.8)
    assert penalty([Infraction("outside_lanes", 1.0, 0, 0)], 10.0) == pytest.approx(0.9)


@pytest.fixture(scope="module")
def tiny_route(tiny_dataset):
    from lit_modules.drive.routes import expert_episode, route_setting

    root, _ = tiny_dataset
    route = sorted(root.glob("routes_*"))[0]
    setting = route_setting(route, render=False)
    return setting, expert_episode(setting)


def test_the_expert_waypoints_complete_a_route_with_no_infraction_twice_alike(tiny_route):
    from lit_modules.drive.policies import LoggedExpertPolicy
    from lit_modules.drive.routes import drive

    setting, expert = tiny_route
    runs = [drive(setting, expert, LoggedExpertPolicy(expert), DriveLimits(warm_frames=5))]
    runs.append(drive(setting, expert, LoggedExpertPolicy(expert), DriveLimits(warm_frames=5)))
    first = runs[0]
    assert first.ending == "completed" and first.completion == 100.0 and first.infractions == []
    assert first.score == 100.0 and first.route == setting.path.name
    assert np.array_equal(first.path, runs[1].path)  # same seed: the same drive
    # The controller tracks the log: the driven path stays within 1 m of the expert's.
    logged = np.array([(f.ego.x, f.ego.y) for f in expert.frames])
    gaps = [np.hypot(*(logged - p).T).min() for p in first.path]
    assert max(gaps) < 1.0, max(gaps)


def test_past_the_logs_end_the_expert_path_goes_on_along_the_plan():
    from lit_modules.drive.policies import CRAWL_MPS, extended_path

    plan = np.array([[x, 0.0] for x in range(6)] + [[5.0, 1.0], [5.0, 2.0]])
    standing = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])  # ends standing at x = 1
    path = extended_path(standing, plan)
    assert CRAWL_MPS == 2.0  # 0.2 m per 0.1 s frame over the 6 m of plan left
    np.testing.assert_allclose(path[:3], standing)
    assert len(path) == 3 + 30
    np.testing.assert_allclose(path[3], [1.2, 0.0], atol=1e-9)
    np.testing.assert_allclose(path[-1], [5.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(np.hypot(*np.diff(path[2:], axis=0).T), 0.2, atol=1e-9)
    moving = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]])  # 5 m/s at the end
    assert len(extended_path(moving, plan)) == 3 + 12  # 0.5 m a frame


def test_a_driver_that_never_moves_is_blocked(tiny_route):
    from lit_modules.drive.policies import StopPolicy
    from lit_modules.drive.routes import drive

    setting, expert = tiny_route
    # The tiny route's own time limit (0.8 s per metre plus 5 s) comes before 60 s still.
    result = drive(setting, expert, StopPolicy(), DriveLimits(warm_frames=5))
    assert result.ending == "timeout" and result.completion < 30.0
    assert 5.0 < result.duration_s < 60.0 and not result.success
    result = drive(setting, expert, StopPolicy(), DriveLimits(warm_frames=5, max_seconds=90.0))
    assert result.ending == "blocked" and result.completion < 30.0
    assert 60.0 <= result.duration_s < 61.0 and result.score == result.completion


class OffRoadPolicy:
    """Waypoints 5 m/s straight across the road, 60 degrees left of the ego's heading at
    handover: it leaves the lanes and the network. It notes SUMO's lane of the ego at every
    step (the policy runs inside the simulator's process)."""

    needs_images = False
    name = "off_road"

    def reset(self) -> None:
        self.heading, self.lanes = None, []

    def waypoints(self, obs) -> np.ndarray:
        import libsumo

        from datamodules.constants import WAYPOINT_STEP_S, T
        from datamodules.sim.episode import EGO_ID
        from lit_modules.drive.episode import to_ego

        self.lanes.append(libsumo.vehicle.getLaneID(EGO_ID))
        s = obs.state
        if self.heading is None:
            self.heading = s.yaw + math.radians(60.0)
        steps = 5.0 * WAYPOINT_STEP_S * np.arange(1, T + 1)[:, None]
        points = np.array([s.x, s.y]) + steps * [math.cos(self.heading), math.sin(self.heading)]
        return to_ego(points, s)


def test_a_driver_leaving_the_network_stays_on_sumos_lanes_and_deviates(tiny_route, monkeypatch):
    """SUMO never holds the ego off its network (libsumo crashes a step after that, in its
    pedestrian model): beyond the road it is placed on the nearest lane while the drive is
    scored on the ego's own pose, which leaves the lanes and ends 30 m off the route. With
    no lane within the placement radius the drive ends as a route deviation at once."""
    from lit_modules.drive import episode
    from lit_modules.drive.routes import drive

    setting, expert = tiny_route
    policy = OffRoadPolicy()
    result = drive(setting, expert, policy, DriveLimits(warm_frames=5))
    assert result.ending == "route_deviation", result.ending
    assert len(policy.lanes) == result.steps - 5 and "" not in policy.lanes
    assert result.outside_lanes_m > 0 and result.completion < 100.0
    plan = expert.plan.points
    assert np.hypot(*(plan - result.path[-1]).T).min() > 25.0  # the ego's pose left the route
    monkeypatch.setattr(episode, "PLACE_MATCH_M", 1.0)  # no lane within 1 m: out at once
    near = drive(setting, expert, OffRoadPolicy(), DriveLimits(warm_frames=5))
    assert near.ending == "route_deviation" and near.steps < result.steps
    assert np.hypot(*(plan - near.path[-1]).T).min() < 15.0


def test_a_trained_model_drives_and_contracts_are_checked(tiny_dataset, ladder):
    from lit_modules.drive.policies import ModelPolicy
    from lit_modules.drive.routes import drive, expert_episode, route_setting

    _, out, rc = ladder
    assert rc == 0
    runs = out / "runs"
    root, _ = tiny_dataset
    setting = route_setting(sorted(root.glob("routes_*"))[1], render=True)
    expert = expert_episode(setting)
    ckpt = runs / "ru_sidecar" / "seed0" / "checkpoints" / "best.ckpt"
    results = [
        drive(setting, expert, ModelPolicy(ckpt, setting.resolution), DriveLimits(8.0, 5))
        for _ in range(2)
    ]
    assert results[0].steps > 50 and 0.0 <= results[0].score <= 100.0
    assert np.array_equal(results[0].path, results[1].path)  # same checkpoint, same drive
    with pytest.raises(ConfigError, match="not deployable"):
        ModelPolicy(runs / "sim_state" / "seed0" / "checkpoints" / "best.ckpt", (128, 96))
    with pytest.raises(ConfigError, match="at least at its input size"):
        ModelPolicy(ckpt, (32, 24))


def test_routes_the_simulator_did_not_make_are_refused(ladder):
    from lit_modules.drive.routes import route_setting

    root, _, _ = ladder
    route = sorted(p for p in Path(root).iterdir() if p.is_dir())[0]
    with pytest.raises(DataError, match="only routes generated by the embedded simulator"):
        route_setting(route)
    assert drive_cli.main(["--reference", "nope", "--data", str(root), "--out", "x"]) == 2


def _row(route, score, completion, ending="completed", infractions=(), km=1.0, **extra) -> dict:
    return {
        "route": route,
        "town": "town01",
        "weather": 0,
        "ending": ending,
        "driving_score": score,
        "route_completion": completion,
        "penalty": score / completion if completion else 1.0,
        "duration_s": 10.0,
        "distance_m": km * 1000.0,
        "outside_lanes_m": 0.0,
        "outside_lanes_pct": 0.0,
        "success": ending == "completed" and not infractions,
        "steps": 100,
        "infractions": [
            {"kind": k, "time_s": 1.0, "x": 0, "y": 0, "other": ""} for k in infractions
        ],
        "path": [[0.0, 0.0], [5.0, 1.0]],
        "expert_path": [[0.0, 0.0], [5.0, 0.0]],
        **extra,
    }


def _scenario(route, ability, success) -> dict:
    ending = "completed" if success else "blocked"
    row = _row(route, 100.0 if success else 20.0, 100.0 if success else 20.0, ending)
    return row | {"scenario": f"{route}@{ability}", "ability": ability, "success": success}


def test_closed_loop_analysis_by_hand(tmp_path):
    from reports.analysis import bootstrap_ci
    from reports.closed_loop import (
        closed_loop_table,
        load_drives,
        paired_scores,
        route_score_correlation,
        run_score_correlation,
    )
    from reports.variance_components import two_level_bootstrap_ci

    write = drive_cli.write_records
    write(
        tmp_path,
        "ru_sidecar_seed0",
        {},
        [
            _row("a", 60.0, 100.0, infractions=["collision_vehicle"]),
            _row("b", 80.0, 80.0, "blocked"),
        ],
    )
    write(
        tmp_path,
        "ru_sidecar_seed1",
        {},
        [_row("a", 100.0, 100.0), _row("b", 40.0, 40.0, "timeout")],
    )
    write(
        tmp_path,
        "wp_student_seed0",
        {},
        [_row("a", 50.0, 50.0, "blocked"), _row("b", 70.0, 100.0, infractions=["red_light"])],
    )
    write(tmp_path, "expert_waypoints", {}, [_row("a", 100.0, 100.0), _row("b", 100.0, 100.0)])
    drives = load_drives(tmp_path)
    assert set(drives) == {
        ("ru_sidecar", 0),
        ("ru_sidecar", 1),
        ("wp_student", 0),
        ("expert_waypoints", None),
    }
    table = {r["config"]: r for r in closed_loop_table(drives)}
    ru = table["ru_sidecar"]
    # Seed means 70 and 70: mean 70, std 0; completion (90 + 70) / 2 = 80, std sqrt(200).
    assert ru["driving_score"] == 70.0 and ru["driving_score_std"] == 0.0
    assert ru["route_completion"] == 80.0 and ru["route_completion_std"] == pytest.approx(200**0.5)
    assert ru["completed"] == 0.5 and ru["km"] == 4.0
    assert ru["per_100km"]["collision_vehicle"] == pytest.approx(25.0)  # 1 per 4 km
    assert table["wp_student"]["per_100km"]["red_light"] == pytest.approx(50.0)

    def two_level(grid):
        return two_level_bootstrap_ci(grid, 10_000, 0)

    (p,) = paired_scores(drives, [("ru_sidecar", "wp_student")], bootstrap_ci, two_level)
    # Paired over seed 0 only (the control's seed 1 is not driven yet): 60 - 50, 80 - 70.
    assert p["seeds"] == [0] and p["mean_delta"] == pytest.approx(10.0) and p["wins"] == 2
    assert (p["ci_low"], p["ci_high"]) == pytest.approx((10.0, 10.0))
    assert p["ci_seed_route_low"] is None  # one seed: no seed-aware interval
    write(tmp_path, "wp_student_seed1", {}, [_row("a", 80.0, 80.0), _row("b", 60.0, 60.0)])
    (p,) = paired_scores(
        load_drives(tmp_path), [("ru_sidecar", "wp_student")], bootstrap_ci, two_level
    )
    # d[seed, route] = [[10, 10], [100 - 80, 40 - 60]] = [[10, 10], [20, -20]]: route means
    # 15 and -5. Resampling seed 1 twice and route b twice (p = 1/16 > 2.5 %) gives -20,
    # seed 1 and route a twice +20, so the seed × route interval is [-20, +20].
    assert p["seeds"] == [0, 1] and p["mean_delta"] == pytest.approx(5.0) and p["wins"] == 1
    assert (p["ci_low"], p["ci_high"]) == pytest.approx((-5.0, 15.0))
    assert (p["ci_seed_route_low"], p["ci_seed_route_high"]) == pytest.approx((-20.0, 20.0))
    rho = route_score_correlation(drives, {"ru_sidecar": {"a": 1.0, "b": 2.0}})
    assert rho == {"ru_sidecar": None}  # under three routes: no correlation
    # Across runs: FDE 2, 1, 3 against mean scores 70, 70, 60 (a run not driven is left
    # out). Ranks 2, 1, 3 and 2.5, 2.5, 1: covariance -1.5, norms sqrt(2), sqrt(1.5).
    fde = {("ru_sidecar", 0): 2.0, ("ru_sidecar", 1): 1.0, ("wp_student", 0): 3.0}
    across = run_score_correlation(drives, {**fde, ("plain_wp", 0): 9.0})
    assert across["runs"] == 3 and across["rho"] == pytest.approx(-1.5 / 3**0.5, abs=1e-5)


def test_route_score_correlation_ranks_tied_scores_alike_in_any_order():
    """Driving scores tie at 0 and 100: tied routes share their average rank, so the
    correlation cannot depend on the order the routes come in."""
    from reports.closed_loop import _spearman

    fde = np.array([1.0, 2.0, 3.0, 4.0])
    score = np.array([0.0, 0.0, 100.0, 100.0])
    # Ranks 1..4 against 1.5, 1.5, 3.5, 3.5: covariance 4, norms sqrt(5) and 2.
    assert _spearman(fde, score) == pytest.approx(2 / 5**0.5)
    assert _spearman(fde[::-1].copy(), score[::-1].copy()) == pytest.approx(2 / 5**0.5)
    assert _spearman(fde, np.array([100.0, 0.0, 100.0, 0.0])) == pytest.approx(-1 / 5**0.5)
    assert _spearman(fde, np.full(4, 100.0)) is None  # every drive scored alike


def test_wilson_interval_by_hand_and_at_its_bounds():
    """No success in 18 (the red-light runners of one seed) reads [0, 17.6] %, never a
    negative lower bound that prints as "-0 %"; all 18 reads [82.4, 100] %."""
    from reports.closed_loop import wilson_ci

    z2 = 1.959964**2
    assert wilson_ci(0, 18) == (0.0, pytest.approx(z2 / (18 + z2)))
    assert wilson_ci(18, 18) == (pytest.approx(18 / (18 + z2)), 1.0)
    assert math.copysign(1.0, wilson_ci(0, 18)[0]) == 1.0
    assert f"{100 * wilson_ci(0, 18)[0]:.0f}" == "0"
    assert wilson_ci(5, 20) == pytest.approx((0.1119, 0.4687), abs=1e-4)
    assert all(math.isnan(x) for x in wilson_ci(0, 0))


def _write_log(route: Path, frames: list[tuple[dict, dict]]) -> None:
    for folder in ("measurements", "sim_state"):
        (route / folder).mkdir(parents=True)
    for i, (m, sim) in enumerate(frames):
        (route / "measurements" / f"{i:04d}.json").write_text(json.dumps(m))
        (route / "sim_state" / f"{i:04d}.json").write_text(json.dumps(sim))


def test_scenarios_start_before_each_abilitys_first_usable_interaction(tmp_path):
    from lit_modules.drive.scenarios import find_scenarios

    def frame(i: int) -> tuple[dict, dict]:
        m = {
            "x": float(i),  # 1 m per frame: frame i has driven i metres
            "y": 0.0,
            "command": 1 if i >= 112 else 4,
            "is_junction": i >= 112 or 40 <= i < 45,  # the early junction goes straight
            "is_red_light_present": [7] if 50 <= i < 60 or 100 <= i < 110 else [],
            "is_pedestrian_present": [9] if 25 <= i < 30 or 80 <= i < 90 else [],
            "is_bike_present": [],
        }
        braking = 105 <= i < 110
        sim = {"leader_kind": "vehicle" if i >= 100 else None, "accel": -3.0 if braking else 0.0}
        return m, sim

    route = tmp_path / "route"
    _write_log(route, [frame(i) for i in range(120)])
    found = {s.ability: s for s in find_scenarios(route, warm_frames=10)}
    # Takeover 3 s (30 frames) before the onset; at most 100 m; 119 m logged in all.
    assert found["red_light"].onset == 50 and found["red_light"].handover == 20
    assert found["red_light"].length_m == pytest.approx(99.0)
    # The first pedestrian (frame 25) leaves no history before its takeover: the next one.
    assert found["pedestrian_crossing"].handover == 50
    assert found["pedestrian_crossing"].length_m == pytest.approx(69.0)
    assert found["braking_lead"].onset == 105 and found["braking_lead"].length_m == 44.0
    # The left turn at frame 112 leaves 119 - 82 = 37 m >= 30 m.
    assert found["unprotected_turn"].handover == 82
    assert "cyclist_ahead" not in found and found["red_light"].name == "route@red_light"
    (route / "sim_state" / "0003.json").unlink()
    with pytest.raises(DataError, match="120 measurements and 119 sim_state"):
        find_scenarios(route, warm_frames=10)


def test_a_scenario_replays_the_log_then_is_scored_from_its_start(tiny_route):
    from lit_modules.drive.policies import LoggedExpertPolicy, StopPolicy
    from lit_modules.drive.routes import drive
    from lit_modules.drive.scenarios import find_scenarios

    setting, expert = tiny_route
    scenario = find_scenarios(setting.path, warm_frames=5)[0]
    start = scenario.handover - 5
    limits = DriveLimits(warm_frames=5, start_frame=start, length_m=scenario.length_m)
    result = drive(setting, expert, LoggedExpertPolicy(expert), limits)
    assert result.ending == "completed" and result.completion == 100.0 and not result.infractions
    # The drive starts where the logged expert was at the start frame, and is short.
    first = expert.frames[start].ego
    assert np.hypot(result.path[0][0] - first.x, result.path[0][1] - first.y) < 1e-6
    assert result.steps < len(expert.frames) - start
    logged = np.array([(f.ego.x, f.ego.y) for f in expert.frames[start:]])
    rest = float(np.hypot(*np.diff(logged, axis=0).T).sum())
    # Scored to within the completion margin of length_m metres along the route plan.
    assert scenario.length_m - 8.0 < result.distance_m < rest
    # Scored from the handover: with ten history frames and 20 m to drive, the policy
    # itself drives the 20 m, less the 3 m completion margin (distance_m is the policy's;
    # crediting the history would end the drive 4-5 m early).
    warm = 10
    begin = scenario.handover - warm
    logged = np.array([(f.ego.x, f.ego.y) for f in expert.frames[begin : scenario.handover + 1]])
    history = float(np.hypot(*np.diff(logged, axis=0).T).sum())
    assert history > 3.0  # the expert is moving before the handover
    limits = DriveLimits(warm_frames=warm, start_frame=begin, length_m=20.0)
    short = drive(setting, expert, LoggedExpertPolicy(expert), limits)
    assert short.ending == "completed"
    assert 20.0 - 3.0 - 1.5 < short.distance_m < 20.0 + 1.5
    stopped = drive(setting, expert, StopPolicy(), limits)
    assert stopped.ending in ("blocked", "timeout") and stopped.completion < 50.0


def test_the_report_shows_the_scenario_suite_paths_and_videos(ladder, tmp_path):
    from PIL import Image

    from reports.__main__ import main as reports_main
    from reports.build import build_report
    from reports.markdown import results_markdown

    _, out, rc = ladder
    assert rc == 0
    lad = tmp_path / "ladder"
    shutil.copytree(out / "records", lad / "records")
    routes = lad / "closed_loop"
    crash = {"kind": "collision_vehicle", "time_s": 1.0, "x": 4.0, "y": 1.0, "other": "v1"}
    ru = [_row("a", 60.0, 100.0, video="a.webp"), _row("b", 80.0, 80.0, "blocked")]
    ru[0] |= {"infractions": [crash], "success": False}
    drive_cli.write_records(routes, "ru_sidecar_seed0", {}, ru)
    drive_cli.write_records(
        routes, "expert_waypoints", {}, [_row("a", 100.0, 100.0), _row("b", 100.0, 100.0)]
    )
    frames = [Image.new("RGB", (32, 24), (10 * i, 0, 0)) for i in range(4)]
    (routes / "ru_sidecar_seed0").mkdir(exist_ok=True)
    write_webp(frames, routes / "ru_sidecar_seed0" / "a.webp")
    suite = lad / "closed_loop_scenarios"
    seed0 = [_scenario("a", "red_light", True), _scenario("a", "braking_lead", False)]
    seed1 = [_scenario("a", "red_light", False), _scenario("a", "braking_lead", False)]
    drive_cli.write_records(
        suite, "ru_sidecar_seed0", {}, [*seed0, _scenario("b", "red_light", True)]
    )
    drive_cli.write_records(
        suite, "ru_sidecar_seed1", {}, [*seed1, _scenario("b", "red_light", True)]
    )
    drive_cli.write_records(
        lad / "closed_loop_scripted",
        "expert",
        {},
        [_scenario("a", "lead_brake", True), _scenario("b", "lead_brake", False)],
    )
    results = lad / "results.json"
    assert reports_main(["analyze", "--records", str(lad / "records"), "--out", str(results)]) == 0
    closed = json.loads(results.read_text())["closed_loop"]
    (expert,) = closed["scripted"]
    brake = expert["per_ability"]["lead_brake"]  # 1 of 2: Wilson [0.0945, 0.9055]
    assert brake["success"] == 0.5 and brake["ci_low"] == pytest.approx(0.0945, abs=1e-3)
    assert closed["scripted_kinds"] == ["lead_brake"]
    (ru_suite,) = [r for r in closed["scenarios"] if r["config"] == "ru_sidecar"]
    # Seeds: 2 of 3 and 1 of 3 scenarios succeed; red lights 2 of 2 and 1 of 2.
    assert ru_suite["success"] == pytest.approx(0.5) and ru_suite["scenarios"] == 3
    assert ru_suite["success_std"] == pytest.approx(np.std([2 / 3, 1 / 3], ddof=1))
    red = ru_suite["per_ability"]["red_light"]
    assert red["success"] == 0.75 and red["scenarios"] == 2
    # Wilson's interval of 3 successes in 4 (pooled over the seeds), by hand.
    assert (red["ci_low"], red["ci_high"]) == pytest.approx((0.3006, 0.9544), abs=1e-3)
    assert ru_suite["per_ability"]["braking_lead"]["success"] == 0.0
    assert closed["abilities"] == ["braking_lead", "red_light"]
    assert closed["fde_model_spearman"] == {"runs": 1, "rho": None}  # one driven run
    table = results_markdown(json.loads(results.read_text()))
    # Seed 0's routes: scores 60 and 80, completion 100 and 80, one completed (with a crash).
    assert (
        "| RU-sidecar, no teacher (`ru_sidecar`) | 1 | 2 | 70.0 | 90.0 | 50.0 % | 0.0 % |" in table
    )
    assert "| `expert` | 1 | 2 | 50.0 % | 50 % [9, 91] |" in table
    page = build_report(results, lad / "records", tmp_path / "site", gallery=1, name="cl")
    html = page.read_text()
    assert 'id="scenario-table"' in html and 'id="infraction-figure"' in html
    assert 'id="scripted-table"' in html and 'id="closed-loop-model-correlation"' in html
    assert (page.parent / "figures" / "infractions.png").exists()
    # Route a first: the drivers differ most there (60 against 100).
    assert "figures/trajectory_0.png" in html and "a: the logged expert" in html
    video = page.parent / "videos" / "ru_sidecar_seed0_a.webp"
    assert video.exists() and Image.open(video).n_frames == 4


def test_the_drive_cli_writes_both_suites_and_the_recording_scores_clean(tmp_path):
    from dataclasses import replace

    import pyarrow.parquet as pq

    from datamodules.sidecar.build import build_labels
    from datamodules.sim.generate import generate
    from datamodules.sim.presets import get_preset

    root = tmp_path / "tiny10"
    generate(root, replace(get_preset("tiny"), routes=10), seed=0, progress=False)
    build_labels(root, progress=False)
    out = tmp_path / "drives"
    args = ["--reference", "expert", "stop", "--data", str(root), "--out", str(out)]
    assert drive_cli.main([*args, "--split", "val"]) == 0
    expert = pq.read_table(out / "closed_loop" / "expert.parquet").to_pylist()
    # SUMO's own ego, scored by the monitor: the recording is completed with no infraction.
    assert [(r["ending"], r["driving_score"], r["infractions"]) for r in expert] == [
        ("completed", 100.0, "[]")
    ]
    # ... and drives exactly the logged path (until within the completion margin of its end).
    driven = expert[0]["path"]
    assert 0 < len(driven) <= len(expert[0]["expert_path"])
    assert np.allclose(driven, expert[0]["expert_path"][: len(driven)], atol=0.011)
    stop = pq.read_table(out / "closed_loop" / "stop.parquet").to_pylist()
    assert stop[0]["ending"] in ("blocked", "timeout") and stop[0]["driving_score"] < 50.0
    # A second run drives nothing again (every result is on disk).
    before = (out / "closed_loop" / "expert" / f"{expert[0]['route']}.json").stat().st_mtime_ns
    assert drive_cli.main([*args, "--split", "val"]) == 0
    after = (out / "closed_loop" / "expert" / f"{expert[0]['route']}.json").stat().st_mtime_ns
    assert before == after
