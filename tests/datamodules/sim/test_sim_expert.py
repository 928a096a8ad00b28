"""The expert ego reacts to road users and signals (SUMO's driver model, the project's options)."""

from __future__ import annotations

import libsumo
import pytest

from datamodules.sim.demand import Densities
from datamodules.sim.episode import EGO_ID, start_sumo
from datamodules.sim.towns import build_town, get_town

ROUTE = ["B0B1", "B1B2", "B2B3"]  # straight north through two signalised junctions


@pytest.fixture()
def empty_town(tmp_path):
    net = build_town(get_town("grid"))
    start_sumo(net, tmp_path, seed=1, densities=Densities(0.0, 0.0, 0.0), end_s=100.0)
    libsumo.route.add("r", ROUTE)
    yield
    libsumo.close()


def _steps(seconds: float) -> list[tuple[float, float]]:
    out = []
    for _ in range(round(seconds / 0.1)):
        libsumo.simulationStep()
        out.append((libsumo.vehicle.getSpeed(EGO_ID), libsumo.vehicle.getLanePosition(EGO_ID)))
    return out


def _lights_off():
    for tls in libsumo.trafficlight.getIDList():
        libsumo.trafficlight.setProgram(tls, "off")


def test_ego_brakes_behind_a_braking_lead(empty_town):
    _lights_off()
    libsumo.vehicle.add(
        "lead", "r", typeID="sedan", departPos="45", departSpeed="10", departLane="1"
    )
    libsumo.vehicle.add(EGO_ID, "r", typeID="ego", departPos="5", departSpeed="10", departLane="1")
    cruise = _steps(3.0)
    assert min(s for s, _ in cruise[10:]) > 8.0  # free following at speed
    libsumo.vehicle.setSpeed("lead", 0.0)
    after = _steps(8.0)
    assert after[-1][0] < 0.1, "ego did not stop behind the stopped lead"
    leader, gap = libsumo.vehicle.getLeader(EGO_ID, 50.0)
    # SUMO's gap excludes the ego's minGap: the bumpers stand minGap + gap apart.
    bumpers = gap + libsumo.vehicle.getMinGap(EGO_ID)
    assert leader == "lead" and 1.0 < bumpers < 6.0
    assert not libsumo.simulation.getCollisions()


def test_ego_keeps_speed_without_a_lead(empty_town):
    _lights_off()
    libsumo.vehicle.add(EGO_ID, "r", typeID="ego", departPos="5", departSpeed="10", departLane="1")
    run = _steps(6.0)
    assert min(s for s, _ in run[5:]) > 9.0


def test_ego_waits_at_red_light_and_goes_on_green(empty_town):
    libsumo.vehicle.add(EGO_ID, "r", typeID="ego", departPos="5", departSpeed="10", departLane="1")
    libsumo.simulationStep()
    tls, _, _, _ = libsumo.vehicle.getNextTLS(EGO_ID)[0]
    n = len(libsumo.trafficlight.getRedYellowGreenState(tls))
    libsumo.trafficlight.setRedYellowGreenState(tls, "r" * n)
    run = _steps(15.0)
    lane_len = libsumo.lane.getLength(libsumo.vehicle.getLaneID(EGO_ID))
    assert run[-1][0] < 0.1 and libsumo.vehicle.getRoadID(EGO_ID) == ROUTE[0]
    assert lane_len - 15.0 < run[-1][1] <= lane_len
    libsumo.trafficlight.setRedYellowGreenState(tls, "G" * n)
    go = _steps(6.0)
    assert go[-1][0] > 4.0


def test_left_and_right_turns_end_at_plus_and_minus_y(tmp_path):
    """A real SUMO turn through the writer's world -> GNSS/compass conversion and LMDrive's
    loader transform: a left turn ends at +y, a right turn at -y, forward is +x."""
    import numpy as np

    from datamodules.lmdrive.conventions import RoadOption, compass_from_world_yaw, gps_to_ego
    from datamodules.sim.episode import EpisodeRunner, EpisodeSpec, TownNetwork
    from datamodules.sim.writer import _gps, plan_steps

    net = build_town(get_town("grid"))
    town = TownNetwork(net)
    for edges, sign, option in (
        (("B1B2", "B2A2"), 1.0, RoadOption.LEFT),
        (("B1B2", "B2C2"), -1.0, RoadOption.RIGHT),
    ):
        spec = EpisodeSpec(
            net, 3, Densities(0.0, 0.0, 0.0), (0.0, 1e9), 400, 40, 1.0, route_edges=edges
        )
        episode = EpisodeRunner(town, spec, tmp_path).run()
        first, last = episode.frames[0], episode.frames[-1]
        theta = compass_from_world_yaw(-first.ego.yaw)
        end = gps_to_ego(
            np.array(_gps(last.ego.x, last.ego.y)), np.array(_gps(first.ego.x, first.ego.y)), theta
        )[0]
        assert end[0] > 20.0 and sign * end[1] > 20.0
        commands = {int(step.command) for step in plan_steps(episode)}
        assert int(option) in commands and int(RoadOption.LANEFOLLOW) in commands
