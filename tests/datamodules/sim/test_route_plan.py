"""LMDrive's route planners and the dense route plan on constructed routes."""

from __future__ import annotations

import numpy as np

from datamodules.lmdrive.conventions import RoadOption
from datamodules.sim.route_plan import (
    COMMAND_PRE_JUNCTION_M,
    DensePlan,
    ExpertPlanners,
    LaneVisit,
    RoutePlanner,
    build_dense_plan,
    downsample,
)


def _straight_plan(n: int) -> DensePlan:
    pts = np.stack([np.arange(n, dtype=float), np.zeros(n)], axis=1)
    return DensePlan(pts, np.full(n, int(RoadOption.LANEFOLLOW)))


def test_route_planner_pops_to_farthest_node_within_min_distance():
    pts = np.array([[0.0, 0], [5, 0], [10, 0], [15, 0], [40, 0], [80, 0]])
    planner = RoutePlanner(list(range(6)), pts, 7.5, 25.0)
    # At x=8: nodes 1 (3 m) and 2 (2 m) are within 7.5 m; the farthest in range wins... by
    # distance to the ego, so node 1 (3 m) is popped to and route[1] is node 2.
    # At x=8 nodes 1, 2 and 3 lie within 7.5 m; node 3 (7 m) is the farthest of them, so the
    # route is popped up to it and route[1], the target, is node 4.
    route = planner.run_step(np.array([8.0, 0.0]))
    assert list(route)[:2] == [3, 4]
    # Nothing new within 7.5 m at x=16: the route stays.
    route = planner.run_step(np.array([16.0, 0.0]))
    assert list(route)[:2] == [3, 4]
    route = planner.run_step(np.array([33.0, 0.0]))
    assert list(route)[:2] == [4, 5]
    # Never fewer than two nodes.
    for x in (45.0, 79.0, 90.0):
        route = planner.run_step(np.array([x, 0.0]))
    assert len(route) == 2


def test_downsample_keeps_option_changes_and_every_50m():
    plan = _straight_plan(130)
    plan.options[70:80] = int(RoadOption.LEFT)
    keep = downsample(plan)
    assert keep[0] == 0 and keep[-1] == 129
    assert {69, 70, 79, 80} <= set(keep)
    gaps = np.diff(keep)
    assert gaps.max() <= 52


def test_dense_plan_options_spread_before_junction():
    shapes = {
        "a_0": np.array([[0.0, 0.0], [40.0, 0.0]]),
        ":j_0": np.array([[40.0, 0.0], [45.0, 2.0], [47.0, 7.0]]),
        "b_0": np.array([[47.0, 7.0], [47.0, 40.0]]),
    }
    visits = [
        LaneVisit("a_0", 0.0, 40.0),
        LaneVisit(":j_0", 0.0, 1e9, RoadOption.LEFT),
        LaneVisit("b_0", 0.0, 1e9),
    ]
    plan = build_dense_plan(visits, shapes)
    d = np.linalg.norm(np.diff(plan.points, axis=0), axis=1)
    assert np.all(d <= 1.0 + 1e-9)
    np.testing.assert_allclose(d[:35], 1.0)
    left = np.nonzero(plan.options == int(RoadOption.LEFT))[0]
    # The turn is announced COMMAND_PRE_JUNCTION_M before the junction entry at x = 40.
    assert abs(plan.points[left[0]][0] - (40.0 - COMMAND_PRE_JUNCTION_M)) <= 1.0
    assert np.all(plan.points[left[-1] + 1 :, 1] > 6.9)
    assert plan.options[-1] == int(RoadOption.LANEFOLLOW)
    assert plan.points[-1][1] > 30


def test_lane_change_marks_change_option():
    shapes = {
        "e_1": np.array([[0.0, 0.0], [100.0, 0.0]]),
        "e_2": np.array([[0.0, 3.2], [100.0, 3.2]]),
    }
    visits = [LaneVisit("e_1", 0.0, 45.0), LaneVisit("e_2", 55.0, 100.0, RoadOption.CHANGELANELEFT)]
    plan = build_dense_plan(visits, shapes)
    change = np.nonzero(plan.options == int(RoadOption.CHANGELANELEFT))[0]
    assert len(change) > 0
    assert plan.points[change[0]][0] < 45.0
    assert plan.points[-1][1] == 3.2


def test_expert_planners_give_target_in_range():
    plan = _straight_plan(200)
    planners = ExpertPlanners(plan)
    for x in np.arange(0.0, 150.0, 0.7):
        step = planners.step(np.array([x, 0.0]))
        dist = step.target[0] - x
        # Nodes of the downsampled plan lie at most 51 m apart; the target is the first node
        # beyond the one within 7.5 m, as in LMDrive's collection agent.
        assert 0.0 < dist <= 51.0 + 7.5
        assert len(step.future) == 50 or step.future[-1][0] == 199
        assert step.future[0][0] - x <= 4.0 + 1e-9
