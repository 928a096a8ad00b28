"""The PDM-style score: the unrolling, the comfort bounds, the aggregation, and each
metric on a simulated route with road users, lanes and lights planted by hand."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from lit_modules.drive import pdm


def test_a_plan_is_unrolled_every_tenth_of_a_second_along_its_waypoints():
    plan = np.array([[1.0 * (j + 1), 0.0] for j in range(6)])  # 2 m/s straight ahead
    u = pdm.unroll(plan, np.array([10.0, 5.0, math.pi / 2]), speed=3.0)  # facing north
    assert len(u.x) == 31
    np.testing.assert_allclose(u.x, 10.0, atol=1e-9)
    np.testing.assert_allclose(u.y, 5.0 + 0.2 * np.arange(31), atol=1e-9)
    np.testing.assert_allclose(u.yaw, math.pi / 2, atol=1e-9)
    assert u.speed[0] == 3.0 and np.allclose(u.speed[1:], 2.0)
    # A plan that stands still keeps the ego's heading; a left step turns it.
    still = pdm.unroll(np.zeros((6, 2)), np.array([0.0, 0.0, 0.3]), speed=0.0)
    assert np.allclose(still.yaw, 0.3) and np.allclose(still.speed, 0.0)
    left = pdm.unroll(np.array([[0.0, 1.0]] * 6), np.zeros(3), speed=0.0)
    assert left.yaw[3] == pytest.approx(math.pi / 2) and left.yaw[10] == pytest.approx(math.pi / 2)


def test_comfort_bounds_by_hand():
    cruise = np.array([[5.0 * (j + 1), 0.0] for j in range(6)])  # 10 m/s
    assert pdm.comfortable(cruise)
    # Standing 0.5 s ago: 0 -> 10 m/s in 0.5 s is 20 m/s^2 (history comfort fails).
    assert not pdm.comfortable(cruise, before=np.array([0.0, 0.0]))
    assert pdm.comfortable(cruise, before=np.array([-5.0, 0.0]))
    # 2 m/s^2 each 0.5 s (speeds 1, 2, ..., 6 m/s): within +2.40; 3 m/s^2 is not.
    steps = np.cumsum([0.5 * (1 + j) for j in range(6)])
    assert pdm.comfortable(np.stack([steps, np.zeros(6)], axis=1))
    steps = np.cumsum([0.5 * (1 + 1.5 * j) for j in range(6)])
    assert not pdm.comfortable(np.stack([steps, np.zeros(6)], axis=1))
    # A 90 degree turn in one 0.5 s step at 10 m/s: yaw rate pi rad/s > 0.95.
    turn = np.array([[5.0, 0.0], [10.0, 0.0], [10.0, 5.0], [10.0, 10.0], [10.0, 15.0], [10, 20]])
    assert not pdm.comfortable(turn)


def test_pdms_and_epdms_aggregate_as_navsim_does():
    ones = dict.fromkeys(pdm.METRICS, 1.0)
    assert pdm.pdms(ones) == 1.0 and pdm.epdms(ones, ones) == 1.0
    assert pdm.pdms({**ones, "ttc": 0.0}) == pytest.approx(7 / 12)
    assert pdm.pdms({**ones, "ep": 0.5, "c": 0.0}) == pytest.approx(7.5 / 12)
    assert pdm.pdms({**ones, "nc": 0.0}) == 0.0
    assert pdm.epdms({**ones, "ddc": 0.5, "hc": 0.0}, ones) == pytest.approx(0.5 * 12 / 14)
    # A metric the human fails too counts 1 for the agent (NAVSIM's filter).
    assert pdm.epdms({**ones, "tlc": 0.0, "lk": 0.0}, {**ones, "tlc": 0.0, "lk": 0.0}) == 1.0
    assert pdm.epdms({**ones, "tlc": 0.0}, ones) == 0.0
    # EP: over the larger compliant progress, 1 when nobody makes 5 m.
    assert pdm._progress_score(10.0, True, 20.0, True) == 0.5
    assert pdm._progress_score(10.0, True, 20.0, False) == 1.0
    assert pdm._progress_score(3.0, True, 4.0, True) == 1.0
    assert pdm._progress_score(30.0, False, 20.0, True) == 1.0  # clipped at 1


@pytest.fixture(scope="module")
def scored_route(tiny_dataset):
    root, _ = tiny_dataset
    route = sorted(root.glob("routes_*"))[0]
    log = pdm.load_route_log(route)
    lanes, lines = pdm.town_geometry(route)
    return route, log, lanes, lines


def _moving_frame(log, min_m: float = 15.0) -> int:
    """A frame whose logged 3 s ahead drive at least ``min_m`` metres."""
    for f in range(5, len(log.ego) - 31):
        if np.hypot(*(log.ego[f + 30, :2] - log.ego[f, :2])) >= min_m:
            return f
    pytest.skip("the tiny route never drives 15 m in 3 s")


def test_the_logged_expert_scores_full_marks_against_itself(scored_route):
    _, log, lanes, lines = scored_route
    scorer = pdm.Scorer(log, lanes, lines)
    frame = _moving_frame(log)
    plan = pdm.logged_plan(log, frame)
    out = pdm.score_sample(scorer, frame, plan, plan)
    assert out["epdms"] == 1.0  # every metric it fails, it fails as the human
    assert out["nc"] == out["dac"] == out["ddc"] == out["ep"] == 1.0
    assert out["progress_m"] >= 15.0 - 0.5
    # Standing still while the expert drives on: no progress, and NAVSIM's EP is 0.
    still = pdm.score_sample(scorer, frame, np.zeros((6, 2)), plan)
    assert still["ep"] == 0.0 and still["progress_m"] == 0.0
    assert still["pdms"] <= 7 / 12 + 1e-9 and still["epdms"] <= 9 / 14 + 1e-9
    # Veering 12 m to the left leaves the drivable lanes.
    veer = plan + np.stack([np.zeros(6), 2.0 * np.arange(1, 7)], axis=1)
    off = pdm.score_sample(scorer, frame, veer, plan)
    assert off["dac"] == 0.0 and off["pdms"] == 0.0 and off["epdms"] == 0.0


def test_a_stopped_car_on_the_path_is_an_at_fault_collision(scored_route):
    _, log, lanes, lines = scored_route
    frame = _moving_frame(log)
    plan = pdm.logged_plan(log, frame)
    # Park a car where the expert is 3 s on (at least 15 m ahead), for the whole horizon.
    x, y, yaw = log.ego[frame + 30]
    users = list(log.users)
    for f in range(frame, frame + 31):
        u = users[f]
        users[f] = pdm.RoadUsers(
            ids=np.append(u.ids, 9999),
            xy=np.vstack([u.xy, [[x, y]]]),
            yaw=np.append(u.yaw, yaw),
            length=np.append(u.length, 4.6),
            width=np.append(u.width, 1.85),
            speed=np.append(u.speed, 0.0),
        )
    scorer = pdm.Scorer(replace(log, users=users), lanes, lines)
    hit = pdm.score_sample(scorer, frame, plan, plan)
    assert hit["nc"] == 0.0 and hit["ttc"] == 0.0 and hit["pdms"] == 0.0
    assert hit["expert_pdms"] == 0.0 and hit["epdms"] == 1.0  # the human hits it too
    # Creeping 1.2 m ahead stays clear of it.
    short = np.array([[0.2 * (j + 1), 0.0] for j in range(6)])
    assert pdm.score_sample(scorer, frame, short, plan)["nc"] == 1.0


def _along_approach(line, start_m: float, speed: float, backwards: bool = False):
    """Poses every 0.1 s along a stop line's approach from ``start_m`` metres past it
    (negative: before it) at ``speed``, facing along it (or backwards)."""
    d = np.array([math.cos(line.yaw), math.sin(line.yaw)])
    s = start_m + speed * 0.1 * np.arange(31)
    xy = np.asarray(line.stop) + s[:, None] * d
    yaw = np.full(31, line.yaw + (math.pi if backwards else 0.0))
    return pdm.Unrolled(xy[:, 0], xy[:, 1], yaw, np.full(31, speed))


def _still_log(lanes_ahead: np.ndarray, lights: dict[int, int]) -> pdm.RouteLog:
    frames = 40
    empty = pdm.RoadUsers(np.zeros(0, int), np.zeros((0, 2)), *[np.zeros(0)] * 4)
    return pdm.RouteLog(
        ego=np.zeros((frames, 3)),
        speed=np.zeros(frames),
        route_ahead=[lanes_ahead] * frames,
        users=[empty] * frames,
        lights=[lights] * frames,
        ego_size=(4.6, 1.85),
    )


def test_a_red_light_crossed_and_driving_against_traffic(scored_route):
    _, _, lanes, lines = scored_route
    line = lines[0]
    # The front crosses the stop line 1.5 s in: 10 m before it to 10 m past, at 6.67 m/s.
    through = _along_approach(line, -10.0 - 2.3, 20.0 / 3.0)
    ahead = np.stack([through.x, through.y], axis=1)
    for state, expected in ((2, 1.0), (1, 1.0), (0, 0.0)):
        log = _still_log(ahead, {line.head: state})
        assert pdm.Scorer(log, lanes, lines).metrics(through, 0)["tlc"] == expected
    # Stopping short of the line on red is compliant.
    short = _along_approach(line, -20.0, 0.0)
    assert pdm.Scorer(_still_log(ahead, {line.head: 0}), lanes, lines).metrics(short, 0)["tlc"] == 1
    # 20 m towards the light ending 10 m before it: along the lane, then facing backwards
    # (6.7 m against traffic in a second: DDC 0; at half the speed 3.3 m: 0.5).
    scorer = pdm.Scorer(_still_log(ahead, {}), lanes, lines)
    assert scorer.metrics(_along_approach(line, -30.0, 20.0 / 3.0), 0)["ddc"] == 1.0
    wrong = _along_approach(line, -30.0, 20.0 / 3.0, backwards=True)
    assert scorer.metrics(wrong, 0)["ddc"] == 0.0
    slower = _along_approach(line, -30.0, 10.0 / 3.0, backwards=True)
    assert scorer.metrics(slower, 0)["ddc"] == 0.5
    # Progress is measured along the route: 20 m.
    assert scorer.metrics(through, 0)["progress"] == pytest.approx(20.0, abs=1e-6)


def test_the_cli_scores_records_beside_them_and_refuses_foreign_routes(scored_route, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    route, log, _, _ = scored_route
    frames = [f for f in range(0, len(log.ego) - 31, 40)]
    rows = [
        {
            "sample_id": f"{route.name}/{f:04d}",
            "route_id": route.name,
            "frame": f,
            "pred": pdm.logged_plan(log, f).ravel().tolist(),
            "target": pdm.logged_plan(log, f).ravel().tolist(),
        }
        for f in frames
    ]
    records = tmp_path / "plain_wp_seed0_test.parquet"
    pq.write_table(pa.Table.from_pylist(rows), records)
    assert pdm.main([str(tmp_path), "--data", str(route.parent)]) == 0
    out = pq.read_table(pdm.pdm_path(records))
    assert out.num_rows == len(frames) and set(pdm.METRICS) <= set(out.column_names)
    assert np.allclose(out["epdms"].to_numpy(), 1.0)
    assert b"pdm_provenance" in out.schema.metadata
    assert pdm.main([str(tmp_path), "--data", str(route.parent)]) == 0  # already scored
    foreign = tmp_path / "lmdrive"
    (foreign / route.name).mkdir(parents=True)
    assert pdm.main([str(records), "--data", str(foreign), "--force"]) == 2


def test_the_report_shows_each_rows_pdm_score_and_refuses_stale_scores(ladder, tmp_path):
    import json
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    from reports.__main__ import main as reports_main
    from reports.build import build_report
    from reports.markdown import results_markdown

    _, out, rc = ladder
    assert rc == 0
    records = tmp_path / "records"
    shutil.copytree(out / "records", records)
    files = sorted(records.glob("*_seed*_test.parquet"))
    for path in files:
        ids = pq.read_table(path, columns=["sample_id"])["sample_id"].to_pylist()
        seed = int(path.stem.split("_seed")[1].split("_")[0])
        scores = {k: [1.0] * len(ids) for k in pdm.METRICS}
        # Seed 0 scores 0.5 on every sample and seed 1 scores 0.7: mean 0.6, std 0.1414.
        value = 0.5 if seed == 0 else 0.7
        table = {"sample_id": ids, **scores, "pdms": [value] * len(ids)}
        table |= {"epdms": [value + 0.1] * len(ids), "expert_pdms": [0.9] * len(ids)}
        pq.write_table(pa.table(table), pdm.pdm_path(path))
    results = tmp_path / "results.json"
    assert reports_main(["analyze", "--records", str(records), "--out", str(results)]) == 0
    rows = json.loads(results.read_text())["pdm"]
    assert {r["config"] for r in rows} >= {"plain_wp", "ru_sidecar"}
    row = next(r for r in rows if r["config"] == "ru_sidecar")
    assert row["pdms"] == pytest.approx(0.6) and row["epdms"] == pytest.approx(0.7)
    assert row["pdms_std"] == pytest.approx(np.std([0.5, 0.7], ddof=1))
    assert row["expert_pdms"] == pytest.approx(0.9) and row["seeds"] == 2
    html = build_report(results, records, tmp_path / "site", gallery=0, name="pdm").read_text()
    assert 'id="pdm-table"' in html
    assert "| `ru_sidecar` | 0.600 ± 0.141 | 0.700 ± 0.141 |" in results_markdown(
        json.loads(results.read_text())
    )
    # Scores of fewer samples than the records hold are stale: named, with the fix.
    stale = pdm.pdm_path(files[0])
    pq.write_table(pq.read_table(stale).slice(0, 3), stale)
    assert reports_main(["analyze", "--records", str(records), "--out", str(results)]) == 2
