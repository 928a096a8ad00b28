"""Scripted scenarios: where each type can trigger, how instances are drawn, and a
scripted braking car that SUMO's own ego stops behind while an oblivious driver hits it."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from lit_modules.drive import scripted


@pytest.fixture(scope="module")
def grid_net(town_cache):
    from datamodules.sim.episode import TownNetwork
    from datamodules.sim.towns import build_town, get_town

    return TownNetwork(build_town(get_town("grid"))).net


def _angle(net, a: str, b: str) -> float:
    """Degrees between the directions two edges enter their end nodes."""
    off = scripted._heading_in(net.getEdge(a)) - scripted._heading_in(net.getEdge(b))
    return abs(math.degrees((off + math.pi) % (2 * math.pi) - math.pi))


def test_junction_kinds_find_the_roads_their_interaction_needs(grid_net):
    net = grid_net
    approach, left_exit = net.getEdge("B1B2"), net.getEdge("B2A2")  # north, then west
    assert scripted._turn(approach, left_exit) == "l"
    left = scripted._junction_setting("unprotected_left", approach, left_exit, net)
    assert _angle(net, left["opposite"], "B1B2") > 150.0
    assert net.getEdge(left["opposite"]).getToNode().getID() == "B2"
    assert scripted._turn(net.getEdge(left["opposite"]), net.getEdge(left["opposite_exit"])) == "s"
    runner = scripted._junction_setting("red_light_runner", approach, left_exit, net)
    assert 60.0 <= _angle(net, runner["crossing"], "B1B2") <= 120.0
    ped = scripted._junction_setting("pedestrian_crossing", approach, left_exit, net)
    crossing = net.getEdge(ped["crossing"])
    assert crossing.getFunction() == "crossing" and left_exit in crossing.getCrossingEdges()
    assert ped["sidewalk"] == "B2A2" and len(ped["crossing_shape"]) == 2
    merge = scripted._junction_setting("merge_flow", approach, left_exit, net)
    assert merge["exit"] == "B2A2" and net.getLane(f"B2A2_{merge['exit_lane']}").allows("passenger")
    # Straight on, no left turn to make and no flow to merge into.
    straight = net.getEdge("B2B3")
    assert scripted._junction_setting("unprotected_left", approach, straight, net) is None
    assert scripted._junction_setting("merge_flow", approach, straight, net) is None


@pytest.fixture(scope="module")
def tiny_route_path(tiny_dataset):
    root, _ = tiny_dataset
    return sorted(root.glob("routes_*"))[0]


def test_instances_are_drawn_where_the_type_can_play_and_from_the_seed(
    tiny_route_path, grid_net, monkeypatch
):
    import json

    # The tiny routes are 40 m long: a 1 s lead and 10 m after the trigger.
    monkeypatch.setattr(scripted, "AFTER_M", 10.0)
    monkeypatch.setattr(scripted, "LEAD_S", 1.0)
    route = tiny_route_path
    edges = json.loads((route / "meta.json").read_text())["ego_route_edges"]
    view = scripted.log_view(route)
    plan = scripted.plan_scripted(route, grid_net, edges, ["lead_brake"], 3, 0, warm_frames=2)
    assert len(plan) == 3
    for s in plan:
        f = s.trigger_frame
        lane = grid_net.getLane(view.lane[f])
        assert not view.lane[f].startswith(":") and view.speed[f] >= scripted.MIN_MOVING_MPS
        assert lane.getLength() - view.lane_pos[f] >= 45.0
        assert s.handover == f - 10 and s.handover >= 2
        assert s.length_m == pytest.approx(view.driven[f] - view.driven[s.handover] + 10.0)
        assert 12.0 <= s.params["gap_m"] <= 20.0 and 4.0 <= s.params["decel"] <= 6.0
    # Triggers 10 m apart, or a place again with new timings where places run out; the
    # same seed draws the same, another seed not.
    triggers = sorted({s.trigger_frame for s in plan})
    assert all(view.driven[b] - view.driven[a] >= 10.0 for a, b in itertools.pairwise(triggers))
    again = scripted.plan_scripted(route, grid_net, edges, ["lead_brake"], 3, 0, warm_frames=2)
    assert again == plan
    other = scripted.plan_scripted(route, grid_net, edges, ["lead_brake"], 3, 1, warm_frames=2)
    assert [s.params for s in other] != [s.params for s in plan]
    assert len({s.params["gap_m"] for s in plan}) == 3
    # No second lane on the grid: no cut-in, no obstacle to pass.
    assert scripted.plan_scripted(route, grid_net, edges, ["cut_in"], 3, 0, 2) == []


def test_sumos_ego_stops_behind_a_scripted_braking_car_an_oblivious_driver_hits(tiny_dataset):
    from lit_modules.drive.episode import DriveLimits
    from lit_modules.drive.policies import LoggedExpertPolicy
    from lit_modules.drive.routes import drive, expert_episode, route_setting

    root, _ = tiny_dataset
    route = sorted(root.glob("routes_*"))[0]
    view = scripted.log_view(route)
    trigger = next(f for f in range(len(view.speed)) if view.speed[f] >= 5.0)
    scenario = scripted.ScriptedScenario(
        route,
        "lead_brake",
        0,
        trigger_frame=trigger,
        handover=trigger - 10,
        length_m=float(view.driven[trigger] - view.driven[trigger - 10]) + 20.0,
        params={"gap_m": 10.0, "delay_s": 0.5, "decel": 5.0, "hold_s": 1.0},
    )
    setting = route_setting(route, render=False)
    expert = expert_episode(setting)
    runs = {}
    for name, sumo in (("sumo", True), ("oblivious", False)):
        director = scripted.Director(scenario)
        limits = DriveLimits(start_frame=scenario.handover, length_m=scenario.length_m)
        limits = DriveLimits(**{**limits.__dict__, "sumo_drives": sumo})
        runs[name] = (
            drive(setting, expert, LoggedExpertPolicy(expert), limits, director),
            director,
        )
    sumo, director = runs["sumo"]
    assert director.fired and sumo.ending == "completed" and sumo.success
    # The scripted car stood in the way: SUMO's ego slowed to a crawl behind it, where
    # the log (no such car) only sped up.
    speeds = np.hypot(*np.diff(sumo.path, axis=0).T) / 0.1
    assert speeds[10:].min() < 2.0 and view.speed[trigger:].min() >= 5.0
    oblivious, director = runs["oblivious"]
    assert director.fired
    hits = [i for i in oblivious.infractions if i.kind == "collision_vehicle"]
    assert hits and hits[0].other.startswith(scripted.PREFIX)
    assert not oblivious.success
