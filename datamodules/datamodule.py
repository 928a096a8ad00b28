"""The Lightning DataModule over an LMDrive-layout dataset with offline sidecar labels."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import lightning as L
import numpy as np
from torch.utils.data import DataLoader, Subset

from datamodules.constants import HISTORY_STRIDE, H, T
from datamodules.dataset import SampleRef, SidecarDataset, history_frames
from datamodules.errors import DataError
from datamodules.frame_cache.build import build_frame_cache, failed_routes
from datamodules.frame_cache.store import CacheKey, RouteFrames, cache_dir, cache_status
from datamodules.lmdrive.conventions import VIEWS
from datamodules.lmdrive.reader import Route, RouteInfo, list_routes
from datamodules.parallel import Engine
from datamodules.samples import collate
from datamodules.sampling import ShardedBatchSampler
from datamodules.sidecar.build import SUMMARY_FILE, build_labels
from datamodules.sidecar.generator import RouteLabelArrays, label_dir, label_status
from datamodules.splits import PAPER_RATIO, SPLITS, SplitSpec, split_routes

log = logging.getLogger(__name__)
TEACHER_MODES = ("none", "valid", "shuffled")


def read_teacher(path: Path) -> dict[str, np.ndarray]:
    """Teacher waypoints keyed by ``sample_id`` from an export (Parquet: sample_id, waypoints)."""
    import pyarrow.parquet as pq

    if not Path(path).exists():
        raise DataError(
            "teacher export not found",
            "train the sim_state teacher and run python -m lit_modules.export_teacher, "
            "then pass its file as data.teacher_file",
            path,
        )
    table = pq.read_table(path, columns=["sample_id", "waypoints"])
    ids = table.column("sample_id").to_pylist()
    wps = table.column("waypoints").to_pylist()
    return {
        sid: np.asarray(w, dtype=np.float32).reshape(T, 2) for sid, w in zip(ids, wps, strict=True)
    }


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
    ):
        super().__init__()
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
        if history < 1 or sample_interval < 1:
            raise DataError(
                "history and sample_interval must be at least 1",
                "fix data.history / data.sample_interval",
            )
        self.root = Path(root)
        self.labels_root = Path(labels_dir) if labels_dir else None
        self.build_missing = build_labels
        self.label_workers = label_workers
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
        self.generate_preset = generate_preset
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
        self.datasets: dict[str, SidecarDataset] = {}
        self.report: dict = {}

    # --- labels --------------------------------------------------------------------------

    def _failed_routes(self) -> set[str]:
        path = (self.labels_root or self.root) / SUMMARY_FILE
        if not path.exists():
            return set()
        return {r["route"] for r in json.loads(path.read_text()).get("failed_routes", [])}

    def _label_problems(self, infos: list[RouteInfo]) -> dict[str, list[str]]:
        failed = self._failed_routes()
        problems: dict[str, list[str]] = {}
        for info in infos:
            if info.name in failed:
                continue
            status = label_status(Route(info), self.labels_root)
            if status != "ok":
                problems.setdefault(status, []).append(info.name)
        return problems

    def prepare_data(self) -> None:
        if self.generate_preset and not (self.root / "dataset_index.txt").exists():
            self._generate()
        if self.build_missing:
            infos = list_routes(self.root)
            if self._label_problems(infos):
                build_labels(self.root, self.label_workers, self.labels_root, progress=True)
        if self.cache_key is not None and self._cache_problems(list_routes(self.root)):
            build_frame_cache(
                self.root, self.cache_key, Engine(self.label_workers), self.cache_root
            )

    def _cache_problems(self, infos: list[RouteInfo]) -> dict[str, list[str]]:
        skip = self._failed_routes() | failed_routes(self.root, self.cache_key, self.cache_root)
        problems: dict[str, list[str]] = {}
        for info in infos:
            if info.name not in skip:
                status = cache_status(Route(info), self.cache_key, self.cache_root)
                if status != "ok":
                    problems.setdefault(status, []).append(info.name)
        return problems

    def _generate(self) -> None:
        import os

        from datamodules.sim.errors import SimError
        from datamodules.sim.generate import generate
        from datamodules.sim.presets import get_preset

        print(
            f"no dataset at {self.root}: generating the embedded {self.generate_preset!r} preset there"
        )
        try:
            generate(
                self.root,
                get_preset(self.generate_preset),
                seed=0,
                workers=max(1, os.cpu_count() or 1),
            )
        except SimError as exc:
            raise DataError(str(exc.problem), exc.fix, self.root) from exc

    # --- splits and samples --------------------------------------------------------------

    def setup(self, stage: str | None = None) -> None:
        if self.datasets:
            return
        infos = list_routes(self.root)
        problems = self._label_problems(infos)
        if problems:
            detail = "; ".join(f"{len(v)} {k} (e.g. {v[0]})" for k, v in sorted(problems.items()))
            raise DataError(
                f"sidecar labels are not usable: {detail}",
                f"run: python -m datamodules build-labels {self.root}"
                + (f" --labels-dir {self.labels_root}" if self.labels_root else "")
                + " (or set data.build_labels=true); stale labels were built with other constants",
                self.root,
            )
        failed = self._failed_routes()
        if self.cache_key is not None:
            self._check_cache(infos)
            failed |= failed_routes(self.root, self.cache_key, self.cache_root)
        usable = [i for i in infos if i.name not in failed]
        if failed:
            log.warning(
                "%d routes have no labels (unreadable records, see %s) and are left out",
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

    def _check_cache(self, infos: list[RouteInfo]) -> None:
        problems = self._cache_problems(infos)
        if problems:
            detail = "; ".join(f"{len(v)} {k} (e.g. {v[0]})" for k, v in sorted(problems.items()))
            w, h = self.image_size
            raise DataError(
                f"the {self.cache_key.name} frame cache is not usable: {detail}",
                f"run: python -m datamodules cache {self.root} --image-size {w}x{h} "
                f"--views {' '.join(self.views)}"
                + (f" --cache-dir {self.cache_root}" if self.cache_root else "")
                + " (fit builds it itself); stale shards were built with another resize filter",
                self.root,
            )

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
        refs: list[SampleRef] = []
        bad_frames = 0
        first = HISTORY_STRIDE * (self.history - 1)
        for ri, lab in enumerate(labels):
            ok = np.asarray(lab["frame_ok"])
            if frames is not None:
                ok = ok & frames[ri].frame_ok
            wmask = np.asarray(lab["waypoint_mask"])
            interval = self.sample_interval if name == "train" else self.eval_sample_interval
            for t in range(first, len(ok), interval):
                valid = wmask[t, -1] if name != "train" else wmask[t].any()
                if not valid:
                    continue
                if not all(ok[f] for f in history_frames(t, self.history)):
                    bad_frames += 1
                    continue
                refs.append(SampleRef(ri, t))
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
            ds.teacher = self._teacher_for(ds, teacher)
        self.report["splits"][name] = {
            "routes": len(infos),
            "samples": len(refs),
            "skipped_bad_images": bad_frames,
        }
        return ds

    def _teacher_for(
        self, ds: SidecarDataset, teacher: dict[str, np.ndarray]
    ) -> dict[str, np.ndarray]:
        ids = [ds.sample_id(i) for i in range(len(ds))]
        missing = [s for s in ids if s not in teacher]
        if missing:
            raise DataError(
                f"the teacher export lacks {len(missing)} of {len(ids)} training samples (e.g. {missing[0]})",
                "re-export the teacher for this dataset and split: python -m lit_modules.export_teacher",
                self.teacher_file,
            )
        if self.teacher == "valid":
            return {s: teacher[s] for s in ids}
        # Walk a seeded random order and give each sample the next one's targets: a fixed
        # pairing in which no sample keeps its own (for more than one sample).
        order = np.random.default_rng(self.seed).permutation(len(ids))
        perm = np.empty(len(ids), dtype=np.int64)
        perm[order] = np.roll(order, -1)
        return {s: teacher[ids[j]] for s, j in zip(ids, perm, strict=True)}

    # --- loaders ---------------------------------------------------------------------------

    def _loader(self, ds, batch_size: int, shuffle: bool) -> DataLoader:
        """Batches of this rank's shard (the whole split on one device)."""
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
        return DataLoader(
            ds,
            batch_sampler=sampler,
            num_workers=self.num_workers,
            pin_memory=self.pin_memory,
            collate_fn=collate,
            persistent_workers=self.num_workers > 0,
        )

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
        ds = self._need("val")
        n = min(self.subset_val_size, len(ds))
        idx = np.sort(np.random.default_rng(self.seed).choice(len(ds), size=n, replace=False))
        return self._loader(Subset(ds, idx.tolist()), self.eval_batch_size, shuffle=False)

    def split_dataloader(self, split: str) -> DataLoader:
        return self._loader(self._need(split), self.eval_batch_size, shuffle=False)
