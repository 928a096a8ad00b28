"""The map-style dataset over labelled routes: one sample per (route, frame)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from PIL import Image
from torch.utils.data import Dataset

from datamodules.constants import (
    ACTOR_FEATURES,
    FUTURE_FEATURES,
    HISTORY_STRIDE,
    MAX_ACTORS,
    T_A,
    K,
)
from datamodules.lmdrive.conventions import VIEWS
from datamodules.lmdrive.reader import Route
from datamodules.samples import build_inputs, decode_image
from datamodules.sidecar.generator import RouteLabelArrays


@dataclass(frozen=True)
class SampleRef:
    route: int
    frame: int


def history_frames(t: int, history: int, stride: int = HISTORY_STRIDE) -> list[int]:
    """Frames of the input history, oldest first (t - stride*(H-1), ..., t)."""
    return [t - stride * (history - 1 - h) for h in range(history)]


def open_jpeg(path, size: tuple[int, int]) -> Image.Image:
    """Decode a JPEG, letting draft mode go straight to the smallest DCT scale at or above
    ``size``; a missing or corrupt file is a :class:`DataError` naming it."""
    try:
        im = Image.open(path)
        im.draft("RGB", size)
        im.load()
        return im
    except (OSError, ValueError):
        return decode_image(path)  # re-raises as the named DataError


def load_frame_views(
    route: Route, frame: int, views: tuple[str, ...], size: tuple[int, int]
) -> list[Image.Image]:
    """The requested views of one frame, from the four view folders or ``rgb_full``."""
    if route.views_mode == "views":
        return [open_jpeg(route.image_file(v, frame), size) for v in views]
    full = open_jpeg(route.image_file("front", frame), (size[0], size[1] * len(VIEWS)))
    w, h = full.size[0], full.size[1] // len(VIEWS)
    return [full.crop((0, VIEWS.index(v) * h, w, (VIEWS.index(v) + 1) * h)) for v in views]


class SidecarDataset(Dataset):
    """Samples of one split: the inputs group built by :func:`build_inputs`, targets,
    the sidecar labels padded to ``MAX_ACTORS`` rows, optional teacher targets, meta."""

    def __init__(
        self,
        routes: list[Route],
        labels: list[RouteLabelArrays],
        refs: list[SampleRef],
        image_size: tuple[int, int],
        history: int,
        views: tuple[str, ...] = VIEWS,
        teacher: dict[str, np.ndarray] | None = None,
        with_sidecar: bool = True,
    ):
        self.routes = routes
        self.labels = labels
        self.refs = refs
        self.image_size = tuple(image_size)
        self.history = history
        self.views = tuple(views)
        self.teacher = teacher
        self.with_sidecar = with_sidecar

    def __len__(self) -> int:
        return len(self.refs)

    def sample_id(self, i: int) -> str:
        ref = self.refs[i]
        return f"{self.routes[ref.route].info.name}/{ref.frame:04d}"

    def __getitem__(self, i: int) -> dict:
        ref = self.refs[i]
        route, lab, t = self.routes[ref.route], self.labels[ref.route], ref.frame
        frames = [
            load_frame_views(route, f, self.views, self.image_size)
            for f in history_frames(t, self.history)
        ]
        inputs = build_inputs(
            frames,
            lab["ego"][t],
            int(lab["command"][t]),
            lab["target_point"][t],
            self.image_size,
            self.history,
            self.views,
        )
        sample = {
            "inputs": inputs,
            "targets": {
                "waypoints": torch.from_numpy(np.array(lab["waypoints"][t], dtype=np.float32)),
                "waypoint_mask": torch.from_numpy(np.array(lab["waypoint_mask"][t], dtype=bool)),
            },
        }
        if self.with_sidecar:
            sample["sidecar"] = sidecar_tensors(lab, t)
        sid = self.sample_id(i)
        if self.teacher is not None:
            sample["teacher"] = {
                "teacher_waypoints": torch.from_numpy(self.teacher[sid].astype(np.float32))
            }
        sample["meta"] = {
            "sample_id": sid,
            "route_id": route.info.name,
            "town": route.info.town,
            "weather": route.info.weather,
            "frame": t,
        }
        return sample


def sidecar_tensors(lab: RouteLabelArrays, t: int) -> dict[str, torch.Tensor]:
    """The S_t group of one frame, padded to ``MAX_ACTORS`` rows (nearest first)."""
    rows = lab.actor_rows(t)
    m = rows.stop - rows.start
    actors = np.zeros((MAX_ACTORS, ACTOR_FEATURES), np.float32)
    actors[:m] = lab["actors"][rows]

    def pad(name: str, fill, dtype, tail=()):
        out = np.full((MAX_ACTORS, *tail), fill, dtype=dtype)
        out[:m] = lab[name][rows]
        return torch.from_numpy(out)

    rank = np.asarray(lab["selected_rank"][rows])
    selected = np.full(K, -1, dtype=np.int64)
    for row, r in enumerate(rank):
        if r >= 0:
            selected[r] = row
    mask = np.zeros(MAX_ACTORS, dtype=bool)
    mask[:m] = True
    return {
        "actors": torch.from_numpy(actors),
        "actor_class": pad("actor_class", 0, np.int64),
        "actor_mask": torch.from_numpy(mask),
        "image_view": pad("image_view", -1, np.int64),
        "image_box": pad("image_box", 0.0, np.float32, (4,)),
        "image_depth": pad("image_depth", 0.0, np.float32),
        "relevance": pad("relevance", 0.0, np.float32),
        "relevant": pad("relevant", False, bool),
        "selected": torch.from_numpy(selected),
        "actor_future": pad("actor_future", 0.0, np.float32, (T_A, FUTURE_FEATURES)),
        "actor_future_mask": pad("actor_future_mask", False, bool, (T_A,)),
    }
