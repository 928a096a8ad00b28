"""Linear probes of the frozen encoder: the ridge and its scores, and a run on a checkpoint."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lit_modules import probe


def test_ridge_recovers_a_linear_target_and_scores_it():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, 8))
    w = rng.normal(size=8)
    y = x @ w + 3.0
    train = {"actors_20m": y[:400], "nearest_x": y[:400], "nearest_y": -y[:400]}
    val = {"actors_20m": y[400:], "nearest_x": y[400:], "nearest_y": -y[400:]}
    label = (y > 3.0).astype(float)
    train |= {"lead_present": label[:400], "vru_20m": label[:400]}
    val |= {"lead_present": label[400:], "vru_20m": label[400:]}
    out = probe.probe(x[:400], train, x[400:], val)
    for name in probe.REGRESSION:
        assert out[name]["metric"] == "r2" and out[name]["value"] > 0.999
    for name in probe.DETECTION:
        assert out[name]["metric"] == "auroc" and out[name]["value"] > 0.99
    assert probe.r2(np.array([1.0, 2.0, 3.0]), np.array([2.0, 2.0, 2.0])) == pytest.approx(0.0)


def test_actor_targets_by_hand():
    a = torch.zeros(1, 4, 10)
    a[0, 0, :2], a[0, 0, 9] = torch.tensor([12.0, 0.5]), 12.01  # ahead in the lane
    a[0, 1, :2], a[0, 1, 9] = torch.tensor([3.0, 4.0]), 5.0  # a pedestrian 5 m away
    sidecar = {
        "actors": a,
        "actor_mask": torch.tensor([[True, True, False, False]]),
        "actor_class": torch.tensor([[0, 1, 0, 0]]),
    }
    t = probe.actor_targets(sidecar)
    assert t["actors_20m"].tolist() == [2.0]
    assert t["nearest_x"].tolist() == [3.0] and t["nearest_y"].tolist() == [4.0]
    assert t["lead_present"].tolist() == [1.0] and t["vru_20m"].tolist() == [1.0]


def test_probe_cli_on_a_checkpoint(ladder, tmp_path):
    _, out, rc = ladder
    assert rc == 0
    ckpt = out / "runs" / "ru_sidecar" / "seed0" / "checkpoints" / "best.ckpt"
    target = tmp_path / "probe.json"
    args = ["--ckpt", str(ckpt), "--out", str(target), "--train-samples", "40"]
    assert probe.main([*args, "--val-samples", "20", "--batch-size", "8"]) == 0
    (result,) = json.loads(target.read_text())
    assert result["config"] == "ru_sidecar" and result["features"] == 4 * 32
    assert set(result["probes"]) == {*probe.REGRESSION, *probe.DETECTION}
    const = out / "runs" / "sim_state" / "seed0" / "checkpoints" / "best.ckpt"
    assert probe.main(["--ckpt", str(const), "--out", str(tmp_path / "x.json")]) == 2
