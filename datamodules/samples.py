"""The sample contract (DESIGN §5) and the input builder shared by training and serving.

A sample is a dict of groups: ``inputs`` (all a deployable model may see), ``targets``,
``sidecar`` (training-only labels), optionally ``teacher``, and ``meta``. The input builder
never sees targets; the service calls the same function with decoded request images.
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TypedDict

import numpy as np
import torch
from PIL import Image
from torch.utils.data import default_collate

from datamodules.constants import EGO_FEATURES, NUM_COMMANDS
from datamodules.errors import DataError
from datamodules.lmdrive.conventions import VIEWS


class Inputs(TypedDict):
    """x_t, all a deployable model may see (one sample; batches add a leading B)."""

    images: torch.Tensor  # [H, V, 3, h, w] uint8
    ego: torch.Tensor  # [3] speed m/s, longitudinal acceleration m/s², yaw rate rad/s
    command: torch.Tensor  # [] int64 RoadOption 1..6
    target_point: torch.Tensor  # [2] metres, ego frame


class Targets(TypedDict):
    waypoints: torch.Tensor  # [T, 2] metres, ego frame
    waypoint_mask: torch.Tensor  # [T] bool


class Sidecar(TypedDict):
    """S_t and the privileged scene state (traffic lights, the route ahead): training-only
    labels, 64 padded actor rows."""

    actors: torch.Tensor  # [A, 10] x, y, sin yaw, cos yaw, length, width, height, vx, vy, distance
    actor_class: torch.Tensor  # [A] 0 vehicle, 1 pedestrian, 2 cyclist
    actor_mask: torch.Tensor  # [A] bool
    image_view: torch.Tensor  # [A] best view, -1 if none
    image_box: torch.Tensor  # [A, 4] normalised x1, y1, x2, y2 in that view
    image_depth: torch.Tensor  # [A] metres along that camera's axis
    relevance: torch.Tensor  # [A] c_i
    relevant: torch.Tensor  # [A] bool
    selected: torch.Tensor  # [K] indices of the sidecar top K, -1 padded
    actor_future: torch.Tensor  # [A, T_a, 6] x, y, sin yaw, cos yaw, vx, vy
    actor_future_mask: torch.Tensor  # [A, T_a] bool
    lights: torch.Tensor  # [L, 8] stop line x, y, sin yaw, cos yaw, red, yellow, green, governs
    light_mask: torch.Tensor  # [L] bool
    route: torch.Tensor  # [R, 2] the route ahead every 5 m from the ego, metres, ego frame
    route_mask: torch.Tensor  # [R] bool, false past the route's end
    route_scalars: torch.Tensor  # [4] junction m, none ahead, governing stop line m, none ahead


INPUT_KEYS = tuple(Inputs.__annotations__)
TARGET_KEYS = tuple(Targets.__annotations__)
SIDECAR_KEYS = tuple(Sidecar.__annotations__)


class InputError(ValueError):
    """An input that cannot be built; ``field`` names it (the service answers 422)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


def to_chw(image) -> torch.Tensor:
    """A view as a ``[3, h, w]`` uint8 tensor, from a PIL image or a CHW/HWC uint8 array."""
    if isinstance(image, Image.Image):
        if image.mode != "RGB":
            image = image.convert("RGB")
        # PIL's buffer is read-only; the view is only ever copied from, never written.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return torch.from_numpy(np.asarray(image)).permute(2, 0, 1)
    x = torch.from_numpy(image) if isinstance(image, np.ndarray) else torch.as_tensor(image)
    if x.dtype != torch.uint8 or x.ndim != 3:
        raise InputError("images", f"expected an RGB image, got a {tuple(x.shape)} {x.dtype} array")
    if x.shape[0] != 3 and x.shape[-1] == 3:
        x = x.permute(2, 0, 1)
    if x.shape[0] != 3:
        raise InputError("images", f"expected 3 colour channels, got shape {tuple(x.shape)}")
    return x


