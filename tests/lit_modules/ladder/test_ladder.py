"""The ladder runner end to end on a small dataset: order, test-once evaluation, resume,
analysis; then per-sample records and the evaluate CLI's rules."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest

from lit_modules import evaluate
from lit_modules.ladder import DONE, Ladder, needs_teacher, resolve_configs
from lit_modules.presets import config_path
from tests.conftest import LADDER_CONFIGS as CONFIGS
from tests.conftest import ladder_args, run_ladder


def test_ladder_runs_everything_once_and_analyses(ladder, capsys):
    root, out, rc = ladder
    assert rc == 0
    assert (out / "teacher.parquet").exists() and (
        out / "runs" / "sim_state" / "seed0" / DONE
    ).exists()
    names = sorted(p.name for p in (out / "records").glob("*.parquet"))
    assert names == sorted(f"{c}_seed{s}_test.parquet" for c in CONFIGS for s in (0, 1))
    res = json.loads((out / "results.json").read_text())
    assert [r["config"] for r in res["main"]] == [
        "plain_wp",
        "shuffled_teacher",
        "ru_sidecar",
        "const_vel",
    ]
    assert res["route_paired"] and res["slices"][0]["slice"] == "all"
    assert "ru_sidecar" in res["actor_diagnostics"] and res["generator"]["coverage@5"] is not None
    assert set(res["splits"]) == {"train", "val", "test"}
    # The teacher-aligned row trained on the export.
    log = (out / "runs" / "shuffled_teacher" / "seed1" / "fit.log").read_text()
    assert "error" not in log.lower()

    # Rerunning skips finished runs and evaluations; a run killed half-way resumes.
    records_before = {p.name: p.stat().st_mtime_ns for p in (out / "records").glob("*.parquet")}
    (out / "runs" / "plain_wp" / "seed1" / DONE).unlink()
    capsys.readouterr()
    assert run_ladder(root, out) == 0
    assert "resuming from" in (out / "runs" / "plain_wp" / "seed1" / "fit.log").read_text()
    assert {
        p.name: p.stat().st_mtime_ns for p in (out / "records").glob("*.parquet")
    } == records_before
    table = capsys.readouterr().out
    assert "done val" in table and "seed 0" in table


def test_config_groups_expand_once_in_order():
    from lit_modules.ladder import DECISIVE
    from lit_modules.presets import BASELINE, CONTROL, PRIMARY

    assert resolve_configs(["decisive", "plain_wp", "fwd_final"]) == [*DECISIVE, "fwd_final"]
    assert {BASELINE, CONTROL, PRIMARY, "sim_state", "const_vel"} <= set(DECISIVE)
    every = resolve_configs(["all"])
    assert set(DECISIVE) < set(every) and len(every) == len(set(every)) == 15
    with pytest.raises(
        SystemExit, match=r"unknown configs \['decisve'\].*a group \(all, decisive\)"
    ):
        resolve_configs(["decisve"])


def test_runs_go_seed_by_seed_with_the_teacher_rows_last_in_each_seed(tmp_path):
    """An interrupted ladder leaves whole seeds: every run of seed s is ordered before any
    of seed s + 1, and within a seed the rows needing the teacher's export come last."""
    configs = resolve_configs(["all"])
    order = Ladder(configs, [0, 1, 2], "cpu", tmp_path, tmp_path / "out", []).order()
    assert sorted(order) == sorted((c, s) for c in configs for s in (0, 1, 2))
    assert [s for _, s in order] == [0] * len(configs) + [1] * len(configs) + [2] * len(configs)
    for seed in (0, 1, 2):
        gated = [needs_teacher(c) for c, s in order if s == seed]
        assert gated == sorted(gated) and any(gated) and not all(gated)


def test_statuses_carry_a_state_and_the_table_shows_their_text(tmp_path):
    """Code reads a run's state; the table shows its text in 33-character seed columns; a
    failed run's status survives the pickling a Ray task's error goes through, and so does
    the ladder itself."""
    import pickle

    from lit_modules.ladder import RunFailed, RunState, RunStatus
    from lit_modules.ladder.status import format_table

    done = RunStatus(RunState.DONE, "done val 1.000 test 1.100")
    status = {("plain_wp", 0): done, ("plain_wp", 1): RunStatus(RunState.PENDING)}
    assert format_table(["plain_wp", "const_vel"], [0, 1], status).splitlines() == [
        "config     " + "seed 0".ljust(33) + "seed 1".ljust(33),
        "plain_wp   " + "done val 1.000 test 1.100".ljust(33) + "pending".ljust(33),
        "const_vel  " + " " * 66,
    ]
    assert done.done and not RunStatus(RunState.FAILED, "done? no").done
    failed = pickle.loads(pickle.dumps(RunFailed(RunStatus(RunState.FAILED, "failed (see x)"))))
    assert failed.status == RunStatus(RunState.FAILED, "failed (see x)")
    ladder = Ladder(["plain_wp"], [0], "cpu", tmp_path, tmp_path / "out", [])
    copy = pickle.loads(pickle.dumps(ladder))
    assert copy.order() == ladder.order() and not copy.stopping.is_set()


