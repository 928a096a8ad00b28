"""The Lightning DataModule over an LMDrive-layout dataset with offline sidecar labels."""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from datamodules.constants import H, generator_hash
from datamodules.dataset import SidecarDataset, sample_refs
from datamodules.errors import DataError
from datamodules.frame_cache.features import features_status, route_features
from datamodules.frame_cache.store import CacheKey, RouteFrames, cache_dir
from datamodules.lmdrive.conventions import VIEWS
from datamodules.lmdrive.reader import Route, RouteInfo, list_routes
from datamodules.prepare import Preparation, check_ready, prepare, unusable_routes
from datamodules.samples import collate
from datamodules.sampling import ResumableLoader, ShardedBatchSampler
from datamodules.sidecar.build import SUMMARY_FILE
from datamodules.sidecar.generator import RouteLabelArrays, label_dir
from datamodules.splits import PAPER_RATIO, SPLITS, SplitSpec, split_routes
from datamodules.teacher import TEACHER_MODES, read_teacher, teacher_targets

log = logging.getLogger(__name__)


def _check_arguments(teacher: str, teacher_file, views, history: int, interval: int) -> None:
    """Refuse settings that cannot make a dataset, naming the setting."""
    if teacher not in TEACHER_MODES:
        raise DataError(
            f"unknown teacher mode {teacher!r}", f"use one of {', '.join(TEACHER_MODES)}"
        )
    if teacher != "none" and not teacher_file:
        raise DataError(
            f"teacher mode {teacher!r} needs a teacher export",
            "pass data.teacher_file (written by python -m lit_modules.export_teacher)",
        )
    unknown = [v for v in views if v not in VIEWS]
    if unknown or not views:
        raise DataError(f"unknown views {unknown}", f"choose among {', '.join(VIEWS)}")
    if history < 1 or interval < 1:
        raise DataError(
            "history and sample_interval must be at least 1",
            "fix data.history / data.sample_interval",
        )


