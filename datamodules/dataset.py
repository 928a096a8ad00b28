"""The map-style dataset over labelled routes: one sample per (route, frame)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset, get_worker_info

from datamodules.constants import (
    ACTOR_FEATURES,
    FUTURE_FEATURES,
    HISTORY_STRIDE,
    MAX_ACTORS,
    T_A,
    K,
)
from datamodules.frame_cache.store import RouteFrames
from datamodules.images import decode_jpeg_into, load_frame_views, read_jpeg
from datamodules.lmdrive.conventions import VIEWS
from datamodules.lmdrive.reader import Route
from datamodules.samples import (
    SIDECAR_KEYS,
    build_inputs,
    collate,
    fill_views,
    resize_view,
    to_chw,
)
from datamodules.sidecar.generator import RouteLabelArrays


@dataclass(frozen=True)
class SampleRef:
    route: int
    frame: int


def history_frames(t: int, history: int, stride: int = HISTORY_STRIDE) -> list[int]:
    """Frames of the input history, oldest first (t - stride*(H-1), ..., t)."""
    return [t - stride * (history - 1 - h) for h in range(history)]


def sample_refs(
    labels: list[RouteLabelArrays],
    images_ok: list[np.ndarray] | None,
    history: int,
    interval: int,
    training: bool,
) -> tuple[list[SampleRef], int]:
    """Every ``interval``-th frame of each route that makes a sample, and how many were left
    out for a bad image. Training keeps samples with at least one valid waypoint,
    evaluation those whose final waypoint is valid; every frame of the history must have
    good images (by the labels' JPEG check and, with the cache, by decoding)."""
    refs: list[SampleRef] = []
    bad = 0
    first = HISTORY_STRIDE * (history - 1)
    for ri, lab in enumerate(labels):
        ok = np.asarray(lab["frame_ok"])
        if images_ok is not None:
            ok = ok & images_ok[ri]
        wmask = np.asarray(lab["waypoint_mask"])
        for t in range(first, len(ok), interval):
            if not (wmask[t].any() if training else wmask[t, -1]):
                continue
            if not all(ok[f] for f in history_frames(t, history)):
                bad += 1
                continue
            refs.append(SampleRef(ri, t))
    return refs, bad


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
        frames: list[RouteFrames] | None = None,
        images: bool = True,
        features: list[RouteFrames] | None = None,
    ):
        self.routes = routes
        self.labels = labels
        self.refs = refs
        self.image_size = tuple(image_size)
        self.history = history
        self.views = tuple(views)
        self.teacher = teacher
        self.with_sidecar = with_sidecar
        self.frames = frames
        self.images = images
        # The encoder's cached frozen-stage output per route (frozen-feature cache): batches
        # then carry it in a ``frozen`` group, and black images.
        self.features = features

    def __len__(self) -> int:
        return len(self.refs)

    def sample_id(self, i: int) -> str:
        ref = self.refs[i]
        return f"{self.routes[ref.route].info.name}/{ref.frame:04d}"

    def __getitem__(self, i: int) -> dict:
        return self._sample(i, None)

    def __getitems__(self, indices: list[int]) -> dict:
        """A whole batch at once, views decoded straight into one batch tensor.

        The tensor has the contract's shape ``[B, H, V, 3, h, w]`` but channels-last memory
        (each pixel's RGB adjacent, as decoders write them, and as ``channels_last``
        convolutions read them), allocated in shared memory inside loader workers: no
        per-sample copies, no channel transposition, no collate copy of the images. Without
        ``images`` (models that never look at the cameras) it is one zero broadcast to that
        shape: nothing is read or decoded.
        """
        w, h = self.image_size
        shape = (len(indices), self.history, len(self.views), h, w, 3)
        pixels = _batch_buffer(shape) if self.images else _blank(shape)
        images = pixels.permute(0, 1, 2, 5, 3, 4)
        for j, i in enumerate(indices):
            if self.images:
                self._decode_into(i, pixels[j], images[j])
        samples = [self._sample(i, images[j], sidecar=False) for j, i in enumerate(indices)]
        for s in samples:
            del s["inputs"]["images"]  # already in the batch tensor
        batch = collate(samples)
        batch["inputs"] = {"images": images, **batch["inputs"]}
        if self.features is not None:
            batch["frozen"] = {"features": self._features(indices)}
        if self.with_sidecar:
            items = [(self.labels[self.refs[i].route], self.refs[i].frame) for i in indices]
            batch = {**batch, "sidecar": sidecar_batch(items)}
            batch = {
                k: batch[k]
                for k in ("inputs", "frozen", "targets", "sidecar", "teacher", "meta")
                if k in batch
            }
        return batch

    def _features(self, indices: list[int]) -> torch.Tensor:
        """The frozen-stage output of every sample's history, ``[B, H, V, C, h', w']``."""
        rows = []
        for i in indices:
            ref = self.refs[i]
            rows.append(self.features[ref.route].frames[history_frames(ref.frame, self.history)])
        return torch.from_numpy(np.stack(rows))

    def _decode_into(self, i: int, pixels: torch.Tensor, images: torch.Tensor) -> None:
        """Fill a sample's slot: copied from the frame cache when there is one; else decoded
        straight into the buffer when the JPEG already has the model's size, or decoded
        (DCT-scaled) and resized into it."""
        ref = self.refs[i]
        route = self.routes[ref.route]
        w, h = self.image_size
        if self.frames is not None:
            cached = self.frames[ref.route].frames
            for k, f in enumerate(history_frames(ref.frame, self.history)):
                np.copyto(pixels[k].numpy(), cached[f])
            return
        for k, f in enumerate(history_frames(ref.frame, self.history)):
            if route.views_mode == "views":
                for v, view in enumerate(self.views):
                    path = route.image_file(view, f)
                    if not decode_jpeg_into(path, pixels[k, v].numpy(), (w, h)):
                        images[k, v] = resize_view(to_chw(read_jpeg(path, (w, h))), (w, h))
            else:
                fill_views(
                    [load_frame_views(route, f, self.views, (w, h))], images[k : k + 1], (w, h)
                )

    def _sample(self, i: int, images: torch.Tensor | None, sidecar: bool = True) -> dict:
        ref = self.refs[i]
        route, lab, t = self.routes[ref.route], self.labels[ref.route], ref.frame
        if images is None and not self.images:
            images = _blank((self.history, len(self.views), *self.image_size[::-1], 3))
            images = images.permute(0, 1, 4, 2, 3)
        elif images is None and self.frames is not None:
            cached = self.frames[ref.route].frames[history_frames(t, self.history)]
            images = torch.from_numpy(np.ascontiguousarray(cached)).permute(0, 1, 4, 2, 3)
        elif images is None:
            images = [
                load_frame_views(route, f, self.views, self.image_size)
                for f in history_frames(t, self.history)
            ]
        inputs = build_inputs(
            images,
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
        if self.with_sidecar and sidecar:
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


def _blank(shape: tuple[int, ...]) -> torch.Tensor:
    """Black images of ``shape`` backed by a single byte (stride 0 everywhere)."""
    return torch.zeros((), dtype=torch.uint8).expand(shape)


def _batch_buffer(shape: tuple[int, ...]) -> torch.Tensor:
    """An uninitialised uint8 tensor, allocated in shared memory inside loader workers (as
    ``default_collate`` does) so that sending it to the main process copies nothing."""
    numel = int(np.prod(shape))
    if get_worker_info() is None:
        return torch.empty(shape, dtype=torch.uint8)
    storage = torch.empty(0, dtype=torch.uint8)._typed_storage()._new_shared(numel)
    return torch.empty(0, dtype=torch.uint8).new(storage).view(shape)


# Fixed-size per frame, no padding.
FRAME_SIDECAR_KEYS = ("lights", "light_mask", "route", "route_mask", "route_scalars")
_PADDED = (
    # key, fill, dtype, trailing shape
    ("actors", 0.0, np.float32, (ACTOR_FEATURES,)),
    ("actor_class", 0, np.int64, ()),
    ("image_view", -1, np.int64, ()),
    ("image_box", 0.0, np.float32, (4,)),
    ("image_depth", 0.0, np.float32, ()),
    ("relevance", 0.0, np.float32, ()),
    ("relevant", False, bool, ()),
    ("actor_future", 0.0, np.float32, (T_A, FUTURE_FEATURES)),
    ("actor_future_mask", False, bool, (T_A,)),
)


def sidecar_batch(items: list[tuple[RouteLabelArrays, int]]) -> dict[str, torch.Tensor]:
    """The S_t group of several frames, each padded to ``MAX_ACTORS`` rows (nearest first),
    in :data:`SIDECAR_KEYS` order."""
    b = len(items)
    out = {
        key: np.full((b, MAX_ACTORS, *tail), fill, dtype=dtype)
        for key, fill, dtype, tail in _PADDED
    }
    out["actor_mask"] = np.zeros((b, MAX_ACTORS), dtype=bool)
    out["selected"] = np.full((b, K), -1, dtype=np.int64)
    for j, (lab, t) in enumerate(items):
        rows = lab.actor_rows(t)
        m = rows.stop - rows.start
        for key, *_ in _PADDED:
            out[key][j, :m] = lab[key][rows]
        out["actor_mask"][j, :m] = True
        rank = np.asarray(lab["selected_rank"][rows])
        chosen = np.nonzero(rank >= 0)[0]
        out["selected"][j, rank[chosen]] = chosen
    for key in FRAME_SIDECAR_KEYS:
        out[key] = np.stack([lab[key][t] for lab, t in items])
    return {key: torch.from_numpy(out[key]) for key in SIDECAR_KEYS}


def sidecar_tensors(lab: RouteLabelArrays, t: int) -> dict[str, torch.Tensor]:
    """The S_t group of one frame."""
    return {k: v[0] for k, v in sidecar_batch([(lab, t)]).items()}
