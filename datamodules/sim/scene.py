"""The static 3-D scene of a town, built once from its SUMO network.

Ground, road lanes and junction surfaces, raised sidewalks and walking areas with curbs,
lane markings and stop lines, zebra crossings, signal poles, and buildings and trees
placed on the free land along the blocks. Geometry is grouped into square tiles so the
renderer can skip tiles outside a camera's view or beyond the fog.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np
import sumolib

from datamodules.sim.dense import (
    LAYOUT_MARKING,
    LAYOUT_OTHER,
    LAYOUT_ROAD,
    LAYOUT_SIDEWALK,
    LAYOUT_ZEBRA,
)
from datamodules.sim.meshes import VERTEX_FLOATS, box, quad

TILE_M = 80.0
GROUND_MARGIN_M = 400.0
SIDEWALK_Z = 0.14
ROAD_Z = 0.0
JUNCTION_Z = 0.004
MARKING_Z = 0.02
MARKING_W = 0.15

# Material codes (the paint slot of static vertices): road surfaces get wet reflections.
MAT_PLAIN = 0.0
MAT_ROAD = 8.0

GRASS = (0.26, 0.36, 0.18)
ASPHALT = (0.2, 0.2, 0.21)
JUNCTION_ASPHALT = (0.22, 0.22, 0.23)
SIDEWALK = (0.55, 0.54, 0.52)
CURB = (0.62, 0.62, 0.6)
WHITE = (0.88, 0.88, 0.86)
YELLOW = (0.85, 0.7, 0.15)
POLE = (0.25, 0.26, 0.27)
TRUNK = (0.3, 0.22, 0.14)
BUILDING_COLORS = (
    (0.72, 0.66, 0.58),
    (0.6, 0.45, 0.38),
    (0.8, 0.78, 0.72),
    (0.5, 0.52, 0.55),
    (0.68, 0.56, 0.42),
    (0.42, 0.4, 0.38),
    (0.76, 0.7, 0.62),
    (0.55, 0.6, 0.66),
)
FOLIAGE_COLORS = ((0.18, 0.34, 0.12), (0.22, 0.4, 0.15), (0.16, 0.3, 0.14), (0.28, 0.42, 0.16))


@dataclass
class StaticScene:
    """Triangles of the town sorted by tile, with each tile's vertex range and bounds."""

    vertices: np.ndarray  # [n, VERTEX_FLOATS] float32
    layout: np.ndarray  # [n] float32 road-layout class of each vertex (datamodules.sim.dense)
    tiles: list[tuple[int, int, np.ndarray, bool]]  # (first vertex, count, aabb [2, 3], detail)
    backdrop: tuple[int, int]  # vertex range of the ground, drawn after the near tiles
    bounds: tuple[float, float, float, float]
    counts: dict[str, int]


def triangulate(poly: np.ndarray) -> list[tuple[int, int, int]]:
    """Ear clipping for a simple polygon (either winding); returns index triples."""
    pts = np.asarray(poly, dtype=np.float64)
    if len(pts) > 3 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    n = len(pts)
    if n < 3:
        return []
    area = 0.5 * np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    idx = list(range(n)) if area > 0 else list(range(n))[::-1]
    tris = []

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    guard = 0
    while len(idx) > 3 and guard < 10 * n:
        guard += 1
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = pts[i0], pts[i1], pts[i2]
            if cross(a, b, c) <= 1e-9:
                continue
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                p = pts[j]
                if cross(a, b, p) > 0 and cross(b, c, p) > 0 and cross(c, a, p) > 0:
                    inside = True
                    break
            if not inside:
                tris.append((i0, i1, i2))
                idx.pop(k)
                break
        else:
            break
    if len(idx) == 3:
        tris.append(tuple(idx))
    return tris


def _flat_polygon(poly, z: float, color, material: float = MAT_PLAIN) -> np.ndarray:
    pts = np.asarray(poly, dtype=np.float64)[:, :2]
    rows = []
    for tri in triangulate(pts):
        for i in tri:
            rows.append([pts[i][0], pts[i][1], z, 0.0, 0.0, 1.0, *color, material])
    return np.asarray(rows, dtype=np.float32).reshape(-1, VERTEX_FLOATS)


def _offset_polyline(shape: np.ndarray, offset: float) -> np.ndarray:
    """The polyline shifted sideways (positive = left of the direction of travel)."""
    pts = np.asarray(shape, dtype=np.float64)
    d = np.diff(pts, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    normals = np.stack([-d[:, 1], d[:, 0]], axis=1)
    vn = np.zeros_like(pts)
    vn[:-1] += normals
    vn[1:] += normals
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-9)
    return pts + vn * offset