class LMDriveDataModule(L.LightningDataModule):
    """Route-disjoint splits of labelled routes, batched per the DESIGN §5 contract.

    Args:
        root: dataset root (route folders and ``dataset_index.txt``).
        labels_dir: where the label folders live (default: inside each route).
        build_labels: build missing or stale labels in ``prepare_data`` instead of refusing.
        label_workers: processes for that build.
        split_mode: ``route`` (the paper), ``town`` or ``weather`` held out.
        split_ratio: train/val/test route ratio for ``route`` mode.
        split_seed: seed of the route shuffle.
        val_holdout, test_holdout: towns (``town03``) or weather ids held out in the other modes.
        image_size: model input (width, height) per view.
        views: camera views fed to the model, in order.
        history: input history frames H (stride 5 frames).
        sample_interval: use every n-th frame of a training route as a sample.
        eval_sample_interval: the same for val/test (default: ``sample_interval``).
        generate_preset: when ``root`` holds no dataset, generate this embedded preset there
            first (``prepare_data``), e.g. ``quick``.
        batch_size, eval_batch_size: loader batch sizes.
        num_workers, pin_memory: DataLoader settings.
        seed: seed of the training sample order and the validation subset.
        subset_val_size: samples in the subset-validation loader.
        teacher: ``none``, ``valid`` (each sample's own teacher waypoints) or ``shuffled``
            (another sample's, under a fixed permutation).
        teacher_file: the teacher export for ``valid``/``shuffled``.
        sidecar_in_eval: deliver the sidecar group in val/test batches too (for the actor
            diagnostics; models only ever receive the inputs group).
        cache: read images from the model-resolution frame cache (built in ``prepare_data``
            when missing or stale) instead of decoding JPEGs on every step.
        cache_dir: where the cache lives (default: inside each route).
        images: read the camera images; off for models that never look at them, whose
            batches then carry black images of the contract's shape (no decoding, no copy).
            The sample set is the same either way.
        frozen_features: training and validation batches carry the encoder's frozen
            stages' output from the frozen-feature cache (a ``frozen`` group) and black
            images, once :meth:`use_frozen_features` names the cache
            (``python -m lit_modules.fit`` builds it and does); needs ``cache``.

    Under DDP each rank loads its own shard of every split (:mod:`datamodules.sampling`):
    run with ``trainer.use_distributed_sampler=false`` (``python -m lit_modules.fit`` sets it).
    """

    def __init__(
        self,
        root: str = "data/quick",
        labels_dir: str | None = None,
        build_labels: bool = False,
        label_workers: int = 1,
        split_mode: str = "route",
        split_ratio: tuple[float, float, float] = PAPER_RATIO,
        split_seed: int = 0,
        val_holdout: list[str] | None = None,
        test_holdout: list[str] | None = None,
        image_size: tuple[int, int] = (128, 96),
        views: tuple[str, ...] = VIEWS,
        history: int = H,
        sample_interval: int = 1,
        eval_sample_interval: int | None = None,
        generate_preset: str | None = None,
        batch_size: int = 16,
        eval_batch_size: int | None = None,
        num_workers: int = 2,
        pin_memory: bool = False,
        seed: int = 0,
        subset_val_size: int = 256,
        teacher: str = "none",
        teacher_file: str | None = None,
        sidecar_in_eval: bool = True,
        cache: bool = False,
        cache_dir: str | None = None,
        images: bool = True,
        frozen_features: bool = False,
    ):
        super().__init__()
        _check_arguments(teacher, teacher_file, views, history, sample_interval)
        self.root = Path(root)
        self.labels_root = Path(labels_dir) if labels_dir else None
        self.split = SplitSpec(
            split_mode,
            tuple(split_ratio),
            split_seed,
            tuple(val_holdout or ()),
            tuple(test_holdout or ()),
        )
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.views = tuple(views)
        self.history = history
        self.sample_interval = sample_interval
        self.eval_sample_interval = eval_sample_interval or sample_interval
        self.batch_size = batch_size
        self.eval_batch_size = eval_batch_size or batch_size
        self.num_workers = num_workers
        self.pin_memory = pin_memory
        self.seed = seed
        self.subset_val_size = subset_val_size
        self.teacher = teacher
        self.teacher_file = Path(teacher_file) if teacher_file else None
        self.sidecar_in_eval = sidecar_in_eval
        self.cache_key = CacheKey(self.image_size, self.views) if cache else None
        self.cache_root = Path(cache_dir) if cache_dir else None
        self.images = images
        if frozen_features and not cache:
            raise DataError(
                "data.frozen_features needs the frame cache (the features are built from it)",
                "set data.cache=true or data.frozen_features=false",
            )
        self.frozen_features = frozen_features
        self.features_name: str | None = None
        self.preparation = Preparation(
            self.root,
            self.labels_root,
            build_labels,
            label_workers,
            generate_preset,
            self.cache_key,
            self.cache_root,
        )
        self.datasets: dict[str, SidecarDataset] = {}
        self.report: dict = {}

    @classmethod
    def from_run_config(cls, run_config: str | dict | None, **overrides) -> LMDriveDataModule:
        """The DataModule a run trained on, from its stored config (the ``data`` section),
        with ``overrides`` that are not ``None``. It never simulates new routes and carries
        no teacher targets and no frozen features (both are only for training)."""
        import yaml

        cfg = yaml.safe_load(run_config) if isinstance(run_config, str) else (run_config or {})
        data = dict(cfg.get("data") or {})
        data.update({k: v for k, v in overrides.items() if v is not None})
        data.update(teacher="none", teacher_file=None, generate_preset=None, frozen_features=False)
        return cls(**data)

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
                    "let python -m lit_modules.fit build them (data.frozen_features=true)",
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
        splits = split_routes(usable, self.split)
        teacher = read_teacher(self.teacher_file) if self.teacher != "none" else None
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
        refs, bad_frames = sample_refs(
            labels,
            [f.frame_ok for f in frames] if frames is not None else None,
            self.history,
            self.sample_interval if name == "train" else self.eval_sample_interval,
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
            self.image_size,
            self.history,
            self.views,
            teacher=None,
            with_sidecar=(name == "train" or self.sidecar_in_eval),
            frames=frames,
            images=self.images,
        )
        if teacher is not None and name == "train":
            ids = [ds.sample_id(i) for i in range(len(ds))]
            ds.teacher = teacher_targets(ids, teacher, self.teacher, self.seed, self.teacher_file)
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
            seed=self.seed,
            rank=trainer.global_rank if trainer is not None else 0,
            world_size=trainer.world_size if trainer is not None else 1,
            even=shuffle,
        )
        kwargs = {
            "batch_sampler": sampler,
            # Its own generator: making an iterator then never draws from the global random
            # stream, so validations and resumes leave the training's dropout masks alone.
            "generator": torch.Generator().manual_seed(self.seed),
            "num_workers": self.num_workers,
            "pin_memory": self.pin_memory,
            "collate_fn": collate,
            "persistent_workers": self.num_workers > 0,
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
            raise DataError(f"there is no {name} split", "give it routes (split_ratio / holdouts)")
        return self.datasets[name]

    def train_dataloader(self) -> DataLoader:
        return self._loader(self._need("train"), self.batch_size, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self._need("val"), self.eval_batch_size, shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self._need("test"), self.eval_batch_size, shuffle=False)

    def subset_val_dataloader(self) -> DataLoader:
        """A fixed, seeded subset of the validation split for frequent checks."""
        return self.subset_dataloader("val", self.subset_val_size)

    def subset_dataloader(self, split: str, size: int) -> DataLoader:
        """``size`` samples of ``split`` drawn without replacement under the DataModule's
        seed, in sample order (the same subset every time)."""
        ds = self._need(split)
        n = min(size, len(ds))
        idx = np.sort(np.random.default_rng(self.seed).choice(len(ds), size=n, replace=False))
        return self._loader(Subset(ds, idx.tolist()), self.eval_batch_size, shuffle=False)

    def split_dataloader(self, split: str) -> DataLoader:
        return self._loader(self._need(split), self.eval_batch_size, shuffle=False)