def test_a_ladder_over_some_seeds_analyses_those_seeds(ladder, tmp_path):
    """A ladder run for seed 1 alone, in a folder that also holds seed 0, writes results
    over seed 1 (other seeds' records in the folder may be incomplete)."""
    import shutil

    from lit_modules.ladder import main

    root, out, _ = ladder
    copy = tmp_path / "ladder"
    shutil.copytree(out, copy)
    args = ladder_args(root, copy)
    at = args.index("--seeds")
    args[at + 1 : at + 3] = ["1"]
    assert main(args) == 0
    assert json.loads((copy / "results.json").read_text())["meta"]["seeds"] == [1]
    assert json.loads((out / "results.json").read_text())["meta"]["seeds"] == [0, 1]


def test_records_schema_and_test_once(ladder, tmp_path, capsys):
    root, out, _ = ladder
    path = out / "records" / "ru_sidecar_seed0_test.parquet"
    t = pq.read_table(path)
    cols = set(t.column_names)
    assert {
        "sample_id",
        "route_id",
        "town",
        "weather",
        "frame",
        "config",
        "seed",
        "split",
        "ade",
        "fde",
        "n_valid_actors",
        "vru_present",
        "high_relevance_present",
        "pred",
        "target",
    } <= cols
    assert {f"l2_h{h}" for h in range(1, 7)} <= cols
    assert {"n_actors_20m", "tag_free", "tag_red_light", "own_hits@5", "slot_spread"} <= cols
    assert t.column("sel_relevant").null_count == 0
    assert t.column("own_hits@5").null_count == 0 and t.column("slot_matched").null_count == 0
    assert all(len(m) == 16 for m in t.column("slot_matched").to_pylist())
    plain = pq.read_table(out / "records" / "plain_wp_seed0_test.parquet")
    assert plain.column("sel_relevant").null_count == plain.num_rows
    meta = {k.decode(): v.decode() for k, v in t.schema.metadata.items()}
    assert (
        json.loads(meta["model_config"])["config_id"] == "ru_sidecar"
        and "git_revision" in meta["train_provenance"]
    )
    diag = json.loads(path.with_name("ru_sidecar_seed0_test.diagnostics.json").read_text())
    assert set(diag) >= {
        "recall@5_own",
        "precision@5_own",
        "recall@5_matched",
        "slot_diversity",
        "objectness_auroc",
        "centre_err_median_20m",
        "dyn_fde",
        "dyn_cv_fde",
    }
    # The test split is evaluated once: a second evaluation is refused unless forced.
    ckpt = out / "runs" / "ru_sidecar" / "seed0" / "checkpoints" / "best.ckpt"
    assert (
        evaluate.main(["--ckpt", str(ckpt), "--split", "test", "--out", str(out / "records")]) == 2
    )
    assert "already evaluated" in capsys.readouterr().err
    assert evaluate.main(["--ckpt", str(ckpt), "--split", "val", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "ru_sidecar_seed0_val.parquet").exists()
    cfg = config_path("plain_wp", "cpu")
    assert (
        evaluate.main(["--config", str(cfg), "--out", str(tmp_path), "--data-root", str(root)]) == 2
    )
    assert "has parameters" in capsys.readouterr().err


def test_records_and_their_ledger_lines_end_up_together(ladder, tmp_path):
    """A kill between a records file's rename and its ledger append: the records carry
    their line, and the next command in the folder appends it, with its own time."""
    import shutil

    from lit_modules.records import EVALUATION_LOG, append_missing_ledger_lines

    _, out, rc = ladder
    assert rc == 0
    folder = tmp_path / "records"
    shutil.copytree(out / "records", folder)
    lines = (folder / EVALUATION_LOG).read_text().splitlines()
    assert len(lines) == len(list(folder.glob("*_test.parquet"))) == 8
    assert append_missing_ledger_lines(folder) == 0
    (folder / EVALUATION_LOG).write_text("\n".join(lines[:-3]) + "\n")  # three lines lost
    assert append_missing_ledger_lines(folder) == 3
    healed = (folder / EVALUATION_LOG).read_text().splitlines()
    assert sorted(healed) == sorted(lines) and append_missing_ledger_lines(folder) == 0
    (folder / EVALUATION_LOG).unlink()
    assert append_missing_ledger_lines(folder) == 8
    entries = [json.loads(x) for x in (folder / EVALUATION_LOG).read_text().splitlines()]
    assert {(e["config"], e["seed"], e["split"]) for e in entries} == {
        (c, s, "test") for c in CONFIGS for s in (0, 1)
    }


def test_teacher_export_equals_the_teachers_own_predictions(ladder):
    import numpy as np
    import torch

    from datamodules.samples import collate
    from lit_modules.checkpoint import load_module
    from lit_modules.export_teacher import teacher_datamodule

    _, out, rc = ladder
    assert rc == 0
    table = pq.read_table(out / "teacher.parquet").to_pydict()
    exported = {
        s: np.asarray(w).reshape(-1, 2)
        for s, w in zip(table["sample_id"], table["waypoints"], strict=True)
    }
    assert set(table["split"]) == {"train", "val", "test"}
    module, entry = load_module(out / "runs" / "sim_state" / "seed0" / "checkpoints" / "best.ckpt")
    dm = teacher_datamodule(entry["run_config"])
    dm.setup("fit")
    ds = dm.datasets["train"]
    picks = [0, len(ds) // 2, len(ds) - 1]
    with torch.no_grad():
        pred = module(collate([ds[i] for i in picks]))["waypoints"].numpy()
    for j, i in enumerate(picks):
        np.testing.assert_allclose(exported[ds.sample_id(i)], pred[j], atol=1e-5)
    assert len(exported) == sum(len(d) for d in dm.datasets.values())


def test_record_errors_recompute_by_hand_and_match_the_metrics(ladder):
    import numpy as np
    import torch

    from lit_modules.checkpoint import load_module, run_datamodule
    from lit_modules.metrics import ADE, FDE, HorizonL2

    _, out, rc = ladder
    assert rc == 0
    t = pq.read_table(out / "records" / "ru_sidecar_seed0_test.parquet").to_pydict()
    pred = np.asarray(t["pred"], dtype=np.float64).reshape(-1, 6, 2)
    target = np.asarray(t["target"], dtype=np.float64).reshape(-1, 6, 2)
    l2 = np.sqrt(((pred - target) ** 2).sum(-1))  # every evaluation sample has all 6 steps
    np.testing.assert_allclose(t["fde"], l2[:, -1], rtol=1e-5)
    np.testing.assert_allclose(t["ade"], l2.mean(1), rtol=1e-5)
    for h in range(6):
        np.testing.assert_allclose(t[f"l2_h{h + 1}"], l2[:, h], rtol=1e-5)
    # The torchmetrics metrics over the same checkpoint and samples agree with the records.
    module, entry = load_module(out / "runs" / "ru_sidecar" / "seed0" / "checkpoints" / "best.ckpt")
    dm = run_datamodule(entry["run_config"])
    dm.setup("test")
    ade, fde, horizon = ADE(), FDE(), HorizonL2(6)
    with torch.no_grad():
        for batch in dm.split_dataloader("test"):
            p = module(batch)["waypoints"]
            args = (p, batch["targets"]["waypoints"], batch["targets"]["waypoint_mask"])
            ade.update(*args)
            fde.update(*args)
            horizon.update(*args)
    assert float(fde.compute()) == pytest.approx(float(np.mean(t["fde"])), rel=1e-5)
    assert float(ade.compute()) == pytest.approx(float(np.mean(t["ade"])), rel=1e-5)
    np.testing.assert_allclose(horizon.compute().numpy(), l2.mean(0), rtol=1e-5)


def test_between_two_tables_each_training_fit_says_how_far_it_is(tmp_path):
    """The ladder's progress lines: each training (or resuming) run's newest ``fit:`` line
    from its log, nothing for runs not training or without a line yet; and a pool wait
    that times out instead of blocking until a run ends."""
    import threading

    from lit_modules.ladder.schedule import _Threads
    from lit_modules.ladder.status import RunState, RunStatus, progress_lines

    logs = {
        ("plain_wp", 0): "resuming from x\nfit: 10/100 steps (10 %), 1.00 steps/s, ETA 0:01:30\n"
    }
    logs[("plain_wp", 0)] += "fit: 20/100 steps (20 %), 1.00 steps/s, ETA 0:01:20, loss=0.5\n"
    logs[("ru_sidecar", 0)] = "frozen features: ...\n"  # no progress line yet
    logs[("wp_student", 1)] = "fit: 100/100 steps (100 %)\n"
    for (cid, seed), text in logs.items():
        (tmp_path / f"{cid}{seed}.log").write_text(text)
    status = {
        ("plain_wp", 0): RunStatus(RunState.RESUMING),
        ("ru_sidecar", 0): RunStatus(RunState.TRAINING),
        ("wp_student", 1): RunStatus(RunState.EVALUATING),  # its fit is over
        ("const_vel", 0): RunStatus(RunState.TRAINING),  # no log at all
    }
    lines = progress_lines(status, lambda c, s: tmp_path / f"{c}{s}.log")
    assert lines == ["plain_wp seed 0: 20/100 steps (20 %), 1.00 steps/s, ETA 0:01:20, loss=0.5"]
    pool, gate = _Threads(1), threading.Event()
    handle = pool.submit(gate.wait)
    assert pool.wait_one([handle], timeout=0.05) is None
    gate.set()
    assert pool.wait_one([handle], timeout=5) is handle