def resize_view(view: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinear (antialiased) resize of a ``[3, h, w]`` uint8 view to ``size = (w, h)``."""
    w, h = size
    if view.shape[1:] == (h, w):
        return view
    out = torch.nn.functional.interpolate(
        view[None].float(), size=(h, w), mode="bilinear", antialias=True, align_corners=False
    )
    return out[0].round_().clamp_(0, 255).to(torch.uint8)


def decode_image(
    source: bytes | Path | str,
    field: str = "image",
    max_pixels: int | None = None,
    formats: tuple[str, ...] | None = None,
) -> Image.Image:
    """Decode an image file or bytes, naming the field or path when it cannot be.
    ``formats`` (PIL names) and ``max_pixels`` are checked from the header, before any
    pixel is decoded: a small file may claim a huge image."""
    try:
        if isinstance(source, bytes | bytearray):
            im = Image.open(io.BytesIO(source), formats=formats)
        else:
            im = Image.open(source, formats=formats)
        w, h = im.size
        if max_pixels is not None and w * h > max_pixels:
            raise InputError(
                field,
                f"{w}x{h} = {w * h:,} pixels is over the {max_pixels:,}-pixel limit: send a "
                "smaller image (the model resizes it to its input anyway) or raise --max-pixels",
            )
        im.load()
        return im if im.mode == "RGB" else im.convert("RGB")
    except InputError:
        raise
    except FileNotFoundError:
        raise DataError(
            "image file is missing",
            "restore it or rebuild the labels so the frame is skipped",
            source,
        ) from None
    except Image.UnidentifiedImageError:
        if isinstance(source, bytes | bytearray):
            names = " or ".join(formats) if formats else "an image format PIL reads"
            raise InputError(field, f"not a {names} image") from None
        raise DataError(
            "not an image PIL can read",
            "restore it or rebuild the labels so the frame is skipped",
            source,
        ) from None
    except (OSError, ValueError, Image.DecompressionBombError) as exc:
        if isinstance(source, bytes | bytearray):
            raise InputError(field, f"cannot decode the image ({exc})") from None
        raise DataError(
            f"corrupt image ({exc})",
            "restore it or rebuild the labels so the frame is skipped",
            source,
        ) from None


def _finite_vector(value, length: int, field: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(field, f"expected {length} numbers") from None
    if arr.shape != (length,):
        raise InputError(field, f"expected {length} numbers, got {arr.size}")
    if not np.isfinite(arr).all():
        raise InputError(field, "numbers must be finite")
    return arr


def fill_views(images: Sequence[Sequence], out: torch.Tensor, image_size: tuple[int, int]) -> None:
    """Write decoded images ``[history][view]`` of any size into ``out [H, V, 3, h, w]``."""
    history, n_views = out.shape[:2]
    if len(images) != history:
        raise InputError("images", f"expected {history} history frames, got {len(images)}")
    for h, frame in enumerate(images):
        if len(frame) != n_views:
            raise InputError(
                "images", f"history frame {h}: expected {n_views} views, got {len(frame)}"
            )
        for v, im in enumerate(frame):
            out[h, v] = resize_view(to_chw(im), image_size)


def build_inputs(
    images: Sequence[Sequence] | torch.Tensor,
    ego: Sequence[float],
    command: int,
    target_point: Sequence[float],
    image_size: tuple[int, int],
    history: int,
    views: Sequence[str] = VIEWS,
) -> dict[str, torch.Tensor]:
    """The ``inputs`` group, validated, from decoded images ``[history][view]`` of any size
    (PIL images or uint8 arrays, resized by :func:`resize_view`) or an already filled
    ``[history, views, 3, h, w]`` uint8 tensor.

    ``ego`` is (speed m/s, longitudinal acceleration m/s², yaw rate rad/s), ``command`` a
    RoadOption 1..6 (VOID/-1 is not accepted here: callers normalise), ``target_point`` the
    route target in the ego frame (metres).
    """
    width, height = image_size
    shape = (history, len(views), 3, height, width)
    if isinstance(images, torch.Tensor):
        if tuple(images.shape) != shape or images.dtype != torch.uint8:
            raise InputError(
                "images",
                f"expected a {shape} uint8 tensor, got {tuple(images.shape)} {images.dtype}",
            )
        out = images
    else:
        out = torch.empty(shape, dtype=torch.uint8)
        fill_views(images, out, image_size)
    ego_arr = _finite_vector(ego, EGO_FEATURES, "ego")
    tp = _finite_vector(target_point, 2, "target_point")
    try:
        cmd = int(command)
        integral = float(command) == cmd
    except (TypeError, ValueError, OverflowError):
        raise InputError(
            "command", f"expected an integer RoadOption 1..{NUM_COMMANDS}, got {command!r}"
        ) from None
    if not integral or not 1 <= cmd <= NUM_COMMANDS:
        raise InputError("command", f"expected a RoadOption 1..{NUM_COMMANDS}, got {command!r}")
    return {
        "images": out,
        "ego": torch.tensor(ego_arr, dtype=torch.float32),
        "command": torch.tensor(cmd, dtype=torch.int64),
        "target_point": torch.tensor(tp, dtype=torch.float32),
    }


def collate(samples: list[dict] | dict) -> dict:
    """Stack samples group by group (straight into shared memory inside loader workers);
    ``meta`` values become lists. A batch the dataset already assembled passes through."""
    if isinstance(samples, dict):
        return samples
    out: dict = {}
    for group in samples[0]:
        if group == "meta":
            out[group] = {k: [s[group][k] for s in samples] for k in samples[0][group]}
        else:
            out[group] = default_collate([s[group] for s in samples])
    return out
