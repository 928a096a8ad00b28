"""Image-grounded labels G_t: the view each actor is best seen in, its normalised 2-D box and
its depth along that camera's axis.

By projection: an actor is in a view when at least one of its 8 box corners has depth
> 0.1 m and its clipped 2-D box has positive area; the largest clipped box wins. Where the
route carries instance masks, true visibility replaces the projection: the view with the
most pixels of the actor wins, the box is the mask's, an occluded actor is in no view.
"""

from __future__ import annotations

import numpy as np

from datamodules.constants import MIN_VIEW_DEPTH_M
from datamodules.lmdrive.conventions import (
    CAMERA_RIG,
    VIEWS,
    box_corners,
    ego_to_camera,
    project_to_image,
)


def project_boxes(
    xy: np.ndarray, yaw: np.ndarray, size: np.ndarray, z_bottom: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``view [m]`` (-1 if none), ``box [m, 4]`` normalised x1, y1, x2, y2, ``depth [m]``."""
    m = len(xy)
    view = np.full(m, -1, dtype=np.int64)
    box = np.zeros((m, 4), dtype=np.float64)
    depth = np.zeros(m, dtype=np.float64)
    for i in range(m):
        corners = box_corners(
            xy[i, 0], xy[i, 1], yaw[i], size[i, 0], size[i, 1], z_bottom[i], size[i, 2]
        )
        best = 0.0
        for v, cam in enumerate(CAMERA_RIG):
            uv, dep = project_to_image(corners, cam, width, height)
            front = dep > MIN_VIEW_DEPTH_M
            if not front.any():
                continue
            u, w_ = uv[front, 0], uv[front, 1]
            x1, x2 = np.clip([u.min(), u.max()], 0, width)
            y1, y2 = np.clip([w_.min(), w_.max()], 0, height)
            area = (x2 - x1) * (y2 - y1)
            if area > best:
                best = area
                view[i] = v
                box[i] = (x1 / width, y1 / height, x2 / width, y2 / height)
                depth[i] = centre_depth(xy[i], z_bottom[i], size[i, 2], v)
    return view, box, depth


def centre_depth(xy: np.ndarray, z_bottom: float, h: float, view: int) -> float:
    centre = np.array([[xy[0], xy[1], z_bottom + h / 2.0]])
    return float(ego_to_camera(centre, CAMERA_RIG[view])[0, 0])


def mask_boxes(
    ids: list[str], masks: np.ndarray, xy: np.ndarray, z_bottom: np.ndarray, size: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True visibility from ``masks [4H, W]`` (per-pixel actor ids, views stacked)."""
    m = len(ids)
    h, w = masks.shape[0] // len(VIEWS), masks.shape[1]
    view = np.full(m, -1, dtype=np.int64)
    box = np.zeros((m, 4), dtype=np.float64)
    depth = np.zeros(m, dtype=np.float64)
    wanted = {int(a): i for i, a in enumerate(ids) if a.isdigit()}
    if not wanted:
        return view, box, depth
    best = np.zeros(m, dtype=np.int64)
    for v in range(len(VIEWS)):
        sub = masks[v * h : (v + 1) * h]
        present = np.unique(sub)
        for value in present:
            i = wanted.get(int(value))
            if i is None or value == 0:
                continue
            rows, cols = np.nonzero(sub == value)
            if len(rows) > best[i]:
                best[i] = len(rows)
                view[i] = v
                box[i] = (
                    cols.min() / w,
                    rows.min() / h,
                    (cols.max() + 1) / w,
                    (rows.max() + 1) / h,
                )
                depth[i] = centre_depth(xy[i], z_bottom[i], size[i, 2], v)
    return view, box, depth