def _strip(
    shape, width: float, z: float, color, material: float = MAT_PLAIN, offset: float = 0.0
) -> np.ndarray:
    """A flat band of ``width`` along a polyline."""
    left = _offset_polyline(shape, offset + width / 2.0)
    right = _offset_polyline(shape, offset - width / 2.0)
    rows = []
    for i in range(len(left) - 1):
        a, b, c, d = right[i], right[i + 1], left[i + 1], left[i]
        for p in (a, b, c, a, c, d):
            rows.append([p[0], p[1], z, 0.0, 0.0, 1.0, *color, material])
    return np.asarray(rows, dtype=np.float32).reshape(-1, VERTEX_FLOATS)


def _curb(line: np.ndarray, z_top: float) -> np.ndarray:
    """Vertical curb faces from the road up to the sidewalk top, facing left of the line's
    direction (where the road lies for a sidewalk's left edge), wound counter-clockwise."""
    rows = []
    for i in range(len(line) - 1):
        p, q = line[i], line[i + 1]
        d = q - p
        n = np.array([-d[1], d[0]]) / max(float(np.linalg.norm(d)), 1e-9)
        corners = [(q[0], q[1], 0.0), (p[0], p[1], 0.0), (p[0], p[1], z_top), (q[0], q[1], z_top)]
        for k in (0, 1, 2, 0, 2, 3):
            rows.append([*corners[k], n[0], n[1], 0.0, *CURB, MAT_PLAIN])
    return np.asarray(rows, dtype=np.float32).reshape(-1, VERTEX_FLOATS)


def _dashes(shape: np.ndarray, dash: float, gap: float) -> list[np.ndarray]:
    """Pieces of a polyline for a dashed line."""
    pts = np.asarray(shape, dtype=np.float64)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    out = []
    t = gap / 2.0
    while t + dash <= s[-1]:
        ts = np.linspace(t, t + dash, 3)
        out.append(np.stack([np.interp(ts, s, pts[:, 0]), np.interp(ts, s, pts[:, 1])], axis=1))
        t += dash + gap
    return out


def _is_sidewalk(lane) -> bool:
    return lane.allows("pedestrian") and not lane.allows("passenger")


