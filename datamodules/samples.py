"""The sample contract (DESIGN §5) and the input builder shared by training and serving.

A sample is a dict of groups: ``inputs`` (all a deployable model may see), ``targets``,
``sidecar`` (training-only labels), optionally ``teacher``, and ``meta``. The input builder
never sees targets; the service calls the same function with decoded request images.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from datamodules.constants import EGO_FEATURES, NUM_COMMANDS
from datamodules.errors import DataError
from datamodules.lmdrive.conventions import VIEWS

INPUT_KEYS = ("images", "ego", "command", "target_point")
TARGET_KEYS = ("waypoints", "waypoint_mask")
SIDECAR_KEYS = (
    "actors",
    "actor_class",
    "actor_mask",
    "image_view",
    "image_box",
    "image_depth",
    "relevance",
    "relevant",
    "selected",
    "actor_future",
    "actor_future_mask",
)
TEACHER_KEYS = ("teacher_waypoints",)
META_KEYS = ("sample_id", "route_id", "town", "weather", "frame")
EGO_NAMES = ("speed", "accel", "yaw_rate")


class InputError(ValueError):
    """An input that cannot be built; ``field`` names it (the service answers 422)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


def resize_view(image: Image.Image, size: tuple[int, int]) -> np.ndarray:
    """One view as ``[3, h, w]`` uint8 at the model's ``size = (w, h)``."""
    if image.mode != "RGB":
        image = image.convert("RGB")
    if image.size != size:
        image = image.resize(size, Image.BILINEAR)
    return np.asarray(image, dtype=np.uint8).transpose(2, 0, 1)


def decode_image(source: bytes | Path | str, field: str = "image") -> Image.Image:
    """Decode an image file or bytes, naming the field or path when it cannot be."""
    try:
        if isinstance(source, bytes | bytearray):
            im = Image.open(io.BytesIO(source))
        else:
            im = Image.open(source)
        im.load()
        return im
    except FileNotFoundError:
        raise DataError(
            "image file is missing",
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


def build_inputs(
    images: Sequence[Sequence[Image.Image]],
    ego: Sequence[float],
    command: int,
    target_point: Sequence[float],
    image_size: tuple[int, int],
    history: int,
    views: Sequence[str] = VIEWS,
) -> dict[str, torch.Tensor]:
    """The ``inputs`` group from decoded images ``[history][view]`` of any size.

    ``ego`` is (speed m/s, longitudinal acceleration m/s², yaw rate rad/s), ``command`` a
    RoadOption 1..6 (VOID/-1 is not accepted here: callers normalise), ``target_point`` the
    route target in the ego frame (metres).
    """
    if len(images) != history:
        raise InputError("images", f"expected {history} history frames, got {len(images)}")
    stack = []
    for h, frame in enumerate(images):
        if len(frame) != len(views):
            raise InputError(
                "images",
                f"history frame {h}: expected {len(views)} views ({', '.join(views)}), got {len(frame)}",
            )
        stack.append(np.stack([resize_view(im, image_size) for im in frame]))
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
        "images": torch.from_numpy(np.stack(stack)),
        "ego": torch.tensor(ego_arr, dtype=torch.float32),
        "command": torch.tensor(cmd, dtype=torch.int64),
        "target_point": torch.tensor(tp, dtype=torch.float32),
    }


def collate(samples: list[dict]) -> dict:
    """Stack a list of samples group by group; ``meta`` values become lists."""
    out: dict = {}
    for group in samples[0]:
        if group == "meta":
            out[group] = {k: [s[group][k] for s in samples] for k in samples[0][group]}
        else:
            out[group] = {k: torch.stack([s[group][k] for s in samples]) for k in samples[0][group]}
    return out
