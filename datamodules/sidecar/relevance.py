"""Target-conditioned actor relevance C_t (DESIGN §6), for one sample.

Every component lies in [0, 1]; the score is their weighted sum. ``relevant`` (the binary
sidecar label) is c_ttc > 0 or c_overlap > 0; the selected set is the top K by score, ties
broken by distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datamodules.constants import (
    CORRIDOR_RADIUS_M,
    CYCLIST,
    DIST_SCALE_M,
    MIN_CLOSING_SPEED_MPS,
    PEDESTRIAN,
    RELVEL_SCALE_MPS,
    TTC_THRESHOLD_S,
    W_D,
    W_L,
    W_O,
    W_TTC,
    W_V,
    W_VRU,
    K,
)

COMPONENTS = ("dist", "relvel", "ttc", "lane", "vru", "overlap")
WEIGHTS = np.array([W_D, W_V, W_TTC, W_L, W_VRU, W_O])


@dataclass
class Relevance:
    components: np.ndarray  # [m, 6] in COMPONENTS order
    total: np.ndarray  # [m]
    relevant: np.ndarray  # [m] bool
    ranking: np.ndarray  # [m] actor indices, most relevant first
    selected: np.ndarray  # [K] indices into the actors, -1 padded


def point_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance from each point ``[m, 2]`` to a polyline ``[q, 2]`` (inf if it is empty)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    if len(line) == 0:
        return np.full(len(points), np.inf)
    if len(line) == 1:
        return np.linalg.norm(points - line[0], axis=1)
    a, b = line[:-1], line[1:]
    ab = b - a
    denom = np.maximum((ab**2).sum(axis=1), 1e-12)
    ap = points[:, None, :] - a[None]
    t = np.clip((ap * ab[None]).sum(axis=2) / denom[None], 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=2).min(axis=1)


def relevance(
    xy: np.ndarray,
    vel: np.ndarray,
    cls: np.ndarray,
    ego_speed: float,
    route_ahead: np.ndarray,
    ego_path: np.ndarray,
    future_xy: np.ndarray,
    future_mask: np.ndarray,
    k: int = K,
) -> Relevance:
    """Score actors at ego-frame positions ``xy`` with velocities ``vel``.

    ``route_ahead`` is the map route polyline (ego frame), ``ego_path`` the logged future ego
    path (hindsight), ``future_xy [m, T_a, 2]`` with ``future_mask [m, T_a]`` the actors'
    future positions.
    """
    m = len(xy)
    if m == 0:
        empty = np.zeros(0)
        return Relevance(
            np.zeros((0, 6)), empty, empty.astype(bool), empty.astype(np.int64), np.full(k, -1)
        )
    xy = np.asarray(xy, dtype=np.float64)
    d = np.linalg.norm(xy, axis=1)
    v_rel = np.asarray(vel, dtype=np.float64) - np.array([ego_speed, 0.0])
    s = -(xy * v_rel).sum(axis=1) / np.maximum(d, 1e-3)
    c_dist = np.exp(-d / DIST_SCALE_M)
    c_relvel = np.clip(np.maximum(s, 0.0) / RELVEL_SCALE_MPS, 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = d / s
    c_ttc = np.where(s > MIN_CLOSING_SPEED_MPS, np.clip(1.0 - ttc / TTC_THRESHOLD_S, 0.0, 1.0), 0.0)
    lat = point_to_polyline(xy, route_ahead)
    c_lane = np.clip(1.0 - lat / CORRIDOR_RADIUS_M, 0.0, 1.0)
    c_vru = np.isin(cls, (PEDESTRIAN, CYCLIST)).astype(np.float64)
    dist_now = point_to_polyline(xy, ego_path)
    fut = np.asarray(future_xy, dtype=np.float64).reshape(m, -1, 2)
    fmask = np.asarray(future_mask, dtype=bool).reshape(m, -1)
    if fmask.any():
        fd = np.full(fmask.shape, np.inf)
        fd[fmask] = point_to_polyline(fut[fmask], ego_path)
        m_i = np.minimum(dist_now, fd.min(axis=1))
    else:
        m_i = dist_now
    c_overlap = np.clip(1.0 - m_i / CORRIDOR_RADIUS_M, 0.0, 1.0)
    comps = np.stack([c_dist, c_relvel, c_ttc, c_lane, c_vru, c_overlap], axis=1)
    total = comps @ WEIGHTS
    ranking, selected = rank_actors(total, d, k)
    return Relevance(comps, total, (c_ttc > 0) | (c_overlap > 0), ranking, selected)


def rank_actors(
    total: np.ndarray, distance: np.ndarray, k: int = K
) -> tuple[np.ndarray, np.ndarray]:
    """Order by score descending, ties by distance ascending (then index); the top ``k``
    padded with -1."""
    ranking = np.lexsort((np.arange(len(total)), distance, -np.asarray(total))).astype(np.int64)
    selected = np.full(k, -1, dtype=np.int64)
    top = ranking[:k]
    selected[: len(top)] = top
    return ranking, selected
