"""Dense per-pixel targets of the static scene (``generate --dense-targets``): metric depth
and the road layout, for pretraining the image encoder without naming any road user.

Both are written per frame with the four views stacked like ``rgb_full`` (front, left,
right, rear from top to bottom): ``depth_full/%04d.png`` (uint16, centimetres along the
camera axis, 0 where no geometry: sky, or beyond the far plane) and
``layout_full/%04d.png`` (uint8 class ids below, ``LAYOUT_IGNORE`` wherever a road user
or its shadow is drawn). ``dense_targets.json`` in the route folder holds these
conventions; the other records of a route are the same with and without the targets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from datamodules.errors import DataError

DENSE_VERSION = 1
DENSE_FILE = "dense_targets.json"
DEPTH_DIR = "depth_full"
LAYOUT_DIR = "layout_full"
DEPTH_UNITS_PER_M = 100  # centimetres
DEPTH_MAX_M = (2**16 - 1) / DEPTH_UNITS_PER_M
DEPTH_NONE = 0

# Road-layout classes of the static scene; signal heads are scene state, not road users.
LAYOUT_OTHER = 0  # ground, buildings, trees, poles, sky
LAYOUT_ROAD = 1  # drivable lanes and junction surfaces
LAYOUT_MARKING = 2  # lane markings and stop lines
LAYOUT_SIDEWALK = 3  # sidewalks, walking areas and curbs
LAYOUT_ZEBRA = 4  # zebra-crossing stripes
LAYOUT_LIGHT = 5  # traffic-light heads
LAYOUT_IGNORE = 255  # a road user (vehicle, pedestrian, cyclist) or its shadow
LAYOUT_NAMES: dict[int, str] = {
    LAYOUT_OTHER: "other",
    LAYOUT_ROAD: "road",
    LAYOUT_MARKING: "marking",
    LAYOUT_SIDEWALK: "sidewalk",
    LAYOUT_ZEBRA: "zebra",
    LAYOUT_LIGHT: "traffic_light",
}
NUM_LAYOUT_CLASSES = len(LAYOUT_NAMES)

_REGENERATE = (
    "regenerate the route with python -m datamodules.sim generate --dense-targets "
    "(the same command with the flag rewrites routes that lack them)"
)


def conventions() -> dict:
    """``dense_targets.json``: what the two folders hold, for readers of the route."""
    return {
        "version": DENSE_VERSION,
        DEPTH_DIR: {
            "format": "uint16 PNG, views stacked front/left/right/rear",
            "units_per_m": DEPTH_UNITS_PER_M,
            "along": "camera axis (z-depth)",
            "none": DEPTH_NONE,
        },
        LAYOUT_DIR: {
            "format": "uint8 PNG, views stacked front/left/right/rear",
            "classes": {str(k): v for k, v in LAYOUT_NAMES.items()},
            "ignore": LAYOUT_IGNORE,
            "ignore_means": "a road user or its shadow is drawn there",
        },
    }


def depth_units(depth_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Metric depth to the stored uint16 (centimetres, ``DEPTH_NONE`` where not valid)."""
    cm = np.rint(np.clip(depth_m, 0.0, DEPTH_MAX_M) * DEPTH_UNITS_PER_M)
    return np.where(valid, cm, DEPTH_NONE).astype(np.uint16)


def has_dense_targets(route: Path) -> bool:
    return (Path(route) / DENSE_FILE).exists()


def _read_png(path: Path, mode: tuple[str, ...], size: tuple[int, int], what: str) -> np.ndarray:
    try:
        with Image.open(path) as im:
            im.load()
            if im.mode not in mode or im.size != size:
                raise DataError(
                    f"{what} is a {im.size[0]}x{im.size[1]} {im.mode} image, expected "
                    f"{size[0]}x{size[1]} {mode[0]}",
                    _REGENERATE,
                    path,
                )
            return np.array(im)
    except FileNotFoundError:
        raise DataError(f"{what} file is missing", _REGENERATE, path) from None
    except (OSError, ValueError, SyntaxError) as exc:
        raise DataError(f"corrupt {what} ({exc})", _REGENERATE, path) from None


def read_depth(route: Path, frame: int, size: tuple[int, int]) -> np.ndarray:
    """A frame's stacked depth ``[4h, w]`` uint16 (``size`` = one view's (w, h))."""
    w, h = size
    path = Path(route) / DEPTH_DIR / f"{frame:04d}.png"
    out = _read_png(path, ("I;16", "I"), (w, 4 * h), "depth target")
    return out.astype(np.uint16, copy=False)


def read_layout(route: Path, frame: int, size: tuple[int, int]) -> np.ndarray:
    """A frame's stacked layout ``[4h, w]`` uint8 (``size`` = one view's (w, h))."""
    w, h = size
    path = Path(route) / LAYOUT_DIR / f"{frame:04d}.png"
    out = _read_png(path, ("L",), (w, 4 * h), "layout target")
    bad = (out >= NUM_LAYOUT_CLASSES) & (out != LAYOUT_IGNORE)
    if bad.any():
        raise DataError(
            f"layout target holds class ids {sorted(set(out[bad].tolist()))[:5]} outside "
            f"0..{NUM_LAYOUT_CLASSES - 1} and {LAYOUT_IGNORE}",
            _REGENERATE,
            path,
        )
    return out
