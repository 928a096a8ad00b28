"""``fit`` under DDP: two CPU processes (gloo), disjoint training shards whose union is the
training set, every validation sample evaluated once, a checkpoint that loads."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from lit_modules.checkpoint import load_module
from tests.conftest import FIT_SMALL
from tests.support.lmdrive_fixture import labelled_dataset

ROOT = Path(__file__).resolve().parents[2]


def test_two_process_ddp_fit_shards_the_data(tmp_path):
    data = labelled_dataset(tmp_path / "data", n=10)
    run, probe = tmp_path / "run", tmp_path / "probe"
    callback = {
        "class_path": "tests.support.ddp_probe.RecordSamples",
        "init_args": {"out": str(probe)},
    }
    cmd = [sys.executable, "-m", "lit_modules.fit", "--config", "configs/cpu/plain_wp.yaml"]
    cmd += [*FIT_SMALL, "--data.config.root", str(data), "--trainer.default_root_dir", str(run)]
    cmd += ["--data.config.sample_interval", "4", "--data.config.loader.batch_size", "5"]
    cmd += ["--trainer.max_epochs", "1"]
    cmd += ["--trainer.max_steps", "-1", "--trainer.val_check_interval", "3"]
    cmd += ["--run.subset_val_every_n_steps", "2", "--run.checkpoint_every_n_steps", "3"]
    cmd += ["--trainer.accelerator", "cpu", "--trainer.devices", "2", "--trainer.strategy", "ddp"]
    cmd += ["--trainer.callbacks+", json.dumps(callback)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    ranks = [json.loads((probe / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert [r["world_size"] for r in ranks] == [2, 2]

    from datamodules.config import DataConfig, LoaderConfig, SplitConfig
    from datamodules.datamodule import LMDriveDataModule

    dm = LMDriveDataModule(
        DataConfig(
            root=str(data),
            splits=SplitConfig(ratio=(0.6, 0.2, 0.2)),
            image_size=(64, 48),
            history=2,
            sample_interval=4,
            eval_sample_interval=3,
            loader=LoaderConfig(num_workers=0),
        )
    )
    dm.setup("fit")
    train = {dm.datasets["train"].sample_id(i) for i in range(len(dm.datasets["train"]))}
    val = [dm.datasets["val"].sample_id(i) for i in range(len(dm.datasets["val"]))]
    seen = [[i for b in r["train"] for i in b] for r in ranks]
    assert not set(seen[0]) & set(seen[1])
    assert sorted(seen[0] + seen[1]) == sorted(train)  # one epoch: every sample exactly once
    assert len(ranks[0]["train"]) == len(ranks[1]["train"])  # equal optimizer steps
    # Each validation pass covers the validation split exactly once across the two ranks,
    # so the sum-reduced metrics are exact.
    assert len(ranks[0]["val"]) == len(ranks[1]["val"]) >= 1
    for a, b in zip(ranks[0]["val"], ranks[1]["val"], strict=True):
        assert not set(a) & set(b) and sorted(a + b) == sorted(val)
    ckpts = sorted(p.name for p in (run / "checkpoints").glob("*.ckpt"))
    assert "best.ckpt" in ckpts and "last.ckpt" in ckpts
    module, entry = load_module(run / "checkpoints" / "last.ckpt")
    assert module.cfg.config_id == "plain_wp" and entry["provenance"]["global_step"] > 0
