"""The analysis on small synthetic record files with hand-computed answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from datamodules.errors import UserError
from lit_modules.records import record_schema, records_name
from reports.analysis import RecordsError, analyze, bootstrap_ci, write_results

SAMPLES = ["r1/0010", "r1/0015", "r2/0010"]
ROUTES = ["r1", "r1", "r2"]
N_ACTORS = [2, 5, 0]
VRU = [True, False, False]
HIGH = [False, True, False]


def write(
    dirpath,
    config,
    seed,
    fde,
    split="test",
    samples=SAMPLES,
    routes=ROUTES,
    name=None,
    diag=None,
    convergence=None,
):
    n = len(samples)
    rows = {f.name: [None] * n for f in record_schema()}
    rows.update(
        sample_id=list(samples),
        route_id=list(routes),
        town=["town01"] * n,
        weather=[0] * n,
        frame=[10] * n,
        config=[config] * n,
        seed=[seed] * n,
        split=[split] * n,
        fde=list(fde),
        ade=[f / 2 for f in fde],
        n_valid_actors=N_ACTORS[:n],
        vru_present=VRU[:n],
        high_relevance_present=HIGH[:n],
        n_relevant=[2, 1, 0][:n],
        n_sidecar_selected=[2, 5, 0][:n],
        n_sidecar_selected_relevant=[2, 0, 0][:n],
        pred=[[0.0] * 12] * n,
        target=[[0.0] * 12] * n,
    )
    for h in range(1, 7):
        rows[f"l2_h{h}"] = [f * h / 6 for f in fde]
    if diag:
        rows.update(diag)
    table = pa.table(rows, schema=record_schema())
    if convergence is not None:
        table = table.replace_schema_metadata({"convergence": json.dumps(convergence)})
    pq.write_table(table, dirpath / (name or records_name(config, seed, split)))


@pytest.fixture()
def records(tmp_path):
    write(tmp_path, "plain_wp", 0, [2, 4, 3])
    write(tmp_path, "plain_wp", 1, [2, 2, 2])
    write(
        tmp_path,
        "ru_sidecar",
        0,
        [1, 2, 3],
        diag={
            "sel_relevant": [2, 1, 0],
            "sel_hits@3": [1, 1, 0],
            "sel_top@3": [3, 2, 0],
            "sel_hits@5": [2, 1, 0],
            "sel_top@5": [4, 2, 0],
            "dyn_ade_sum": [2.0, 1.0, 0.0],
            "dyn_ade_n": [2, 1, 0],
            "dyn_fde_sum": [4.0, 0.0, 0.0],
            "dyn_fde_n": [2, 0, 0],
        },
    )
    write(
        tmp_path,
        "ru_sidecar",
        1,
        [1, 1, 3],
        diag={
            "sel_relevant": [2, 1, 0],
            "sel_hits@3": [2, 1, 0],
            "sel_top@3": [3, 2, 0],
            "sel_hits@5": [2, 1, 0],
            "sel_top@5": [4, 2, 0],
            "dyn_ade_sum": [2.0, 1.0, 0.0],
            "dyn_ade_n": [2, 1, 0],
            "dyn_fde_sum": [2.0, 0.0, 0.0],
            "dyn_fde_n": [2, 0, 0],
        },
    )
    write(tmp_path, "wp_student", 0, [2, 3, 3])
    write(tmp_path, "wp_student", 1, [2, 2, 3])
    write(tmp_path, "plain_wp", 0, [9, 9, 9], split="val")  # other splits are ignored
    return tmp_path


def test_main_table_by_hand(records):
    res = analyze(records)
    main = {r["config"]: r for r in res["main"]}
    assert [r["config"] for r in res["main"]] == ["plain_wp", "wp_student", "ru_sidecar"]
    p, ru = main["plain_wp"], main["ru_sidecar"]
    assert p["seeds"] == [0, 1]
    assert p["fde_mean"] == pytest.approx(2.5) and p["fde_std"] == pytest.approx(np.sqrt(0.5))
    assert p["ade_mean"] == pytest.approx(1.25) and p["rel_fde_reduction"] is None
    assert ru["fde_mean"] == pytest.approx((2 + 5 / 3) / 2)
    # Seed-wise reductions against the same-seed baseline, then averaged: (1/3 + 1/6) / 2.
    assert ru["rel_fde_reduction"] == pytest.approx(0.25)
    # Route-weighted differs from sample-weighted where routes have unequal sample counts.
    assert ru["fde_route_weighted_mean"] == pytest.approx((2.25 + 2.0) / 2)
    assert p["fde_route_weighted_mean"] == pytest.approx(p["fde_mean"])


def test_route_paired_by_hand(records):
    res = analyze(records)
    rp = {r["config"]: r for r in res["route_paired"]}["ru_sidecar"]
    # Seed 0: r1 3 - 1.5 = 1.5, r2 0; seed 1: r1 1, r2 -1; averaged: r1 1.25, r2 -0.5.
    assert rp["mean_delta"] == pytest.approx(0.375) and rp["median_delta"] == pytest.approx(0.375)
    assert rp["wins"] == 1 and rp["routes"] == 2 and rp["win_rate"] == pytest.approx(0.5)
    rng = np.random.default_rng(0)
    d = np.array([1.25, -0.5])
    means = d[rng.integers(0, 2, size=(10_000, 2))].mean(axis=1)
    assert rp["ci_low"] == pytest.approx(np.percentile(means, 2.5)) and rp[
        "ci_high"
    ] == pytest.approx(np.percentile(means, 97.5))
    vc = {r["config"]: r for r in res["route_paired_vs_control"]}["ru_sidecar"]
    # Control minus RU per route: seed 0 r1 2.5-1.5 = 1, r2 0; seed 1 r1 1, r2 0.
    assert (
        vc["baseline"] == "wp_student"
        and vc["mean_delta"] == pytest.approx(0.5)
        and vc["wins"] == 1
    )


def test_a_targeted_ablation_is_paired_against_the_full_recipe_it_removes_a_loss_from(records):
    from reports.build import build_report
    from reports.markdown import paired_table

    write(records, "ru_no_dyn", 0, [2, 3, 2])
    write(records, "ru_no_dyn", 1, [1, 3, 4])
    res = analyze(records)
    (full,) = res["route_paired_vs_full"]
    # Full minus ablation per route: seed 0 r1 1.5 - 2.5, r2 3 - 2; seed 1 r1 1 - 2, r2 3 - 4.
    assert (full["config"], full["baseline"], full["seeds"]) == ("ru_no_dyn", "ru_sidecar", [0, 1])
    assert full["route_delta"] == {"r1": pytest.approx(-1.0), "r2": pytest.approx(0.0)}
    assert full["mean_delta"] == pytest.approx(-0.5) and full["wins"] == 0
    vc = {r["config"]: r for r in res["route_paired_vs_control"]}
    assert vc["ru_no_dyn"]["baseline"] == "wp_student"  # still read against its control too
    assert vc["ru_no_dyn"]["mean_delta"] == pytest.approx(0.0)
    assert "| RU-sidecar, no actor-future loss | `ru_sidecar` | -0.500 |" in paired_table(res)
    write_results(res, records / "out" / "results.json")
    html = build_report(
        records / "out" / "results.json", records, records / "out" / "site", gallery=0
    )
    assert 'id="route-paired-ablation-table"' in html.read_text()
    del res["route_paired_vs_full"]  # a results.json written before the comparison existed
    assert "`ru_sidecar` | -0.500" not in paired_table(res)
    write_results(res, records / "out" / "old.json")
    html = build_report(records / "out" / "old.json", records, records / "out" / "old", gallery=0)
    assert "route-paired-ablation-table" not in html.read_text()


def test_rows_run_on_more_seeds_are_compared_on_the_seeds_they_share(records):
    """The decisive rows may run on more seeds than the references: each row is tabled over
    its own seeds, each comparison pairs the seeds both rows share, and without naming
    them the analysis refuses the uneven ladder."""
    from reports.__main__ import row_seeds
    from reports.markdown import seeds_line

    write(records, "plain_wp", 2, [4, 4, 4])
    write(records, "ru_sidecar", 2, [2, 2, 2])
    write(records, "wp_student", 2, [5, 5, 5])
    write(records, "sim_state", 0, [1, 1, 1])
    write(records, "sim_state", 1, [1, 1, 1])
    with pytest.raises(RecordsError, match=r"sim_state lacks seeds \[2\].*--row-seeds"):
        analyze(records)
    more = row_seeds(["plain_wp=0,1,2", "wp_student=0,1,2", "ru_sidecar=0,1,2"])
    res = analyze(records, seeds=[0, 1], row_seeds=more)
    main = {r["config"]: r for r in res["main"]}
    assert main["plain_wp"]["seeds"] == [0, 1, 2] and main["sim_state"]["seeds"] == [0, 1]
    # Seed-wise against the baseline: (1/3 + 1/6 + 1/2) / 3 for RU; sim_state (2/3 + 1/2) / 2.
    assert main["ru_sidecar"]["rel_fde_reduction"] == pytest.approx(1 / 3)
    assert main["sim_state"]["rel_fde_reduction"] == pytest.approx(7 / 12)
    rp = {r["config"]: r for r in res["route_paired"]}
    # Baseline minus RU per route, seeds 0-2: r1 (1.5 + 1 + 2) / 3, r2 (0 - 1 + 2) / 3.
    assert rp["ru_sidecar"]["seeds"] == [0, 1, 2]
    assert rp["ru_sidecar"]["mean_delta"] == pytest.approx((1.5 + 1 / 3) / 2)
    assert rp["sim_state"]["seeds"] == [0, 1] and rp["sim_state"]["mean_delta"] == pytest.approx(
        1.5
    )
    vc = {r["config"]: r for r in res["route_paired_vs_control"]}["ru_sidecar"]
    # Control minus RU: r1 (1 + 1 + 3) / 3, r2 (0 + 0 + 3) / 3.
    assert vc["seeds"] == [0, 1, 2] and vc["mean_delta"] == pytest.approx(4 / 3)
    assert res["meta"]["row_seeds"] == more and res["meta"]["seeds"] == [0, 1]
    assert seeds_line(res["main"]) == "seeds 0, 1, 2 (`sim_state`: 0, 1)"
    (records / records_name("ru_sidecar", 2, "test")).unlink()
    with pytest.raises(RecordsError, match=r"ru_sidecar lacks seeds \[2\]"):
        analyze(records, seeds=[0, 1], row_seeds=more)
    with pytest.raises(RecordsError, match=r"names \['fwd_final'\]"):
        analyze(records, seeds=[0, 1], row_seeds={"fwd_final": [0]})
    with pytest.raises(UserError, match="plain_wp=0,1,2,3,4"):
        row_seeds(["plain_wp=0;1"])


def test_bootstrap_matches_direct_computation():
    values = np.random.default_rng(5).normal(size=57)
    lo, hi = bootstrap_ci(values, resamples=3000, seed=11)
    rng = np.random.default_rng(11)
    means = values[rng.integers(0, 57, size=(3000, 57))].mean(axis=1)
    assert (lo, hi) == pytest.approx((np.percentile(means, 2.5), np.percentile(means, 97.5)))


def test_slices_horizons_diagnostics_generator(records, tmp_path):
    res = analyze(records)
    sl = {s["slice"]: s for s in res["slices"]}
    assert (
        sl["all"]["samples"] == 3
        and sl["1-3 valid actors"]["samples"] == 1
        and sl[">=4 valid actors"]["samples"] == 1
    )
    assert sl["VRU present"]["samples"] == 1 and sl["high relevance present"]["samples"] == 1
    # >=4 actors is sample r1/0015: RU (2 + 1)/2 = 1.5, control (3 + 2)/2 = 2.5.
    assert sl[">=4 valid actors"]["fde"]["ru_sidecar"] == pytest.approx(1.5)
    assert sl[">=4 valid actors"]["reduction_vs_control"] == pytest.approx(0.4)
    assert sl["VRU present"]["reduction_vs_baseline"] == pytest.approx((2.0 - 1.0) / 2.0)
    assert res["horizon_l2"]["plain_wp"][-1] == pytest.approx(2.5) and res["horizon_l2"][
        "plain_wp"
    ][2] == pytest.approx(1.25)
    d = res["actor_diagnostics"]["ru_sidecar"]
    assert d["recall@3_matched"] == pytest.approx((2 / 3 + 1.0) / 2)
    assert d["precision@5_matched"] == pytest.approx(0.5)
    assert d["dyn_ade"] == pytest.approx(1.0) and d["dyn_fde"] == pytest.approx((2.0 + 1.0) / 2)
    assert "plain_wp" not in res["actor_diagnostics"]
    assert res["generator"] == {
        "coverage@5": pytest.approx(2 / 3),
        "precision@5": pytest.approx(2 / 7),
    }
    assert res["splits"]["test"] == {"routes": 2, "samples": 3}
    out = tmp_path / "out" / "results.json"
    write_results(res, out)
    loaded = json.loads(out.read_text())
    assert set(loaded) >= {
        "main",
        "route_paired",
        "route_paired_vs_control",
        "slices",
        "horizon_l2",
        "actor_diagnostics",
        "generator",
        "splits",
    }


def test_sample_order_does_not_matter(records):
    write(records, "wp_student", 1, [3, 2, 2], samples=SAMPLES[::-1], routes=ROUTES[::-1])
    res = analyze(records)
    assert {r["config"]: r for r in res["main"]}["wp_student"]["fde_mean"] == pytest.approx(
        (8 / 3 + 7 / 3) / 2
    )


def test_bad_records_are_named(records, tmp_path):
    write(records, "ru_no_dyn", 0, [1, 1], samples=SAMPLES[:2], routes=ROUTES[:2])
    write(records, "ru_no_dyn", 1, [1, 1], samples=SAMPLES[:2], routes=ROUTES[:2])
    with pytest.raises(RecordsError, match=r"ru_no_dyn seed .* covers other samples"):
        analyze(records)
    for p in records.glob("ru_no_dyn*"):
        p.unlink()
    write(records, "ru_no_sel", 0, [1, 1, 1])
    with pytest.raises(RecordsError, match=r"ru_no_sel lacks seeds \[1\]"):
        analyze(records)
    (records / records_name("ru_no_sel", 0, "test")).unlink()
    write(records, "ru_sidecar", 0, [1, 1, 1], name="again.parquet")
    with pytest.raises(RecordsError, match="evaluated on test twice"):
        analyze(records)
    (records / "again.parquet").unlink()
    write(records, "wp_student", 0, [1, 1, 1], samples=["a", "a", "b"], routes=["r1", "r1", "r2"])
    with pytest.raises(RecordsError, match="more than once"):
        analyze(records)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(RecordsError, match="no record files"):
        analyze(empty)
    only = tmp_path / "only"
    only.mkdir()
    write(only, "ru_sidecar", 0, [1, 1, 1])
    with pytest.raises(RecordsError, match="baseline"):
        analyze(only)


def test_headroom_gates_and_actor_count_bins():
    from reports.analysis import actor_count_bins, gates, headroom

    main = [
        {"config": "ego_status", "fde_mean": 4.0},
        {"config": "plain_wp", "fde_mean": 3.0},
        {"config": "sim_state", "fde_mean": 1.5},
        {"config": "oracle_selected", "fde_mean": 2.7},
    ]
    head = headroom(main)
    assert head == pytest.approx(
        {"vision_headroom": 0.25, "privileged_headroom": 0.5, "oracle_headroom": 0.1}
    )
    g = gates(head, {"ru_sidecar": {"slot_diversity": 0.3, "recall@5_own": 0.9}})
    assert g["vision_headroom"]["holds"] and g["privileged_headroom"]["holds"]
    assert g["slot_diversity"] == {"threshold": 0.5, "value": 0.3, "holds": False}
    assert g["recall@5_own"]["holds"]
    assert gates({}, {})["vision_headroom"]["holds"] is None  # not measured is not a pass
    n = np.array([0] * 50 + [1] * 20 + [2] * 10 + [3] * 10 + [7] * 10)
    bins = actor_count_bins(n)
    assert bins == [(0, 0), (1, 2), (3, 7)]  # 50 %, 30 %, 20 % of the samples
    covered = sum(((n >= lo) & (n <= hi)).sum() for lo, hi in bins)
    assert covered == len(n)
    assert actor_count_bins(np.arange(100)) == [(0, 24), (25, 49), (50, 74), (75, 99)]
    assert actor_count_bins(np.array([3] * 95 + [9] * 5)) == [(3, 3), (9, 9)]


def test_convergence_per_seed_in_the_main_table_and_its_label(tmp_path):
    from reports.analysis import converged_label
    from reports.markdown import main_table

    still_improving = {"best_step": 2400, "last_step": 2400, "converged": False}
    stopped = {"best_step": 6000, "last_step": 11000, "converged": True}
    write(tmp_path, "plain_wp", 0, [2, 4, 3], convergence=stopped)
    write(tmp_path, "plain_wp", 1, [2, 2, 2], convergence=still_improving)
    write(tmp_path, "wp_student", 0, [2, 3, 3])
    write(tmp_path, "wp_student", 1, [2, 2, 3])
    main = {r["config"]: r for r in analyze(tmp_path)["main"]}
    assert main["plain_wp"]["convergence"] == {"0": stopped, "1": still_improving}
    assert converged_label(main["plain_wp"]) == "1/2"
    assert converged_label(main["wp_student"]) == "–"  # records before the rule say nothing
    table = main_table({"main": list(main.values())})
    assert "| converged |" in table and "| 1/2 |" in table


def test_progress_and_inertia_by_hand(tmp_path):
    """Three samples: stopped while the log moves 3 m on and the row stays (inertia);
    stopped while the log stays and the row moves 3 m (a false start); moving, 6 m logged
    against 4 m predicted."""
    from reports.analysis import analyze
    from reports.progress import path_lengths

    line = lambda metres: [v for k in range(1, 7) for v in (metres * k / 6, 0.0)]  # noqa: E731
    targets = [line(3.0), line(0.0), line(6.0)]
    preds = [[0.1, 0.0] * 6, line(3.0), line(4.0)]
    stopped = [True, True, False]
    assert path_lengths([line(3.0), [0.1, 0.0] * 6]).tolist() == pytest.approx([3.0, 0.1])
    for config in ("plain_wp", "ru_sidecar"):
        write(tmp_path, config, 0, [1, 2, 3])
        path = tmp_path / records_name(config, 0, "test")
        t = pq.read_table(path)
        for name, values in (("pred", preds), ("target", targets), ("tag_stopped", stopped)):
            col = pa.array(values, type=t.schema.field(name).type)
            t = t.set_column(t.schema.get_field_index(name), name, col)
        pq.write_table(t, path)
    rows = {r["config"]: r for r in analyze(tmp_path, "test")["progress"]}
    row = rows["ru_sidecar"]
    assert row["logged_m"] == pytest.approx(3.0) and row["predicted_m"] == pytest.approx(7.1 / 3)
    assert row["gap_m"] == pytest.approx(7.1 / 3 - 3.0)
    assert row["inertia"] == 1.0 and row["inertia_samples"] == 1
    assert row["false_start"] == 1.0 and row["false_start_samples"] == 1


def _nan_as_null(values: dict) -> dict:
    """The values as ``results.json`` writes them: NaN becomes null."""
    return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in values.items()}


def test_each_runs_diagnostics_json_is_its_entry_in_results_json(ladder):
    """The health evaluation writes beside a run's records is, value for value, the one the
    analysis computes from those records: one function computes both."""
    _, out, rc = ladder
    assert rc == 0
    results = json.loads((out / "results.json").read_text())
    runs = {(r["config"], r["seed"]): r for r in results["actor_diagnostics_runs"]}
    files = sorted((out / "records").glob("*.diagnostics.json"))
    assert files and len(files) == len(runs)
    for path in files:
        diag = json.loads(path.read_text())
        assert diag.pop("split") == results["meta"]["split"]
        assert _nan_as_null(diag) == runs[(diag["config"], diag["seed"])], path.name
        assert diag["recall@5_own"] is not None and "recall@3_matched" in diag
