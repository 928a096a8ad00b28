"""Low-polygon meshes for road users and signal heads, built from boxes.

A mesh lives in unit coordinates: x in [-0.5, 0.5] along the length, y in [-0.5, 0.5]
across, z in [0, 1] up; an instance scales it by its length, width and height. Each vertex
carries a paint code: ``PAINT_FIXED`` keeps the vertex colour, ``PAINT_PRIMARY`` and
``PAINT_SECONDARY`` take the instance's colours (body, trousers), the lamp codes light up
with the vehicle's or signal's state.
"""

from __future__ import annotations

import numpy as np

PAINT_FIXED = 0.0
PAINT_PRIMARY = 1.0
PAINT_SECONDARY = 2.0
PAINT_HEADLAMP = 3.0
PAINT_TAILLAMP = 4.0
PAINT_SIGNAL_RED = 5.0
PAINT_SIGNAL_YELLOW = 6.0
PAINT_SIGNAL_GREEN = 7.0
# Drawn under the actor but not part of it: the instance mask shows the ground there.
PAINT_SHADOW = 9.0

# Vertex layout shared with the renderer: position 3, normal 3, colour 3, paint 1.
VERTEX_FLOATS = 10

_FACES = (
    # normal, four corners as (sx, sy, sz) signs, counter-clockwise seen from outside
    ((1, 0, 0), ((1, -1, -1), (1, 1, -1), (1, 1, 1), (1, -1, 1))),
    ((-1, 0, 0), ((-1, 1, -1), (-1, -1, -1), (-1, -1, 1), (-1, 1, 1))),
    ((0, 1, 0), ((1, 1, -1), (-1, 1, -1), (-1, 1, 1), (1, 1, 1))),
    ((0, -1, 0), ((-1, -1, -1), (1, -1, -1), (1, -1, 1), (-1, -1, 1))),
    ((0, 0, 1), ((-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1))),
    ((0, 0, -1), ((-1, 1, -1), (1, 1, -1), (1, -1, -1), (-1, -1, -1))),
)


def box(
    center: tuple[float, float, float],
    size: tuple[float, float, float],
    color: tuple[float, float, float] = (0.5, 0.5, 0.5),
    paint: float = PAINT_FIXED,
    skip_bottom: bool = True,
    yaw: float = 0.0,
) -> np.ndarray:
    """An axis-aligned box (optionally turned about z) as triangles, ``[36, VERTEX_FLOATS]``."""
    c = np.asarray(center, dtype=np.float32)
    h = np.asarray(size, dtype=np.float32) / 2.0
    cy, sy = np.cos(yaw), np.sin(yaw)
    rot = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]], dtype=np.float32)
    rows = []
    for normal, corners in _FACES:
        if skip_bottom and normal == (0, 0, -1):
            continue
        n = rot @ np.asarray(normal, dtype=np.float32)
        pts = [c + rot @ (np.asarray(s, dtype=np.float32) * h) for s in corners]
        for i in (0, 1, 2, 0, 2, 3):
            rows.append([*pts[i], *n, *color, paint])
    return np.asarray(rows, dtype=np.float32)


def quad(
    corners: list[tuple[float, float, float]],
    normal: tuple[float, float, float],
    color: tuple[float, float, float],
    paint: float = PAINT_FIXED,
) -> np.ndarray:
    """A flat quad from four corners given counter-clockwise seen from the normal's side."""
    return np.asarray(
        [[*corners[i], *normal, *color, paint] for i in (0, 1, 2, 0, 2, 3)], dtype=np.float32
    )


DARK = (0.06, 0.06, 0.07)
GLASS = (0.12, 0.16, 0.2)
TYRE = (0.04, 0.04, 0.04)
SKIN = (0.86, 0.68, 0.55)
SHADOW = (0.03, 0.03, 0.03)


def _shadow(scale: float = 1.08) -> np.ndarray:
    s = 0.5 * scale
    corners = [(-s, -s, 0.02), (s, -s, 0.02), (s, s, 0.02), (-s, s, 0.02)]
    return quad(corners, (0, 0, 1), SHADOW, PAINT_SHADOW)


def _wheels(xs: tuple[float, ...], radius_z: float, width_y: float = 0.12) -> list[np.ndarray]:
    out = []
    for x in xs:
        for y in (-0.5 + width_y / 2.0, 0.5 - width_y / 2.0):
            out.append(box((x, y, radius_z), (0.16, width_y, 2 * radius_z), TYRE))
    return out


def _lamps(front_x: float, rear_x: float, z: float, dz: float) -> list[np.ndarray]:
    out = []
    for y0, y1 in ((-0.45, -0.25), (0.25, 0.45)):
        out.append(
            quad(
                [(front_x, y0, z), (front_x, y1, z), (front_x, y1, z + dz), (front_x, y0, z + dz)],
                (1, 0, 0),
                (1.0, 0.95, 0.8),
                PAINT_HEADLAMP,
            )
        )
        out.append(
            quad(
                [(rear_x, y1, z), (rear_x, y0, z), (rear_x, y0, z + dz), (rear_x, y1, z + dz)],
                (-1, 0, 0),
                (0.7, 0.05, 0.05),
                PAINT_TAILLAMP,
            )
        )
    return out


def car() -> np.ndarray:
    parts = [
        _shadow(),
        box((0.0, 0.0, 0.42), (1.0, 1.0, 0.5), (1, 1, 1), PAINT_PRIMARY),
        box((-0.06, 0.0, 0.82), (0.5, 0.86, 0.34), GLASS),
        box((-0.06, 0.0, 0.99), (0.46, 0.82, 0.02), (1, 1, 1), PAINT_PRIMARY),
        *_wheels((-0.32, 0.32), 0.2),
        *_lamps(0.5005, -0.5005, 0.5, 0.08),
    ]
    return np.vstack(parts)


