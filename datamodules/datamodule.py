"""The Lightning DataModule over an LMDrive-layout dataset with offline sidecar labels."""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from datamodules.config import DataConfig, run_data_config
from datamodules.constants import generator_hash
from datamodules.dataset import SidecarDataset, sample_refs
from datamodules.errors import DataError
from datamodules.frame_cache.features import features_status, route_features
from datamodules.frame_cache.store import CacheKey, RouteFrames, cache_dir
from datamodules.lmdrive.reader import Route, RouteInfo, list_routes
from datamodules.prepare import Preparation, check_ready, prepare, unusable_routes
from datamodules.samples import collate
from datamodules.sampling import ResumableLoader, ShardedBatchSampler
from datamodules.sidecar.build import SUMMARY_FILE
from datamodules.sidecar.generator import RouteLabelArrays, label_dir
from datamodules.splits import SPLITS, split_routes
from datamodules.teacher import read_teacher, teacher_targets

log = logging.getLogger(__name__)


class LMDriveDataModule(L.LightningDataModule):
    """Route-disjoint splits of labelled routes, batched per the DESIGN §5 contract.

    Args:
        config: the dataset, splits, samples and loaders (:class:`DataConfig`;
            ``data.config`` in a run's YAML and on the command line).

    Under DDP each rank loads its own shard of every split (:mod:`datamodules.sampling`):
    run with ``trainer.use_distributed_sampler=false`` (``python -m lit_modules.fit`` sets it).
    """

    def __init__(self, config: DataConfig = DataConfig()):  # noqa: B008 - frozen dataclass default
        super().__init__()
        self.config = config if isinstance(config, DataConfig) else DataConfig.from_dict(config)
        c = self.config
        self.root = Path(c.root)
        self.labels_root = Path(c.labels.dir) if c.labels.dir else None
        self.teacher_file = Path(c.teacher.file) if c.teacher.file else None
        self.cache_key = CacheKey(c.image_size, c.views) if c.cache.enabled else None
        self.cache_root = Path(c.cache.dir) if c.cache.dir else None
        self.features_name: str | None = None
        self.preparation = Preparation(
            self.root,
            self.labels_root,
            c.labels.build,
            c.labels.workers,
            c.generate_preset,
            self.cache_key,
            self.cache_root,
        )
        self.datasets: dict[str, SidecarDataset] = {}
        self.report: dict = {}

    @classmethod
    def from_run_config(
        cls, run_config: str | dict | None, overrides: Mapping[str, Any] | None = None
    ) -> LMDriveDataModule:
        """The DataModule a run trained on, from its stored config (:func:`run_data_config`),
        with the ``overrides`` (dotted field paths, ``loader.eval_batch_size``) that are not
        ``None``. It never simulates new routes and carries no teacher targets and no
        frozen features (both are only for training)."""
        import yaml

        cfg = yaml.safe_load(run_config) if isinstance(run_config, str) else (run_config or {})
        changes = {k: v for k, v in (overrides or {}).items() if v is not None}
        changes.update(
            {
                "teacher.mode": "none",
                "teacher.file": None,
                "generate_preset": None,
                "cache.frozen_features": False,
            }
        )
        return cls(run_data_config(cfg).replaced(changes))

    def prepare_data(self) -> None:
        prepare(self.preparation)

    def fingerprint(self) -> dict:
        """Which data a run sees: root, per split its routes (names hashed) and samples, the
        label generator hash and the frame cache key (provenance of every artifact)."""
        if not self.datasets:
            return {}
        splits = {}
        for name, ds in self.datasets.items():
            names = sorted(r.info.name for r in ds.routes)
            splits[name] = {
                "routes": len(names),
                "samples": len(ds),
                "routes_sha1": hashlib.sha1("\n".join(names).encode()).hexdigest()[:16],
            }
        cache = (
            {"key": self.cache_key.name, "hash": self.cache_key.hash} if self.cache_key else None
        )
        return {
            "root": str(self.root),
            "generator_hash": generator_hash(),
            "frame_cache": cache,
            "frozen_features": self.features_name,
            "splits": splits,
        }

    def use_frozen_features(self, name: str) -> None:
        """Serve the training and validation splits the frozen-feature cache ``name``
        (every route's shard must be up to date); evaluation keeps the images."""
        for split in ("train", "val"):
            ds = self.datasets.get(split)
            if ds is None:
                continue
            folders = [cache_dir(r.path, self.cache_key, self.cache_root) for r in ds.routes]
            bad = [
                f"{r.info.name} ({status})"
                for r, folder in zip(ds.routes, folders, strict=True)
                if (status := features_status(r, folder, self.cache_key, name)) != "ok"
            ]
            if bad:
                raise DataError(
                    f"frozen features {name} are not built for {len(bad)} {split} routes: "
                    f"{', '.join(bad[:5])}",
                    "let python -m lit_modules.fit build them "
                    "(data.config.cache.frozen_features=true)",
                    self.root,
                )
            ds.features = [route_features(folder, name) for folder in folders]
            ds.images = False
        self.features_name = name

    # --- splits and samples --------------------------------------------------------------

    def setup(self, stage: str | None = None) -> None:
        if self.datasets:
            return
        infos = list_routes(self.root)
        check_ready(self.preparation, infos)
        failed = unusable_routes(self.preparation)
        usable = [i for i in infos if i.name not in failed]
        if failed:
            log.warning(
                "%d routes have no labels or cache (unreadable records or images, see %s and "
                "the cache summary) and are left out",
                len(failed),
                SUMMARY_FILE,
            )
        splits = split_routes(usable, self.config.splits)
        teacher = read_teacher(self.teacher_file) if self.config.teacher.mode != "none" else None
        self.report = {"routes_without_labels": sorted(failed), "splits": {}}
        for name in SPLITS:
            ds = self._dataset(name, splits[name], teacher)
            if ds is not None:
                self.datasets[name] = ds

    def _dataset(self, name: str, infos: list[RouteInfo], teacher) -> SidecarDataset | None:
        if not infos:
            return None
        routes = [Route(i) for i in infos]
        labels = [RouteLabelArrays(label_dir(r.path, self.labels_root)) for r in routes]
        frames = (
            [RouteFrames(cache_dir(r.path, self.cache_key, self.cache_root)) for r in routes]
            if self.cache_key is not None
            else None
        )
        c = self.config
        refs, bad_frames = sample_refs(
            labels,
            [f.frame_ok for f in frames] if frames is not None else None,
            c.history,
            c.sample_interval if name == "train" else c.eval_interval,
            training=name == "train",
        )
        if not refs:
            raise DataError(
                f"the {name} split has {len(infos)} routes but no valid samples",
                "use longer routes or more of them (a sample needs its history and, for val/test, its final waypoint)",
                self.root,
            )
        ds = SidecarDataset(
            routes,
            labels,
            refs,
            c.image_size,
            c.history,
            c.views,
            teacher=None,
            with_sidecar=(name == "train" or c.sidecar_in_eval),
            frames=frames,
            images=c.images,
        )
        if teacher is not None and name == "train":
            ids = [ds.sample_id(i) for i in range(len(ds))]
            ds.teacher = teacher_targets(ids, teacher, c.teacher.mode, c.seed, self.teacher_file)
        self.report["splits"][name] = {
            "routes": len(infos),
            "samples": len(refs),
            "skipped_bad_images": bad_frames,
        }
        return ds

    # --- loaders ---------------------------------------------------------------------------

    def _loader(self, ds, batch_size: int, shuffle: bool) -> DataLoader:
        """Batches of this rank's shard (the whole split on one device); the training
        loader's position is saved in checkpoints so that a resumed fit is exact."""
        trainer = self.trainer
        sampler = ShardedBatchSampler(
            len(ds),
            batch_size,
            shuffle=shuffle,
            seed=self.config.seed,
            rank=trainer.global_rank if trainer is not None else 0,
            world_size=trainer.world_size if trainer is not None else 1,
            even=shuffle,
        )
        kwargs = {
            "batch_sampler": sampler,
            # Its own generator: making an iterator then never draws from the global random
            # stream, so validations and resumes leave the training's dropout masks alone.
            "generator": torch.Generator().manual_seed(self.config.seed),
            "num_workers": self.config.loader.num_workers,
            "pin_memory": self.config.loader.pin_memory,
            "collate_fn": collate,
            "persistent_workers": self.config.loader.num_workers > 0,
        }
        if shuffle:
            return ResumableLoader(ds, consumed=self._trained_batches, **kwargs)
        return DataLoader(ds, **kwargs)

    def _trained_batches(self) -> int:
        """Batches of the current epoch the training loop has run its step on."""
        if self.trainer is None:
            return 0
        return self.trainer.fit_loop.epoch_loop.batch_progress.current.processed

    def _need(self, name: str) -> SidecarDataset:
        if not self.datasets:
            self.setup()
        if name not in self.datasets:
            raise DataError(
                f"there is no {name} split",
                "give it routes (data.config.splits.ratio / splits.val_holdout, test_holdout)",
            )
        return self.datasets[name]

    def train_dataloader(self) -> DataLoader:
        return self._loader(self._need("train"), self.config.loader.batch_size, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self._need("val"), self.config.loader.eval_batch, shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self._need("test"), self.config.loader.eval_batch, shuffle=False)

    def subset_val_dataloader(self) -> DataLoader:
        """A fixed, seeded subset of the validation split for frequent checks."""
        return self.subset_dataloader("val", self.config.subset_val_size)

    def subset_dataloader(self, split: str, size: int) -> DataLoader:
        """``size`` samples of ``split`` drawn without replacement under the DataModule's
        seed, in sample order (the same subset every time)."""
        ds = self._need(split)
        n = min(size, len(ds))
        idx = np.sort(
            np.random.default_rng(self.config.seed).choice(len(ds), size=n, replace=False)
        )
        return self._loader(Subset(ds, idx.tolist()), self.config.loader.eval_batch, shuffle=False)

    def split_dataloader(self, split: str) -> DataLoader:
        return self._loader(self._need(split), self.config.loader.eval_batch, shuffle=False)
