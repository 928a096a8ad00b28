"""The route ahead in the privileged scene state: the road the cameras see (DESIGN §6).

The route is the measurement's ``future_waypoints`` (map route points with their
RoadOption) in the ego frame at t. Everything is measured along one polyline, the *route
curve*: the ego (the origin), then the route's points from the first one ahead of it
(x > 0); leading points at or behind the ego are ones the route planner has not dropped
yet, and would fold the curve back on itself.

* ``points``: the curve at ``ROUTE_SPACING_M``, 2·``ROUTE_SPACING_M``, … along it, masked
  past its end (an absent or empty route is all invalid);
* the junction distance: the arc length to the first kept route point whose option is
  LEFT, RIGHT or STRAIGHT;
* the stop-line distance: the arc length to the point of the curve nearest the stop line
  of the light that governs the ego (the light table's ``governs`` row), none when no
  light governs it or the stop line lies past the curve's end.

Both are capped at ``ROUTE_HORIZON_M``: a distance beyond it, or none, is the cap with
its "none ahead" flag set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datamodules.constants import (
    LIGHT_GOVERNS,
    ROUTE_HORIZON_M,
    ROUTE_POINTS,
    ROUTE_SPACING_M,
)
from datamodules.lmdrive.conventions import JUNCTION_OPTIONS

_EPS_M = 1e-6  # route points closer than this to the previous one add nothing to the curve


@dataclass(frozen=True)
class RouteAhead:
    """One frame's route: ``[ROUTE_POINTS, 2]`` points, their mask, and ``ROUTE_SCALARS``."""

    points: np.ndarray
    mask: np.ndarray
    scalars: np.ndarray


def route_curve(points: np.ndarray) -> tuple[np.ndarray, int]:
    """The curve's vertices ``[n, 2]`` (the origin first) and the index of the first route
    point kept on it."""
    ahead = np.nonzero(points[:, 0] > 0.0)[0]
    first = int(ahead[0]) if len(ahead) else len(points)
    return np.vstack([np.zeros((1, 2)), points[first:]]), first


def arc_lengths(vertices: np.ndarray) -> np.ndarray:
    """Cumulative length of a polyline at each vertex."""
    seg = np.linalg.norm(np.diff(vertices, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def resample(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The curve at ``ROUTE_SPACING_M`` steps from the ego, and which of them it reaches."""
    s = arc_lengths(vertices)
    keep = np.concatenate([[True], np.diff(s) > _EPS_M])
    s, vertices = s[keep], vertices[keep]
    at = ROUTE_SPACING_M * np.arange(1, ROUTE_POINTS + 1)
    mask = at <= s[-1] + _EPS_M
    out = np.zeros((ROUTE_POINTS, 2))
    if mask.any():
        out[mask, 0] = np.interp(at[mask], s, vertices[:, 0])
        out[mask, 1] = np.interp(at[mask], s, vertices[:, 1])
    return out, mask


def junction_distance(vertices: np.ndarray, options: np.ndarray) -> float:
    """Arc length to the first curve point with a junction option (inf when none)."""
    hits = np.nonzero(np.isin(options, [int(o) for o in JUNCTION_OPTIONS]))[0]
    return float(arc_lengths(vertices)[1 + hits[0]]) if len(hits) else float("inf")


def stop_line_distance(vertices: np.ndarray, lights: np.ndarray, light_mask: np.ndarray) -> float:
    """Arc length to the curve's point nearest the governing light's stop line (inf when no
    light governs the ego or its stop line lies past the curve's end)."""
    governs = np.nonzero(light_mask & (lights[:, LIGHT_GOVERNS] > 0.5))[0]
    s = arc_lengths(vertices)
    keep = np.concatenate([[True], np.diff(s) > _EPS_M])
    s, vertices = s[keep], vertices[keep]
    if not len(governs) or len(vertices) < 2:
        return float("inf")
    q = lights[governs[0], :2]
    a, ab = vertices[:-1], np.diff(vertices, axis=0)
    length = np.linalg.norm(ab, axis=1)
    u = ((q - a) * ab).sum(axis=1) / length**2  # position along each segment, unclamped
    t = np.clip(u, 0.0, 1.0)
    i = int(np.argmin(np.linalg.norm(a + t[:, None] * ab - q, axis=1)))
    if i == len(a) - 1 and u[i] > 1.0:
        return float("inf")
    return float(s[i] + t[i] * length[i])


def _capped(distance: float) -> tuple[float, float]:
    return (distance, 0.0) if distance <= ROUTE_HORIZON_M else (ROUTE_HORIZON_M, 1.0)


def route_ahead_labels(
    points: np.ndarray, options: np.ndarray, lights: np.ndarray, light_mask: np.ndarray
) -> RouteAhead:
    """The frame's route from its ego-frame route points ``[k, 2]`` and their RoadOption
    ``[k]``, with the stop line taken from its light table."""
    vertices, first = route_curve(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    resampled, mask = resample(vertices)
    junction = _capped(junction_distance(vertices, np.asarray(options)[first:]))
    stop = _capped(stop_line_distance(vertices, np.asarray(lights), np.asarray(light_mask)))
    return RouteAhead(resampled, mask, np.array([*junction, *stop]))  # ROUTE_SCALARS order