def van() -> np.ndarray:
    parts = [
        _shadow(),
        box((-0.05, 0.0, 0.55), (0.9, 1.0, 0.9), (1, 1, 1), PAINT_PRIMARY),
        box((0.43, 0.0, 0.35), (0.14, 1.0, 0.5), (1, 1, 1), PAINT_PRIMARY),
        box((0.405, 0.0, 0.72), (0.09, 0.92, 0.3), GLASS),
        *_wheels((-0.33, 0.33), 0.15),
        *_lamps(0.5005, -0.5005, 0.35, 0.06),
    ]
    return np.vstack(parts)


def truck() -> np.ndarray:
    parts = [
        _shadow(),
        box((0.36, 0.0, 0.42), (0.28, 1.0, 0.66), (1, 1, 1), PAINT_PRIMARY),
        box((0.49, 0.0, 0.62), (0.03, 0.9, 0.22), GLASS),
        box((-0.14, 0.0, 0.56), (0.72, 1.0, 0.88), (0.82, 0.82, 0.8)),
        box((0.0, 0.0, 0.1), (1.0, 0.8, 0.08), DARK),
        *_wheels((-0.38, -0.26, 0.36), 0.1),
        *_lamps(0.5005, -0.5005, 0.22, 0.05),
    ]
    return np.vstack(parts)


def bus() -> np.ndarray:
    parts = [
        _shadow(),
        box((0.0, 0.0, 0.33), (1.0, 1.0, 0.46), (1, 1, 1), PAINT_PRIMARY),
        box((0.0, 0.0, 0.7), (0.99, 1.002, 0.28), GLASS),
        box((0.0, 0.0, 0.92), (1.0, 1.0, 0.16), (1, 1, 1), PAINT_PRIMARY),
        *_wheels((-0.3, 0.32), 0.1),
        *_lamps(0.5005, -0.5005, 0.2, 0.05),
    ]
    return np.vstack(parts)


def cyclist() -> np.ndarray:
    """A bicycle with its rider; unit box is the bicycle's length and the rider's height."""
    parts = [
        _shadow(0.9),
        box((-0.33, 0.0, 0.19), (0.36, 0.1, 0.38), TYRE),
        box((0.33, 0.0, 0.19), (0.36, 0.1, 0.38), TYRE),
        box((0.0, 0.0, 0.36), (0.62, 0.08, 0.06), (1, 1, 1), PAINT_SECONDARY),
        box((0.2, 0.0, 0.45), (0.05, 0.6, 0.04), DARK),
        box((-0.08, 0.0, 0.7), (0.16, 0.55, 0.34), (1, 1, 1), PAINT_PRIMARY),
        box((0.02, 0.0, 0.93), (0.12, 0.22, 0.13), SKIN),
        box((-0.05, -0.12, 0.45), (0.1, 0.14, 0.26), DARK),
        box((-0.05, 0.12, 0.45), (0.1, 0.14, 0.26), DARK),
    ]
    return np.vstack(parts)


def pedestrian() -> np.ndarray:
    parts = [
        _shadow(1.2),
        box((0.0, -0.2, 0.24), (0.5, 0.3, 0.48), (1, 1, 1), PAINT_SECONDARY),
        box((0.0, 0.2, 0.24), (0.5, 0.3, 0.48), (1, 1, 1), PAINT_SECONDARY),
        box((0.0, 0.0, 0.63), (0.6, 0.8, 0.32), (1, 1, 1), PAINT_PRIMARY),
        box((0.0, -0.4, 0.62), (0.35, 0.2, 0.28), (1, 1, 1), PAINT_PRIMARY),
        box((0.0, 0.4, 0.62), (0.35, 0.2, 0.28), (1, 1, 1), PAINT_PRIMARY),
        box((0.0, 0.0, 0.87), (0.6, 0.45, 0.14), SKIN),
        box((-0.05, 0.0, 0.95), (0.65, 0.5, 0.03), DARK),
    ]
    return np.vstack(parts)


def signal_head() -> np.ndarray:
    """A three-lamp head facing +x: unit box is 0.35 m x 0.35 m x 1.0 m."""
    parts = [box((0.0, 0.0, 0.5), (1.0, 1.0, 1.0), DARK)]
    for paint, z in (
        (PAINT_SIGNAL_RED, 0.8),
        (PAINT_SIGNAL_YELLOW, 0.5),
        (PAINT_SIGNAL_GREEN, 0.2),
    ):
        y0, y1, dz = -0.3, 0.3, 0.12
        parts.append(
            quad(
                [
                    (0.501, y0, z - dz),
                    (0.501, y1, z - dz),
                    (0.501, y1, z + dz),
                    (0.501, y0, z + dz),
                ],
                (1, 0, 0),
                (0.1, 0.1, 0.1),
                paint,
            )
        )
    return np.vstack(parts)


MESH_FOR_TYPE = {
    "sedan": "car",
    "hatchback": "car",
    "suv": "car",
    "ego": "car",
    "van": "van",
    "truck": "truck",
    "bus": "bus",
    "bicycle": "cyclist",
    "walker": "pedestrian",
}

MESHES = {
    "car": car,
    "van": van,
    "truck": truck,
    "bus": bus,
    "cyclist": cyclist,
    "pedestrian": pedestrian,
    "signal": signal_head,
}
