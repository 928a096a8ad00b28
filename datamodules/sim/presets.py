"""Dataset presets of the embedded simulator: ``tiny`` for tests, ``quick`` for the main job,
``mini`` for the embedded benchmark, ``pretrain`` for the image encoder's dense pretraining
(its own seed, dense targets on)."""

from __future__ import annotations

from dataclasses import dataclass, replace

from datamodules.sim.errors import SimError
from datamodules.sim.towns import TOWNS, get_town
from datamodules.sim.weather import WEATHERS, get_weather


@dataclass(frozen=True)
class DatasetPreset:
    """How many routes, where, at which resolution, how long each runs."""

    name: str
    routes: int
    towns: tuple[str, ...]
    weathers: tuple[int, ...]
    resolution: tuple[int, int]
    route_length_m: tuple[float, float]
    max_frames: int
    min_frames: int
    warmup_s: float
    masks: bool = True
    attempts: int = 6
    dense_targets: bool = False
    # The seed when --seed is not given: a preset whose routes must differ from the
    # benchmark's (seed 0) has its own.
    default_seed: int = 0

    def __post_init__(self) -> None:
        if self.routes < 1:
            raise SimError(
                f"--routes must be at least 1, got {self.routes}", "pass --routes N with N >= 1"
            )
        w, h = self.resolution
        if w < 32 or h < 24 or w > 4096 or h > 4096:
            raise SimError(
                f"resolution {w}x{h} is out of range",
                "pass --resolution WxH between 32x24 and 4096x4096 (LMDrive records 800x600)",
            )
        for town in self.towns:
            get_town(town)
        for weather in self.weathers:
            get_weather(weather)
        if not self.min_frames <= self.max_frames:
            raise SimError("min_frames exceeds max_frames", "raise the frame limit")

    def with_overrides(self, **kw) -> DatasetPreset:
        return replace(self, **{k: v for k, v in kw.items() if v is not None})


ALL_TOWNS = tuple(t.name for t in TOWNS)
ALL_WEATHERS = tuple(w.weather_id for w in WEATHERS)

PRESETS: dict[str, DatasetPreset] = {
    "tiny": DatasetPreset(
        name="tiny",
        routes=2,
        towns=("grid",),
        weathers=(0, 14),
        resolution=(128, 96),
        route_length_m=(80.0, 200.0),
        max_frames=64,
        min_frames=40,
        warmup_s=20.0,
    ),
    "quick": DatasetPreset(
        name="quick",
        routes=24,
        towns=ALL_TOWNS,
        weathers=ALL_WEATHERS,
        resolution=(256, 192),
        route_length_m=(150.0, 400.0),
        max_frames=220,
        min_frames=80,
        warmup_s=20.0,
    ),
    "mini": DatasetPreset(
        name="mini",
        routes=400,
        towns=ALL_TOWNS,
        weathers=ALL_WEATHERS,
        resolution=(256, 192),
        route_length_m=(200.0, 500.0),
        max_frames=300,
        min_frames=80,
        warmup_s=20.0,
    ),
    # 225 routes = 5 per (town, weather) pair, <= 27,000 frames: about 10 min on 2 workers.
    "pretrain": DatasetPreset(
        name="pretrain",
        routes=225,
        towns=ALL_TOWNS,
        weathers=ALL_WEATHERS,
        resolution=(256, 192),
        route_length_m=(150.0, 500.0),
        max_frames=120,
        min_frames=60,
        warmup_s=20.0,
        dense_targets=True,
        default_seed=1000,
    ),
}


def get_preset(name: str) -> DatasetPreset:
    try:
        return PRESETS[name]
    except KeyError:
        raise SimError(f"unknown preset {name!r}", f"choose one of: {', '.join(PRESETS)}") from None
