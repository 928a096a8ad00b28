"""Typed, frozen configuration of the data a run reads, validated at construction.

:class:`~datamodules.datamodule.LMDriveDataModule` takes one :class:`DataConfig` as
``config``, so LightningCLI reads ``data.config`` (``--data.config.loader.batch_size 4``)
as it reads the model's ``model.config``; a run's stored config rebuilds it
(:func:`run_data_config`, which also reads the flat ``data`` section runs stored before the
DataModule took one config). Every error names the setting as a config file spells it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from typing import Any

from datamodules.constants import H
from datamodules.errors import ConfigError
from datamodules.lmdrive.conventions import VIEWS
from datamodules.splits import PAPER_RATIO, SPLIT_MODES, holdout_key
from datamodules.teacher import TEACHER_MODES

SECTION = "data.config"


def _at_least(value: int | None, low: int, name: str, fix: str) -> None:
    if value is not None and value < low:
        raise ConfigError(f"{SECTION}.{name}={value} is below {low}", fix)


@dataclass(frozen=True)
class LabelConfig:
    """The offline sidecar labels (DESIGN §6) and whether a run may build them.

    Args:
        dir: where the label folders live (default: inside each route).
        build: build missing or stale labels in ``prepare_data`` instead of refusing.
        workers: processes for that build.
    """

    dir: str | None = None
    build: bool = False
    workers: int = 1

    def __post_init__(self) -> None:
        _at_least(self.workers, 1, "labels.workers", "use at least one process")


@dataclass(frozen=True)
class SplitConfig:
    """How routes are assigned to the route-disjoint splits.

    Args:
        mode: ``route`` (the paper: routes shuffled with ``seed`` and cut by ``ratio``),
            ``town`` or ``weather`` (the routes of ``val_holdout`` / ``test_holdout`` in
            val / test, the rest in train).
        ratio: train/val/test route ratio for ``route`` mode.
        seed: seed of the route shuffle.
        val_holdout: towns (``town03``) or weather ids held out for val in the other modes.
        test_holdout: the same for test.
    """

    mode: str = "route"
    ratio: tuple[float, float, float] = PAPER_RATIO
    seed: int = 0
    val_holdout: tuple[str | int, ...] = ()
    test_holdout: tuple[str | int, ...] = ()

    def __post_init__(self) -> None:
        # Lists (YAML, Python callers) held as tuples, as a frozen config holds them.
        for name in ("ratio", "val_holdout", "test_holdout"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if self.mode not in SPLIT_MODES:
            raise ConfigError(
                f"unknown {SECTION}.splits.mode {self.mode!r}",
                f"use one of {', '.join(SPLIT_MODES)}",
            )
        if self.mode == "route":
            if len(self.ratio) != 3 or min(self.ratio) < 0 or sum(self.ratio) <= 0:
                raise ConfigError(
                    f"{SECTION}.splits.ratio {self.ratio} is not three non-negative numbers",
                    "pass e.g. [0.76, 0.12, 0.12]",
                )
            return
        if not self.val_holdout or not self.test_holdout:
            raise ConfigError(
                f"{SECTION}.splits.mode {self.mode} needs splits.val_holdout and "
                "splits.test_holdout",
                "name the held-out towns (e.g. town03) or weather ids for val and for test",
            )
        held = {}
        for name in ("val_holdout", "test_holdout"):
            try:
                held[name] = {holdout_key(v, self.mode) for v in getattr(self, name)}
            except ValueError:
                raise ConfigError(
                    f"{SECTION}.splits.{name} {getattr(self, name)} are not {self.mode} ids",
                    "name towns as town03 (or 3) and weathers by their number",
                ) from None
        both = held["val_holdout"] & held["test_holdout"]
        if both:
            raise ConfigError(
                f"{sorted(both)} held out for both val and test "
                f"({SECTION}.splits.val_holdout, splits.test_holdout)",
                "hold each out for one split only",
            )


@dataclass(frozen=True)
class LoaderConfig:
    """DataLoader settings.

    Args:
        batch_size: training batch size (per device under DDP).
        eval_batch_size: validation and test batch size (default: ``batch_size``).
        num_workers: loader worker processes (0: batches assembled in the training process).
        pin_memory: the DataLoader's ``pin_memory``.
    """

    batch_size: int = 16
    eval_batch_size: int | None = None
    num_workers: int = 2
    pin_memory: bool = False

    def __post_init__(self) -> None:
        _at_least(self.batch_size, 1, "loader.batch_size", "use a batch of at least 1")
        _at_least(
            self.eval_batch_size,
            1,
            "loader.eval_batch_size",
            "use a batch of at least 1, or null for loader.batch_size",
        )
        _at_least(self.num_workers, 0, "loader.num_workers", "use 0 or more workers")

    @property
    def eval_batch(self) -> int:
        """The val/test batch size, ``batch_size`` unless set."""
        return self.eval_batch_size or self.batch_size


@dataclass(frozen=True)
class TeacherConfig:
    """Teacher targets of the training split (DESIGN §7b).

    Args:
        mode: ``none``, ``valid`` (each sample's own teacher waypoints) or ``shuffled``
            (another sample's, under a fixed permutation drawn from ``data.config.seed``).
        file: the teacher export for ``valid``/``shuffled``.
    """

    mode: str = "none"
    file: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in TEACHER_MODES:
            raise ConfigError(
                f"unknown {SECTION}.teacher.mode {self.mode!r}",
                f"use one of {', '.join(TEACHER_MODES)}",
            )
        if self.mode != "none" and not self.file:
            raise ConfigError(
                f"{SECTION}.teacher.mode {self.mode!r} needs a teacher export",
                f"pass {SECTION}.teacher.file (written by python -m lit_modules.export_teacher)",
            )


@dataclass(frozen=True)
class CacheConfig:
    """The model-resolution frame cache and the frozen-feature cache inside it.

    Args:
        enabled: read images from the frame cache (built in ``prepare_data`` when missing
            or stale) instead of decoding JPEGs on every step.
        dir: where the cache lives (default: inside each route).
        frozen_features: training and validation batches carry the encoder's frozen
            stages' output from the frozen-feature cache (a ``frozen`` group) and black
            images, once ``LMDriveDataModule.use_frozen_features`` names the cache
            (``python -m lit_modules.fit`` builds it and does); needs ``enabled``.
    """

    enabled: bool = False
    dir: str | None = None
    frozen_features: bool = False

    def __post_init__(self) -> None:
        if self.frozen_features and not self.enabled:
            raise ConfigError(
                f"{SECTION}.cache.frozen_features needs the frame cache (the features are "
                "built from it)",
                f"set {SECTION}.cache.enabled=true or {SECTION}.cache.frozen_features=false",
            )


@dataclass(frozen=True)
class DataConfig:
    """The dataset, its splits and samples, and how they are batched.

    Args:
        root: dataset root (route folders and ``dataset_index.txt``).
        generate_preset: when ``root`` holds no dataset, generate this embedded preset
            there first (``prepare_data``), e.g. ``quick``.
        labels: the sidecar labels (:class:`LabelConfig`).
        splits: the route-disjoint splits (:class:`SplitConfig`).
        image_size: model input (width, height) per view.
        views: camera views fed to the model, in order.
        history: input history frames H (stride 5 frames).
        sample_interval: use every n-th frame of a training route as a sample.
        eval_sample_interval: the same for val/test (default: ``sample_interval``).
        images: read the camera images; off for models that never look at them, whose
            batches then carry black images of the contract's shape (no decoding, no
            copy). The sample set is the same either way.
        sidecar_in_eval: deliver the sidecar group in val/test batches too (for the actor
            diagnostics; models only ever receive the inputs group).
        seed: seed of the training sample order, the validation subset and the shuffled
            teacher's permutation.
        subset_val_size: samples in the subset-validation loader.
        loader: DataLoader settings (:class:`LoaderConfig`).
        teacher: teacher targets (:class:`TeacherConfig`).
        cache: the frame and frozen-feature caches (:class:`CacheConfig`).
    """

    root: str = "data/quick"
    generate_preset: str | None = None
    labels: LabelConfig = field(default_factory=LabelConfig)
    splits: SplitConfig = field(default_factory=SplitConfig)
    image_size: tuple[int, int] = (128, 96)
    views: tuple[str, ...] = VIEWS
    history: int = H
    sample_interval: int = 1
    eval_sample_interval: int | None = None
    images: bool = True
    sidecar_in_eval: bool = True
    seed: int = 0
    subset_val_size: int = 256
    loader: LoaderConfig = field(default_factory=LoaderConfig)
    teacher: TeacherConfig = field(default_factory=TeacherConfig)
    cache: CacheConfig = field(default_factory=CacheConfig)

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "image_size", tuple(int(x) for x in self.image_size))
        except (TypeError, ValueError):
            raise ConfigError(
                f"{SECTION}.image_size {self.image_size!r} is not a (width, height) in pixels",
                "pass e.g. [128, 96]",
            ) from None
        object.__setattr__(self, "views", tuple(self.views))
        if not self.root:
            raise ConfigError(f"{SECTION}.root is empty", "name the dataset root")
        if len(self.image_size) != 2 or min(self.image_size) < 1:
            raise ConfigError(
                f"{SECTION}.image_size {self.image_size} is not a positive (width, height)",
                "pass e.g. [128, 96]",
            )
        unknown = [v for v in self.views if v not in VIEWS]
        if unknown or not self.views or len(set(self.views)) != len(self.views):
            raise ConfigError(
                f"{SECTION}.views {list(self.views)} are not distinct camera views",
                f"choose among {', '.join(VIEWS)}, each once",
            )
        _at_least(self.history, 1, "history", "use at least one history frame")
        _at_least(self.sample_interval, 1, "sample_interval", "use every n-th frame, n >= 1")
        _at_least(
            self.eval_sample_interval,
            1,
            "eval_sample_interval",
            "use every n-th frame, n >= 1, or null for sample_interval",
        )
        _at_least(self.subset_val_size, 1, "subset_val_size", "use at least one sample")

    @property
    def eval_interval(self) -> int:
        """The val/test sample interval, ``sample_interval`` unless set."""
        return self.eval_sample_interval or self.sample_interval

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> DataConfig:
        """The config a run stored (``data.config``); fields this version does not know are
        refused by name."""
        return _build(DataConfig, d, "")

    def replaced(self, changes: Mapping[str, Any]) -> DataConfig:
        """This config with ``changes`` (dotted field paths, ``loader.batch_size``), every
        group validated again."""
        d = self.to_dict()
        for path, value in changes.items():
            *groups, name = path.split(".")
            part = d
            for g in groups:
                if not isinstance(part.get(g), dict):
                    known = ", ".join(k for k, v in d.items() if isinstance(v, dict))
                    raise ConfigError(
                        f"{SECTION} has no group {g!r} (in {path!r})",
                        f"use one of its groups: {known}",
                    )
                part = part[g]
            part[name] = value
        return DataConfig.from_dict(d)


def _build(cls, values: Mapping[str, Any], prefix: str):
    """``cls`` from a (nested) mapping: lists become tuples, unknown keys are refused."""
    known = {f.name: f for f in fields(cls)}
    unknown = [f"{prefix}{k}" for k in values if k not in known]
    if unknown:
        raise ConfigError(
            f"unknown {SECTION} fields {unknown}",
            f"use the fields of {SECTION} (python -m lit_modules.fit --print_config shows them)",
        )
    kwargs = {}
    for name, value in values.items():
        default = known[name].default_factory
        if callable(default) and is_dataclass(group := default()):
            if isinstance(value, Mapping):
                value = _build(type(group), value, f"{prefix}{name}.")
            elif not isinstance(value, type(group)):
                raise ConfigError(
                    f"{SECTION}.{prefix}{name} is {value!r}, not a group of fields",
                    f"give its fields, e.g. {prefix}{name}: {{...}} (see --print_config)",
                )
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)


# Where each argument of the flat ``data`` section of older run configs now lives.
FLAT_FIELDS = {
    "labels_dir": "labels.dir",
    "build_labels": "labels.build",
    "label_workers": "labels.workers",
    "split_mode": "splits.mode",
    "split_ratio": "splits.ratio",
    "split_seed": "splits.seed",
    "val_holdout": "splits.val_holdout",
    "test_holdout": "splits.test_holdout",
    "batch_size": "loader.batch_size",
    "eval_batch_size": "loader.eval_batch_size",
    "num_workers": "loader.num_workers",
    "pin_memory": "loader.pin_memory",
    "teacher": "teacher.mode",
    "teacher_file": "teacher.file",
    "cache": "cache.enabled",
    "cache_dir": "cache.dir",
    "frozen_features": "cache.frozen_features",
}


def run_data_config(run_config: Mapping[str, Any] | None) -> DataConfig:
    """The data config of a resolved run config (``data.config``); run configs written
    before the DataModule took one typed config held flat arguments directly under
    ``data`` (``batch_size``, ``teacher_file``), which are read into their groups."""
    data = dict((run_config or {}).get("data") or {})
    if "config" in data:
        return DataConfig.from_dict(data["config"] or {})
    nested: dict[str, Any] = {}
    for name, value in data.items():
        if name in ("val_holdout", "test_holdout") and value is None:
            value = ()
        *groups, key = FLAT_FIELDS.get(name, name).split(".")
        part = nested
        for g in groups:
            part = part.setdefault(g, {})
        part[key] = value
    return DataConfig.from_dict(nested)
