"""The frozen-feature cache: batches that carry the frozen stages' output train exactly as
the images do, shards are keyed by the frozen tensors, a missing shard is named, and a fit
builds and uses them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from datamodules.config import CacheConfig, DataConfig, LoaderConfig, SplitConfig
from datamodules.datamodule import LMDriveDataModule
from datamodules.errors import ConfigError, DataError
from datamodules.frame_cache.features import features_dir, features_status
from datamodules.frame_cache.store import cache_dir
from lit_modules import fit
from lit_modules.config import EncoderConfig, LossWeights, ModelConfig, PlannerConfig
from lit_modules.frozen_features import build_frozen_features
from lit_modules.losses import compute_losses
from lit_modules.module import LadderModule
from lit_modules.presets import config_path
from tests.conftest import FIT_SMALL
from tests.support.lmdrive_fixture import labelled_dataset

SIZE = (64, 48)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return labelled_dataset(tmp_path_factory.mktemp("frozen"), n=6)


def _datamodule(root) -> LMDriveDataModule:
    dm = LMDriveDataModule(
        DataConfig(
            root=str(root),
            splits=SplitConfig(ratio=(0.6, 0.2, 0.2)),
            image_size=SIZE,
            history=2,
            sample_interval=3,
            loader=LoaderConfig(batch_size=4, num_workers=0),
            cache=CacheConfig(enabled=True, frozen_features=True),
        )
    )
    dm.prepare_data()
    dm.setup("fit")
    return dm


def _module(seed: int = 0, stages: int = 3) -> LadderModule:
    torch.manual_seed(seed)
    cfg = ModelConfig(
        config_id="ru_sidecar",
        interface="student",
        encoder=EncoderConfig(
            backbone="lcnet_035",
            image_size=SIZE,
            history=2,
            frozen_stages=stages,
            history_grad=False,
        ),
        planner=PlannerConfig(hidden=32, layers=1, heads=2, dropout=0.0),
        losses=LossWeights(wp=1.0, obj=1.0, attr=0.5, sel=1.0, dyn=1.0, fwd=0.5),
    )
    return LadderModule(cfg).train()


def test_cached_frozen_features_give_the_same_loss_and_gradients(dataset):
    dm = _datamodule(dataset)
    plain = next(iter(dm.train_dataloader()))
    module = _module()
    summary = build_frozen_features(dm, module.model.encoder)
    assert (
        summary["built"]
        == summary["routes"]
        == len(dm.datasets["train"].routes) + len(dm.datasets["val"].routes)
    )
    dm.use_frozen_features(summary["name"])
    cached = next(iter(dm.train_dataloader()))
    assert cached["meta"]["sample_id"] == plain["meta"]["sample_id"]
    assert cached["inputs"]["images"].stride() == (0,) * 6  # black images, one byte
    assert cached["frozen"]["features"].shape[:3] == plain["inputs"]["images"].shape[:3]

    grads = []
    for batch in (plain, cached):
        module.zero_grad(set_to_none=True)
        torch.manual_seed(1)
        loss = compute_losses(module(batch), batch, module.cfg.losses)["total"]
        loss.backward()
        grads.append((loss.detach(), [p.grad for p in module.parameters() if p.requires_grad]))
    (la, ga), (lb, gb) = grads
    assert torch.allclose(la, lb, rtol=1e-5, atol=1e-6)
    assert all(torch.allclose(a, b, rtol=1e-4, atol=1e-6) for a, b in zip(ga, gb, strict=True))
    # Built once: a second build finds every shard up to date.
    assert build_frozen_features(dm, module.model.encoder)["built"] == 0


def test_shards_are_keyed_by_the_frozen_tensors_and_a_missing_one_is_named(dataset):
    dm = _datamodule(dataset)
    a, b = _module(seed=0).model.encoder, _module(seed=1).model.encoder
    assert a.feature_set_name() != b.feature_set_name()
    assert _module(seed=0).model.encoder.feature_set_name() == a.feature_set_name()
    build_frozen_features(dm, a)
    route = dm.datasets["train"].routes[0]
    folder = cache_dir(route.path, dm.cache_key, dm.cache_root)
    assert features_status(route, folder, dm.cache_key, a.feature_set_name()) == "ok"
    assert features_status(route, folder, dm.cache_key, b.feature_set_name()) == "missing"
    with pytest.raises(DataError, match=route.info.name):
        dm.use_frozen_features(b.feature_set_name())
    shard = np.load(features_dir(folder, a.feature_set_name()) / "features.npy", mmap_mode="r")
    assert shard.dtype == np.float32 and shard.shape[:2] == (route.num_frames, 4)


def test_frozen_features_need_the_frame_cache_and_a_splittable_backbone(dataset):
    with pytest.raises(ConfigError, match="frame cache"):
        CacheConfig(enabled=False, frozen_features=True)
    module = _module()
    cfg = replace(module.cfg.encoder, backbone="resnet18", frozen_stages=2)
    from lit_modules.encoder import ImageEncoder

    with pytest.raises(ConfigError, match="MobileNet or EfficientNet"):
        ImageEncoder(cfg, 16).frozen_features(torch.zeros(1, 3, 48, 64, dtype=torch.uint8))


def test_a_fit_builds_and_trains_on_the_frozen_features(dataset, tmp_path, capsys):
    run = tmp_path / "run"
    args = ["--config", str(config_path("plain_wp", "cpu")), "--data.config.root", str(dataset)]
    args += ["--trainer.default_root_dir", str(run), "--trainer.max_steps", "2"]
    args += ["--trainer.val_check_interval", "2", "--run.subset_val_every_n_steps", "0"]
    assert fit.main([*args, *FIT_SMALL]) == 0
    out = capsys.readouterr().out
    assert "frozen features: {'name': 'lcnet_035_s3_" in out and "'built': " in out
    from lit_modules.checkpoint import read_checkpoint

    prov = read_checkpoint(run / "checkpoints" / "last.ckpt")["ru_sidecar"]["provenance"]
    assert prov["data"]["frozen_features"].startswith("lcnet_035_s3_")
