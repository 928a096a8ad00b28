"""The dense pretraining set of the image encoder, and the rule that keeps it apart from the
data the encoder is later trained and evaluated on.

One sample is one view of one frame: the view at the model's input size, decoded and
resized exactly as the training loader does (``datamodules.images.frame_views_at``), with
its static-scene depth and road layout (``datamodules/sim/dense.py``) sampled to the same
size. Frames are taken sparsely; everything is decoded once into memory, so a batch is a
few array copies. Routes are split into training and validation by a seeded shuffle.

Pretraining routes are identified by their fingerprint (town and ego edge sequence,
``datamodules/sim/overlap.py``): pretraining refuses data that shares a route with an
excluded dataset, and :func:`check_disjoint` lets a fit refuse training data that shares
one with the weights' pretraining data.
"""

from __future__ import annotations

import json
import random
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datamodules.errors import DataError
from datamodules.files import file_sha256
from datamodules.images import frame_views_at
from datamodules.lmdrive.conventions import VIEWS
from datamodules.lmdrive.reader import Route, RouteInfo, list_routes
from datamodules.sim.dense import (
    DENSE_FILE,
    DENSE_VERSION,
    LAYOUT_IGNORE,
    has_dense_targets,
    read_depth,
    read_layout,
)
from datamodules.sim.overlap import META_FILE, read_fingerprint

FRAME_STRIDE = 5
VAL_FRACTION = 0.1
PROVENANCE_SUFFIX = ".json"
_GENERATE = (
    "generate it with python -m datamodules.sim generate --out ROOT --preset pretrain "
    "--exclude data/mini (the pretrain preset writes the dense targets)"
)


@dataclass(frozen=True)
class PretrainRoute:
    """A simulator route with dense targets."""

    info: RouteInfo
    fingerprint: str
    resolution: tuple[int, int]  # per-view (w, h) as generated
    dataset_seed: int
    preset: str

    @property
    def path(self) -> Path:
        return self.info.path

    @property
    def name(self) -> str:
        return self.info.name

    @property
    def num_frames(self) -> int:
        return self.info.num_frames


def list_pretrain_routes(root: Path) -> list[PretrainRoute]:
    """The routes of a pretraining dataset; each must be a simulator route with dense
    targets of this version."""
    out = []
    for info in list_routes(root):
        meta_path = info.path / META_FILE
        if not meta_path.exists():
            raise DataError("not a simulator route (no meta.json)", _GENERATE, info.path)
        if not has_dense_targets(info.path):
            raise DataError(f"route has no dense targets ({DENSE_FILE})", _GENERATE, info.path)
        dense = _read_json(info.path / DENSE_FILE)
        if dense.get("version") != DENSE_VERSION:
            raise DataError(
                f"dense targets of version {dense.get('version')}, this code reads {DENSE_VERSION}",
                "regenerate the dataset with this version's python -m datamodules.sim generate",
                info.path / DENSE_FILE,
            )
        meta = _read_json(meta_path)
        out.append(
            PretrainRoute(
                info=info,
                fingerprint=read_fingerprint(info.path),
                resolution=(int(meta["resolution"][0]), int(meta["resolution"][1])),
                dataset_seed=int(meta["dataset_seed"]),
                preset=str(meta["preset"]),
            )
        )
    return out


