"""The report's figures (matplotlib, Agg): horizon-wise L2, route-level ΔFDE, the runs'
validation curves, and a sample sheet with the four views, projected waypoints and a
bird's-eye view of the actors."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon

from datamodules.constants import ActorColumn
from datamodules.lmdrive.conventions import CAMERA_RIG, VIEWS, box_corners, project_to_image
from lit_modules.metrics import horizon_names
from lit_modules.presets import ALL

GT, PRED, SIDECAR, MODEL = "#1b9e4b", "#d62728", "#ff8c00", "#1f5fbf"
HEALTH = ("val_actor/slot_diversity", "val_actor/recall@5_own")  # the curves' slot health


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def row_colours(configs: Iterable[str]) -> dict[str, tuple]:
    """One colour per row, fixed by the ladder's row order (then any other row), so that a
    row has the same colour in every figure of every report (tab10 first, then tab20's
    paler half: distinct for 20 rows)."""
    palette = [*plt.cm.tab10.colors, *plt.cm.tab20.colors[1::2]]
    configs = list(configs)
    order = [*ALL, *(c for c in configs if c not in ALL)]
    return {c: palette[order.index(c) % len(palette)] for c in configs}


def _legend_below(fig, ncol: int = 3) -> None:
    """The figure's legend under its panels: a full ladder's rows would cover the lines."""
    fig.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=ncol, fontsize=7, frameon=False)


def horizon_figure(horizon: dict[str, list[float]], names: dict[str, str], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    colour = row_colours(horizon)
    for c, values in horizon.items():
        t = [float(n[3:-1]) for n in horizon_names(len(values))]
        style = "--" if names.get(c, c).endswith("†") else "-"
        ax.plot(t, values, style, marker="o", ms=3, color=colour[c], label=names.get(c, c))
    ax.set_xlabel("horizon (s)")
    ax.set_ylabel("L2 error (m)")
    ax.grid(alpha=0.3)
    _legend_below(fig, ncol=2)
    _save(fig, path)


def route_delta_figure(deltas: dict[str, np.ndarray], names: dict[str, str], path: Path) -> None:
    """Each row's per-route ΔFDE against the baseline: a box and the routes as points, one
    line per row (overlaid histograms stop being readable past a few rows)."""
    shown = {c: d[np.isfinite(d)] for c, d in deltas.items() if np.isfinite(d).any()}
    fig, ax = plt.subplots(figsize=(7.5, 1.2 + 0.38 * max(len(shown), 1)))
    colour = row_colours(shown)
    rng = np.random.default_rng(0)  # the points' vertical jitter only
    for i, (c, d) in enumerate(reversed(shown.items())):
        ax.boxplot(d, positions=[i], orientation="horizontal", widths=0.6, showfliers=False)
        ax.plot(d, i + rng.uniform(-0.18, 0.18, len(d)), ".", ms=3, color=colour[c], alpha=0.7)
    ax.set_yticks(range(len(shown)), [names.get(c, c) for c in reversed(shown)], fontsize=7)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("route ΔFDE vs plain baseline (m), positive = better")
    ax.grid(alpha=0.3, axis="x")
    _save(fig, path)


def _ground(points: np.ndarray) -> np.ndarray:
    return np.column_stack([points, np.zeros(len(points))])


def sample_figure(
    views: list,
    pred: np.ndarray,
    target: np.ndarray,
    sidecar: dict | None,
    model: dict | None,
    title: str,
    path: Path,
) -> None:
    """``views``: four RGB arrays (front, left, right, rear); waypoints ``[T, 2]`` ego frame;
    ``sidecar``: actors/actor_mask/selected arrays; ``model``: selected slot centres and futures."""
    fig = plt.figure(figsize=(11, 6.2))
    grid = fig.add_gridspec(2, 4, height_ratios=[1, 1.5])
    for v, img in enumerate(views):
        ax = fig.add_subplot(grid[0, v])
        ax.imshow(img)
        ax.set_title(VIEWS[v], fontsize=8)
        ax.axis("off")
        if v == 0:
            h, w = img.shape[:2]
            for pts, color in ((target, GT), (pred, PRED)):
                uv, depth = project_to_image(_ground(pts), CAMERA_RIG[0], w, h)
                ok = depth > 0.5
                ax.plot(uv[ok, 0], uv[ok, 1], "-o", color=color, ms=3, lw=1.5)
            ax.set_xlim(0, w)
            ax.set_ylim(h, 0)
    ax = fig.add_subplot(grid[1, 1:3])
    if sidecar is not None:
        actors, mask = sidecar["actors"], sidecar["actor_mask"]
        chosen = set(int(i) for i in sidecar["selected"] if i >= 0)
        for i in np.nonzero(mask)[0]:
            (x, y), (s, c) = actors[i, ActorColumn.XY], actors[i, ActorColumn.HEADING]
            length, width = actors[i, ActorColumn.FOOTPRINT]
            corners = box_corners(x, y, float(np.arctan2(s, c)), length, width, 0.0, 1.0)[::2, :2][
                [0, 1, 3, 2]
            ]
            edge = SIDECAR if int(i) in chosen else "#777"
            ax.add_patch(
                Polygon(
                    corners[:, ::-1] * [-1, 1],
                    closed=True,
                    fc="#ddd",
                    ec=edge,
                    lw=2 if int(i) in chosen else 0.8,
                )
            )
    if model is not None:
        for centre, fut in zip(model["centres"], model["futures"], strict=True):
            ax.plot(-centre[1], centre[0], "x", color=MODEL, ms=7, mew=2)
            ax.plot(-fut[:, 1], fut[:, 0], "--", color=MODEL, lw=1)
    ax.plot(-target[:, 1], target[:, 0], "-o", color=GT, ms=3, label="ground truth")
    ax.plot(-pred[:, 1], pred[:, 0], "-o", color=PRED, ms=3, label="prediction")
    ax.add_patch(
        Polygon([[-0.9, -2.3], [0.9, -2.3], [0.9, 2.3], [-0.9, 2.3]], closed=True, fc="#333")
    )
    ax.set_aspect("equal")
    ax.set_xlim(-30, 30)
    ax.set_ylim(-15, 45)
    ax.set_xlabel("right (m)")
    ax.set_ylabel("forward (m)")
    ax.grid(alpha=0.25)
    ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=9)
    _save(fig, path)


def infraction_figure(table: list[dict], names: dict[str, str], kinds, path: Path) -> None:
    """Infractions per 100 km of every closed-loop driver, one bar group per kind."""
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    width = 0.8 / max(1, len(table))
    x = np.arange(len(kinds))
    for i, row in enumerate(table):
        values = [row["per_100km"].get(k) or 0.0 for k in kinds]
        ax.bar(x + i * width, values, width, label=names.get(row["config"], row["config"]))
    ax.set_xticks(x + 0.4 - width / 2, [k.replace("_", " ") for k in kinds], fontsize=8)
    ax.set_ylabel("per 100 km")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    _save(fig, path)


def trajectory_figure(
    route: str, expert_path: list, drives: dict[str, dict], names: dict[str, str], path: Path
) -> None:
    """Top-down paths of one route: the logged expert against each driver, with a marker
    at every infraction."""
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ex = np.asarray(expert_path, dtype=float)
    if len(ex):
        ax.plot(ex[:, 0], ex[:, 1], color="0.55", lw=4, alpha=0.6, label="logged expert")
    for driver, row in drives.items():
        p = np.asarray(row["path"], dtype=float)
        (line,) = ax.plot(p[:, 0], p[:, 1], lw=1.4, label=f"{names.get(driver, driver)}")
        for inf in row["infractions"]:
            ax.plot(inf["x"], inf["y"], "x", color=line.get_color(), ms=9, mew=2)
            ax.annotate(inf["kind"].replace("_", " "), (inf["x"], inf["y"]), fontsize=6)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(route, fontsize=8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _save(fig, path)


def training_figure(
    curves: dict[tuple[str, int], list[dict[str, float]]], names: dict[str, str], path: Path
) -> None:
    """Validation FDE over the steps trained, one line per run (a colour per row, its best
    validation dotted), and, where the rows have slots, their diversity and own-top-5
    Recall over the same steps."""
    order = list(names)
    configs = sorted({c for c, _ in curves}, key=lambda c: order.index(c) if c in order else 99)
    first_seed = {c: min(s for cc, s in curves if cc == c) for c in configs}
    slots = {c for (c, _), rows in curves.items() if any(HEALTH[0] in r for r in rows)}
    fig, axes = plt.subplots(1, 2 if slots else 1, figsize=(11 if slots else 7.5, 4.2))
    fde_ax, health_ax = (axes[0], axes[1]) if slots else (axes, None)
    colour = row_colours(configs)
    for (c, seed), rows in sorted(curves.items()):
        label = names.get(c, c) if seed == first_seed[c] else None
        fde_ax.plot(
            [r["step"] for r in rows],
            [r["val/fde"] for r in rows],
            color=colour[c],
            lw=1,
            label=label,
        )
        best = min(rows, key=lambda r: r["val/fde"])
        fde_ax.plot(best["step"], best["val/fde"], "o", color=colour[c], ms=3)
        for key, style in zip(HEALTH, ("-", "--"), strict=True):
            points = [(r["step"], r[key]) for r in rows if key in r]
            if c in slots and points:
                health_ax.plot(*zip(*points, strict=True), style, color=colour[c], lw=1)
    fde_ax.set_ylabel("validation FDE (m)")
    _legend_below(fig)
    if health_ax is not None:
        health_ax.set_ylabel("slot diversity (solid), own-top-5 Recall (dashed)")
    for ax in (fde_ax, health_ax):
        if ax is not None:
            ax.set_xlabel("steps trained")
            ax.grid(alpha=0.3)
    _save(fig, path)
