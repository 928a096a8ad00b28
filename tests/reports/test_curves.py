"""The runs' validation curves: read from a run's ``metrics.csv``, published beside the
records, read back, and drawn in the report."""

from __future__ import annotations

import json

import pytest

from reports.curves import copy_curves, load_curves, read_curves, validation_curve
from reports.figures import training_figure

HEADER = "epoch,step,time/train_s,train/loss,val/ade,val/fde,val_actor/slot_diversity"
# Training rows without validation, two validations, and step 1999 validated twice (a
# resumed run logs the step of its checkpoint again): the later one counts.
METRICS = f"""{HEADER}
0,9,,4.2,,,
0,999,120.5,,1.5,3.25,0.1
0,1009,,0.9,,,
0,1999,240.0,,1.2,2.75,0.3
1,1999,241.0,,1.1,2.5,0.4
"""


def _run(ladder, config, seed, metrics=METRICS, done=True):
    run = ladder / "runs" / config / f"seed{seed}"
    run.mkdir(parents=True)
    (run / "metrics.csv").write_text(metrics)
    if done:
        (run / "DONE.json").write_text(json.dumps({"best": "x", "val_fde": 2.5}))


def test_a_curve_holds_each_validated_step_once_by_steps_trained(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text(METRICS)
    rows = validation_curve(path)
    assert [r["step"] for r in rows] == [1000, 2000]
    assert rows[0] == {
        "step": 1000,
        "val/fde": 3.25,
        "val/ade": 1.5,
        "time/train_s": 120.5,
        "val_actor/slot_diversity": 0.1,
    }
    assert rows[1]["val/fde"] == 2.5 and rows[1]["val_actor/slot_diversity"] == 0.4


def test_finished_runs_curves_are_published_and_read_back(tmp_path):
    ladder = tmp_path / "ladder"
    _run(ladder, "ru_sidecar", 0)
    _run(ladder, "plain_wp", 1, METRICS.replace(",0.1\n", ",\n").replace(",0.3\n", ",\n"))
    _run(ladder, "wp_student", 0, done=False)  # still training: not published
    _run(ladder, "ego_status", 0, f"{HEADER}\n0,9,,4.2,,,\n")  # never validated
    assert copy_curves(ladder, tmp_path / "out" / "curves") == 2
    names = sorted(p.name for p in (tmp_path / "out" / "curves").iterdir())
    assert names == ["plain_wp_seed1.csv", "ru_sidecar_seed0.csv"]
    published = read_curves(tmp_path / "out" / "curves")
    assert published == load_curves(ladder) == load_curves(tmp_path / "out")
    assert published[("ru_sidecar", 0)] == validation_curve(
        ladder / "runs" / "ru_sidecar" / "seed0" / "metrics.csv"
    )
    assert published[("plain_wp", 1)][0] == pytest.approx(
        {"step": 1000, "val/fde": 3.25, "val/ade": 1.5, "time/train_s": 120.5}
    )


@pytest.mark.parametrize("slots", [True, False])
def test_the_training_figure_is_drawn_with_and_without_slot_rows(tmp_path, slots):
    ladder = tmp_path / "ladder"
    _run(ladder, "plain_wp", 0)
    curves = load_curves(ladder)
    if not slots:
        curves = {
            k: [{m: x for m, x in r.items() if "actor" not in m} for r in v]
            for k, v in curves.items()
        }
    training_figure(curves, {"plain_wp": "Plain"}, tmp_path / "training.png")
    assert (tmp_path / "training.png").read_bytes()[:4] == b"\x89PNG"