def _read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise DataError("file is missing", "restore or regenerate the route", path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(
            f"malformed JSON ({exc})", "restore or regenerate the route", path
        ) from None


def split_routes(
    routes: list[PretrainRoute], val_fraction: float, seed: int
) -> tuple[list[PretrainRoute], list[PretrainRoute]]:
    """Training and validation routes: a seeded shuffle of the routes by name."""
    if len(routes) < 2:
        raise DataError(
            f"{len(routes)} route(s): pretraining needs at least 2 (training and validation)",
            "generate more routes (--routes N)",
        )
    if not 0.0 < val_fraction < 1.0:
        raise DataError(
            f"--val-fraction {val_fraction} is not in (0, 1)", "pass e.g. --val-fraction 0.1"
        )
    order = sorted(routes, key=lambda r: r.name)
    random.Random(seed).shuffle(order)
    n_val = min(len(order) - 1, max(1, round(val_fraction * len(order))))
    return sorted(order[n_val:], key=lambda r: r.name), sorted(order[:n_val], key=lambda r: r.name)


def _nearest(target: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A label map ``[H0, W0]`` sampled at the centres of a ``size = (w, h)`` grid: labels
    and depths are never blended."""
    w, h = size
    h0, w0 = target.shape
    rows = ((np.arange(h) + 0.5) * h0 / h).astype(np.int64)
    cols = ((np.arange(w) + 0.5) * w0 / w).astype(np.int64)
    return target[rows[:, None], cols[None, :]]


@dataclass(frozen=True)
class DenseSet:
    """Views with their targets, in memory: images ``[N, h, w, 3]`` uint8 (the batch
    layout), depth ``[N, h, w]`` uint16 centimetres, layout ``[N, h, w]`` uint8."""

    images: np.ndarray
    depth: np.ndarray
    layout: np.ndarray
    routes: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.images)


def _frame_sample(route: PretrainRoute, reader: Route, frame: int, size: tuple[int, int]):
    rgb = frame_views_at(reader, frame, VIEWS, size)
    depth = read_depth(route.path, frame, route.resolution)
    layout = read_layout(route.path, frame, route.resolution)
    h0 = route.resolution[1]
    views_d = [_nearest(depth[v * h0 : (v + 1) * h0], size) for v in range(len(VIEWS))]
    views_l = [_nearest(layout[v * h0 : (v + 1) * h0], size) for v in range(len(VIEWS))]
    return rgb, np.stack(views_d), np.stack(views_l)


def build_dense_set(
    routes: list[PretrainRoute],
    size: tuple[int, int],
    frame_stride: int = FRAME_STRIDE,
    threads: int = 2,
) -> DenseSet:
    """Every ``frame_stride``-th frame of each route, all four views, decoded once (libjpeg-
    turbo and zlib release the GIL, so threads decode in parallel)."""
    if frame_stride < 1:
        raise DataError(f"--frame-stride {frame_stride} is below 1", "pass --frame-stride 5")
    readers = {r.name: Route(r.info) for r in routes}
    jobs = [(r, readers[r.name], f) for r in routes for f in range(0, r.num_frames, frame_stride)]
    w, h = size
    n = len(jobs) * len(VIEWS)
    images = np.empty((n, h, w, 3), np.uint8)
    depth = np.empty((n, h, w), np.uint16)
    layout = np.empty((n, h, w), np.uint8)
    with ThreadPoolExecutor(max(1, threads)) as pool:
        for i, (rgb, d, lay) in enumerate(pool.map(lambda job: _frame_sample(*job, size), jobs)):
            s = slice(i * len(VIEWS), (i + 1) * len(VIEWS))
            images[s], depth[s], layout[s] = rgb, d, lay
    return DenseSet(images, depth, layout, tuple(r.name for r in routes))


def valid_depth(depth_cm: np.ndarray, layout: np.ndarray) -> np.ndarray:
    """Pixels whose depth supervises: geometry was hit and no road user is drawn there."""
    return (depth_cm > 0) & (layout != LAYOUT_IGNORE)


# --- weights' provenance and the overlap rule ---------------------------------------------


def provenance_path(weights: Path) -> Path:
    return Path(weights).with_suffix(PROVENANCE_SUFFIX)


def read_provenance(weights: Path) -> dict:
    """The provenance written beside pretrained weights, checked against the file."""
    weights = Path(weights)
    path = provenance_path(weights)
    if not weights.exists():
        raise DataError(
            "pretrained weights do not exist", "pass the file pretraining wrote", weights
        )
    prov = _read_json(path) if path.exists() else None
    if prov is None:
        raise DataError(
            f"no provenance {path.name} beside the weights: their pretraining routes are unknown",
            "keep the JSON that python -m lit_modules.pretrain writes beside its weights",
            weights,
        )
    if prov.get("sha256") != file_sha256(weights):
        raise DataError(
            f"{path.name} describes other weights (sha256 differs)",
            "pair the weights with the provenance written with them, or pretrain again",
            weights,
        )
    return prov


def check_disjoint(weights_path: Path | str, route_dirs) -> int:
    """Refuse training routes that the weights were pretrained on (same fingerprint);
    returns how many simulator routes were checked. Routes without ``meta.json`` (real
    LMDrive data) cannot be simulator routes and are not checked."""
    prov = read_provenance(Path(weights_path))
    pretrained = set(prov["pretraining_data"]["route_fingerprints"])
    checked, shared = 0, []
    for route in route_dirs:
        route = Path(route)
        if not (route / META_FILE).exists():
            continue
        checked += 1
        if read_fingerprint(route) in pretrained:
            shared.append(str(route))
    if shared:
        more = f" and {len(shared) - 10} more" if len(shared) > 10 else ""
        raise DataError(
            f"{len(shared)} training route(s) were among these weights' pretraining routes: "
            f"{', '.join(shared[:10])}{more}",
            "regenerate the pretraining data with --exclude <this dataset> and pretrain again, "
            "or leave encoder.pretrained_path empty",
            weights_path,
        )
    return checked