class _Occupancy:
    """A 1 m grid of land already taken by roads, sidewalks and placed objects."""

    def __init__(self, bounds, margin: float = 60.0):
        self.x0, self.y0 = bounds[0] - margin, bounds[1] - margin
        self.nx = int(bounds[2] - bounds[0] + 2 * margin) + 1
        self.ny = int(bounds[3] - bounds[1] + 2 * margin) + 1
        self.grid = np.zeros((self.ny, self.nx), dtype=bool)

    def _cells(self, poly: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xmin, ymin = np.floor(poly.min(axis=0) - [self.x0, self.y0]).astype(int)
        xmax, ymax = np.ceil(poly.max(axis=0) - [self.x0, self.y0]).astype(int)
        xmin, ymin = max(xmin, 0), max(ymin, 0)
        xmax, ymax = min(xmax, self.nx - 1), min(ymax, self.ny - 1)
        if xmax < xmin or ymax < ymin:
            return np.empty(0, int), np.empty(0, int), np.empty(0, bool)
        xs, ys = np.meshgrid(np.arange(xmin, xmax + 1), np.arange(ymin, ymax + 1))
        cx, cy = xs.ravel() + self.x0 + 0.5, ys.ravel() + self.y0 + 0.5
        path_inside = _points_in_polygon(np.stack([cx, cy], axis=1), poly)
        return ys.ravel(), xs.ravel(), path_inside

    def mark_polygon(self, poly: np.ndarray) -> None:
        ys, xs, inside = self._cells(poly)
        self.grid[ys[inside], xs[inside]] = True

    def mark_band(self, shape: np.ndarray, half_width: float) -> None:
        for i in range(len(shape) - 1):
            p, q = shape[i], shape[i + 1]
            d = q - p
            n = np.array([-d[1], d[0]]) / max(float(np.linalg.norm(d)), 1e-9) * half_width
            e = d / max(float(np.linalg.norm(d)), 1e-9) * half_width
            self.mark_polygon(np.array([p - n - e, q - n + e, q + n + e, p + n - e]))

    def free(self, poly: np.ndarray) -> bool:
        ys, xs, inside = self._cells(poly)
        if len(xs) == 0:
            return False
        return not self.grid[ys[inside], xs[inside]].any()


def _points_in_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule, vectorised over points."""
    x, y = points[:, 0], points[:, 1]
    inside = np.zeros(len(points), dtype=bool)
    px, py = poly[:, 0], poly[:, 1]
    j = len(poly) - 1
    for i in range(len(poly)):
        cond = ((py[i] > y) != (py[j] > y)) & (
            x < (px[j] - px[i]) * (y - py[i]) / (py[j] - py[i] + 1e-12) + px[i]
        )
        inside ^= cond
        j = i
    return inside


def _rect(center: np.ndarray, along: np.ndarray, length: float, depth: float) -> np.ndarray:
    across = np.array([-along[1], along[0]])
    hl, hd = along * length / 2.0, across * depth / 2.0
    return np.array([center - hl - hd, center + hl - hd, center + hl + hd, center - hl + hd])


def _tree(x: float, y: float, rng: random.Random) -> list[np.ndarray]:
    h = rng.uniform(4.0, 8.0)
    r = rng.uniform(1.4, 2.6)
    color = FOLIAGE_COLORS[rng.randrange(len(FOLIAGE_COLORS))]
    yaw = rng.uniform(0, math.pi / 2)
    trunk_h = h * 0.4
    return [
        box((x, y, trunk_h / 2), (0.35, 0.35, trunk_h), TRUNK, yaw=yaw),
        box(
            (x, y, trunk_h + (h - trunk_h) * 0.45),
            (2 * r, 2 * r, (h - trunk_h) * 0.9),
            color,
            yaw=yaw,
        ),
        box((x, y, h - 0.3), (1.3 * r, 1.3 * r, 0.9), color, yaw=yaw + 0.4),
    ]


def _classed(parts: list[np.ndarray], layout: int) -> list[np.ndarray]:
    """Triangles with their road-layout class as one more column, which travels with them
    through the tiling and is split off at the end."""
    return [np.hstack([p, np.full((len(p), 1), layout, np.float32)]) for p in parts]


def build_scene(net: sumolib.net.Net, seed: int, lights: list) -> StaticScene:
    """Build the town's static triangles; ``lights`` are the signal heads (for their poles)."""
    rng = random.Random(seed)
    xmin, ymin, xmax, ymax = net.getBoundary()
    bounds = (xmin, ymin, xmax, ymax)
    parts: list[np.ndarray] = []
    # Small things (markings, poles, trees) are drawn only near the camera.
    details: list[np.ndarray] = []
    counts = {"buildings": 0, "trees": 0}
    occ = _Occupancy(bounds)
    m = GROUND_MARGIN_M
    ground = quad(
        [
            (xmin - m, ymin - m, -0.02),
            (xmax + m, ymin - m, -0.02),
            (xmax + m, ymax + m, -0.02),
            (xmin - m, ymax + m, -0.02),
        ],
        (0, 0, 1),
        GRASS,
    )
    parts.extend(_classed([ground], LAYOUT_OTHER))
    for node in net.getNodes():
        shape = node.getShape()
        if len(shape) >= 3:
            poly = np.asarray(shape)[:, :2]
            parts.extend(
                _classed([_flat_polygon(poly, JUNCTION_Z, JUNCTION_ASPHALT, MAT_ROAD)], LAYOUT_ROAD)
            )
            occ.mark_polygon(poly)
    for edge in net.getEdges(withInternal=True):
        func = edge.getFunction()
        for lane in edge.getLanes():
            shape = np.asarray(lane.getShape())[:, :2]
            width = lane.getWidth()
            if func == "walkingarea":
                if len(shape) >= 3:
                    parts.extend(
                        _classed([_flat_polygon(shape, SIDEWALK_Z, SIDEWALK)], LAYOUT_SIDEWALK)
                    )
                    occ.mark_polygon(shape)
                continue
            if func == "crossing":
                details.extend(_classed(_zebra(shape, width), LAYOUT_ZEBRA))
                continue
            if func == "internal" or len(shape) < 2:
                continue
            occ.mark_band(shape, width / 2.0 + 0.5)
            if _is_sidewalk(lane):
                sidewalk = _strip(shape, width, SIDEWALK_Z, SIDEWALK)
                curb = _curb(_offset_polyline(shape, width / 2.0), SIDEWALK_Z)
                parts.extend(_classed([sidewalk, curb], LAYOUT_SIDEWALK))
            else:
                road = _strip(shape, width, ROAD_Z, ASPHALT, MAT_ROAD)
                parts.extend(_classed([road], LAYOUT_ROAD))
        if func == "":
            details.extend(_classed(_markings(edge), LAYOUT_MARKING))
    for head in lights:
        x, y = head.x, head.y
        details.extend(_classed([box((x, y, 1.9), (0.18, 0.18, 3.8), POLE)], LAYOUT_OTHER))
        details.extend(_classed([_stop_line(net, head)], LAYOUT_MARKING))
    parts.extend(_classed(_buildings(net, occ, rng, counts), LAYOUT_OTHER))
    details.extend(_classed(_trees(net, occ, rng, counts, bounds), LAYOUT_OTHER))
    return _tile(_stack(parts), _stack(details), bounds, counts)


def _stack(parts: list[np.ndarray]) -> np.ndarray:
    parts = [p for p in parts if len(p)]
    if not parts:
        return np.empty((0, VERTEX_FLOATS + 1), np.float32)
    return np.vstack(parts).astype(np.float32)


def _zebra(shape: np.ndarray, width: float) -> list[np.ndarray]:
    """Stripes parallel to the traffic, every metre along the crossing."""
    out = []
    pts = np.asarray(shape)
    length = float(np.linalg.norm(pts[-1] - pts[0]))
    if length < 1.0:
        return out
    d = (pts[-1] - pts[0]) / length
    for t in np.arange(0.6, length - 0.4, 1.0):
        c = pts[0] + d * t
        rect = _rect(c, d, 0.5, width * 0.9)
        out.append(_flat_polygon(rect, MARKING_Z, WHITE))
    return out


def _markings(edge) -> list[np.ndarray]:
    """Lane dividers (dashed), the centre line (solid yellow on two-way roads) and edge lines."""
    out = []
    road = [lane for lane in edge.getLanes() if not _is_sidewalk(lane)]
    if not road:
        return out
    road.sort(key=lambda lane: lane.getIndex())
    for lane in road[:-1]:
        shape = np.asarray(lane.getShape())[:, :2]
        line = _offset_polyline(shape, lane.getWidth() / 2.0)
        for dash in _dashes(line, 3.0, 6.0):
            out.append(_strip(dash, MARKING_W, MARKING_Z, WHITE))
    left = road[-1]
    shape = np.asarray(left.getShape())[:, :2]
    line = _offset_polyline(shape, left.getWidth() / 2.0 - 0.12)
    two_way = any(e.getToNode() is edge.getFromNode() for e in edge.getToNode().getOutgoing())
    out.append(_strip(line, MARKING_W, MARKING_Z, YELLOW if two_way else WHITE))
    right = road[0]
    shape = np.asarray(right.getShape())[:, :2]
    out.append(
        _strip(_offset_polyline(shape, -right.getWidth() / 2.0 + 0.25), MARKING_W, MARKING_Z, WHITE)
    )
    return out


def _stop_line(net, head) -> np.ndarray:
    edge = net.getEdge(head.edge_id)
    road = [lane for lane in edge.getLanes() if not _is_sidewalk(lane)]
    rows = []
    for lane in road:
        shape = np.asarray(lane.getShape())[:, :2]
        end, prev = shape[-1], shape[-2]
        d = (end - prev) / max(float(np.linalg.norm(end - prev)), 1e-9)
        rect = _rect(end - d * 0.4, d, 0.4, lane.getWidth())
        rows.append(_flat_polygon(rect, MARKING_Z, WHITE))
    return np.vstack(rows) if rows else np.empty((0, VERTEX_FLOATS), np.float32)


def _buildings(net, occ: _Occupancy, rng: random.Random, counts: dict) -> list[np.ndarray]:
    """Lots along the outer side of every sidewalk, kept where the land is free."""
    out = []
    for edge in sorted(net.getEdges(), key=lambda e: e.getID()):
        lanes = edge.getLanes()
        walk = [lane for lane in lanes if _is_sidewalk(lane)]
        if not walk:
            continue
        side = walk[0]
        shape = np.asarray(side.getShape())[:, :2]
        outer = _offset_polyline(shape, -side.getWidth() / 2.0)
        seg = np.linalg.norm(np.diff(outer, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        t = 6.0
        while t < s[-1] - 6.0:
            lot = rng.uniform(9.0, 22.0)
            depth = rng.uniform(9.0, 20.0)
            height = rng.choice(
                (rng.uniform(5.0, 10.0), rng.uniform(8.0, 18.0), rng.uniform(14.0, 32.0))
            )
            setback = rng.uniform(1.0, 4.0)
            tc = min(t + lot / 2.0, s[-1])
            k = min(int(np.searchsorted(s, tc, side="right") - 1), len(outer) - 2)
            along = outer[k + 1] - outer[k]
            along = along / max(float(np.linalg.norm(along)), 1e-9)
            right = np.array([along[1], -along[0]])
            base = np.array([np.interp(tc, s, outer[:, 0]), np.interp(tc, s, outer[:, 1])])
            center = base + right * (setback + depth / 2.0)
            rect = _rect(center, along, lot, depth)
            if occ.free(rect):
                occ.mark_polygon(_rect(center, along, lot + 1.0, depth + 1.0))
                color = BUILDING_COLORS[rng.randrange(len(BUILDING_COLORS))]
                yaw = math.atan2(along[1], along[0])
                out.append(
                    box((center[0], center[1], height / 2.0), (lot, depth, height), color, yaw=yaw)
                )
                counts["buildings"] += 1
            t += lot + rng.uniform(0.5, 3.0)
    return out


def _trees(net, occ: _Occupancy, rng: random.Random, counts: dict, bounds) -> list[np.ndarray]:
    """Street trees along sidewalks and small groves on the land no building took."""
    out = []
    for edge in sorted(net.getEdges(), key=lambda e: e.getID()):
        walk = [lane for lane in edge.getLanes() if _is_sidewalk(lane)]
        if not walk:
            continue
        side = walk[0]
        shape = np.asarray(side.getShape())[:, :2]
        line = _offset_polyline(shape, -side.getWidth() / 2.0 - 0.9)
        seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        t = rng.uniform(8.0, 14.0)
        while t < s[-1] - 8.0:
            x, y = np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])
            spot = np.array(
                [[x - 0.6, y - 0.6], [x + 0.6, y - 0.6], [x + 0.6, y + 0.6], [x - 0.6, y + 0.6]]
            )
            if rng.random() < 0.55 and occ.free(spot):
                occ.mark_polygon(spot)
                out.extend(_tree(float(x), float(y), rng))
                counts["trees"] += 1
            t += rng.uniform(10.0, 18.0)
    xmin, ymin, xmax, ymax = bounds
    for _ in range(int((xmax - xmin) * (ymax - ymin) / 900.0)):
        x, y = rng.uniform(xmin - 40, xmax + 40), rng.uniform(ymin - 40, ymax + 40)
        spot = np.array([[x - 2, y - 2], [x + 2, y - 2], [x + 2, y + 2], [x - 2, y + 2]])
        if occ.free(spot):
            occ.mark_polygon(spot)
            out.extend(_tree(x, y, rng))
            counts["trees"] += 1
    return out


def _tile_group(vertices: np.ndarray, base: int, detail: bool) -> tuple[np.ndarray, list, int]:
    """Sort one group's triangles into square tiles by centroid; oversized triangles (the
    ground) come first and are returned as a count, not a tile."""
    tris = vertices.reshape(-1, 3, vertices.shape[-1])
    if len(tris) == 0:
        return tris, [], 0
    cent = tris[:, :, :2].mean(axis=1)
    big = np.ptp(tris[:, :, :2], axis=1).max(axis=1) > 2 * TILE_M
    key = np.floor(cent / TILE_M).astype(np.int64)
    tile_id = key[:, 0] * 100003 + key[:, 1]
    tile_id[big] = np.iinfo(np.int64).min
    order = np.argsort(tile_id, kind="stable")
    tris, tile_id = tris[order], tile_id[order]
    n_big = int(big.sum())
    _, starts = np.unique(tile_id[n_big:], return_index=True)
    starts = starts + n_big
    ends = np.append(starts[1:], len(tile_id))
    tiles = []
    for s, e in zip(starts, ends, strict=True):
        chunk = tris[s:e, :, :3].reshape(-1, 3)
        aabb = np.stack([chunk.min(axis=0), chunk.max(axis=0)])
        tiles.append((base + int(s * 3), int((e - s) * 3), aabb, detail))
    return tris, tiles, n_big


def _tile(structure: np.ndarray, detail: np.ndarray, bounds, counts) -> StaticScene:
    tris_s, tiles_s, n_big = _tile_group(structure, 0, False)
    tris_d, tiles_d, _ = _tile_group(detail, len(tris_s) * 3, True)
    columns = structure.shape[-1]
    rows = np.concatenate([tris_s.reshape(-1, columns), tris_d.reshape(-1, columns)])
    vertices = np.ascontiguousarray(rows[:, :VERTEX_FLOATS])
    layout = np.ascontiguousarray(rows[:, VERTEX_FLOATS])
    return StaticScene(vertices, layout, tiles_s + tiles_d, (0, n_big * 3), bounds, counts)
