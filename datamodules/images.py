"""Reading a route's camera images: libjpeg-turbo decoding, straight into buffers where the
sizes match, and the views of one frame from the four view folders or ``rgb_full``."""

from __future__ import annotations

import numpy as np
import simplejpeg

from datamodules.lmdrive.conventions import VIEWS
from datamodules.lmdrive.reader import Route
from datamodules.samples import decode_image, resize_view, to_chw


def read_jpeg(path, size: tuple[int, int] | None = None) -> np.ndarray:
    """Decode a JPEG to ``[h, w, 3]`` uint8 with libjpeg-turbo (simplejpeg), letting it scale
    the DCT down to the smallest size at or above ``size = (w, h)``. A missing or corrupt
    file is a :class:`DataError` naming it."""
    try:
        with open(path, "rb") as f:
            data = f.read()
        if size is None:
            return simplejpeg.decode_jpeg(data, colorspace="RGB")
        return simplejpeg.decode_jpeg(data, colorspace="RGB", min_width=size[0], min_height=size[1])
    except (OSError, ValueError):
        decode_image(path)  # raises the DataError that names the problem
        raise


def decode_jpeg_into(path, dst: np.ndarray, size: tuple[int, int]) -> bool:
    """Decode straight into ``dst [h, w, 3]`` if the JPEG is exactly ``size``; False if not."""
    try:
        with open(path, "rb") as f:
            data = f.read()
        h, w, _, _ = simplejpeg.decode_jpeg_header(data)
        if (w, h) != tuple(size):
            return False
        simplejpeg.decode_jpeg(data, colorspace="RGB", buffer=dst)
        return True
    except (OSError, ValueError):
        decode_image(path)  # raises the DataError that names the problem
        raise


def load_frame_views(
    route: Route, frame: int, views: tuple[str, ...], size: tuple[int, int]
) -> list[np.ndarray]:
    """The requested views of one frame, from the four view folders or ``rgb_full``."""
    if route.views_mode == "views":
        return [read_jpeg(route.image_file(v, frame), size) for v in views]
    full = read_jpeg(route.image_file("front", frame), (size[0], size[1] * len(VIEWS)))
    h = full.shape[0] // len(VIEWS)
    return [full[VIEWS.index(v) * h : (VIEWS.index(v) + 1) * h] for v in views]


def frame_views_at(
    route: Route, frame: int, views: tuple[str, ...], size: tuple[int, int]
) -> np.ndarray:
    """One frame's views ``[V, h, w, 3]`` uint8 at exactly ``size = (w, h)``: the pixels the
    training loader builds (DCT-scaled decode, then :func:`resize_view`)."""
    return np.stack(
        [
            resize_view(to_chw(v), size).permute(1, 2, 0).numpy()
            for v in load_frame_views(route, frame, views, size)
        ]
    )
