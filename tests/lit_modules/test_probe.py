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


class _ChannelMeans(torch.nn.Module):
    """An encoder whose tokens are each image quadrant's channel means, laid out as the
    real encoder's (history, then view, then cells): linear in what the pixels hold."""

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        b, h, v, c, H, W = images.shape
        q = images.view(b, h, v, c, 2, H // 2, 2, W // 2).mean((5, 7))  # [b,h,v,c,2,2]
        return q.permute(0, 1, 2, 4, 5, 3).reshape(b, h * v * 4, c)


def _planted_batches(rng, planted_frame: int, n_batches=30, b=16):
    """Batches whose images hold the probes' targets in one history frame: view 0's
    channels the nearest actor's x and y and the count within 20 m, view 1's the lead and
    VRU flags; every other frame, view and the noise on top are random."""
    from datamodules.constants import CYCLIST, PEDESTRIAN

    batches = []
    for _ in range(n_batches):
        n = 6
        actors = torch.zeros(b, n, 10)
        actors[..., 0] = torch.from_numpy(rng.uniform(-10, 40, (b, n))).float()
        actors[..., 1] = torch.from_numpy(rng.uniform(-8, 8, (b, n))).float()
        actors[..., 9] = actors[..., :2].norm(dim=-1)
        mask = torch.from_numpy(rng.random((b, n)) < 0.5)
        cls = torch.from_numpy(rng.choice([0, PEDESTRIAN, CYCLIST], (b, n), p=[0.7, 0.2, 0.1]))
        sidecar = {"actors": actors, "actor_mask": mask, "actor_class": cls}
        t = probe.actor_targets(sidecar)
        images = torch.from_numpy(rng.normal(0.0, 1.0, (b, 2, 4, 3, 8, 8))).float()
        signal = [
            (0, 0, np.nan_to_num(t["nearest_x"]) / 20),
            (0, 1, np.nan_to_num(t["nearest_y"]) / 4),
            (0, 2, t["actors_20m"]),
            (1, 0, 2 * t["lead_present"]),
            (1, 1, 2 * t["vru_20m"]),
        ]
        for view, channel, value in signal:
            noise = rng.normal(0.0, 0.1, (b, 8, 8))
            images[:, planted_frame, view, channel] = torch.from_numpy(
                value[:, None, None] + noise
            ).float()
        batches.append({"inputs": {"images": images}, "sidecar": sidecar})
    return batches


@pytest.mark.parametrize("planted_frame", [1, 0])
def test_probes_find_a_planted_signal_in_the_newest_frame_and_only_there(planted_frame):
    """The probe's own pipeline (features of the newest frame pooled per view, targets from
    the sidecar, the ridge chosen and scored) on an encoder whose features hold the targets
    linearly: planted in the newest frame every probe scores near perfect; planted only in
    the older frame (the newest one noise) none scores above chance."""
    from types import SimpleNamespace

    rng = np.random.default_rng(planted_frame)
    module = SimpleNamespace(model=SimpleNamespace(encoder=_ChannelMeans()))
    tx, tt = probe.features(module, _planted_batches(rng, planted_frame), 400)
    vx, vt = probe.features(module, _planted_batches(rng, planted_frame), 300)
    assert tx.shape == (400, 4 * 3) and vx.shape == (300, 12)
    out = probe.probe(tx, tt, vx, vt)
    for name in probe.REGRESSION:
        value = out[name]["value"]
        assert value > 0.95 if planted_frame == 1 else value < 0.1, (name, value)
    for name in probe.DETECTION:
        value = out[name]["value"]
        assert value > 0.98 if planted_frame == 1 else value < 0.65, (name, value)


def test_probe_cli_on_a_checkpoint(ladder, tmp_path):
    _, out, rc = ladder
    assert rc == 0
    ckpt = out / "runs" / "ru_sidecar" / "seed0" / "checkpoints" / "best.ckpt"
    target = tmp_path / "probe.json"
    args = ["--ckpt", str(ckpt), "--out", str(target), "--train-samples", "40"]
    assert probe.main([*args, "--val-samples", "20", "--batch-size", "8"]) == 0
    (result,) = json.loads(target.read_text())
    assert result["config"] == "ru_sidecar" and result["features"] == 4 * 32
    assert result["seed"] == 0 and "git_revision" in result["provenance"]
    assert set(result["probes"]) == {*probe.REGRESSION, *probe.DETECTION}
    const = out / "runs" / "sim_state" / "seed0" / "checkpoints" / "best.ckpt"
    assert probe.main(["--ckpt", str(const), "--out", str(tmp_path / "x.json")]) == 2
