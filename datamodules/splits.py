"""Route-disjoint train/val/test splits: by route (the paper's protocol), or holding out
whole towns or weathers (LMDrive's own practice)."""

from __future__ import annotations

import random
from typing import TYPE_CHECKING

from datamodules.errors import DataError
from datamodules.lmdrive.reader import RouteInfo

if TYPE_CHECKING:
    from datamodules.config import SplitConfig

# The paper's 9,417 / 1,494 / 1,494 routes.
PAPER_RATIO = (9417 / 12405, 1494 / 12405, 1494 / 12405)
SPLITS = ("train", "val", "test")
SPLIT_MODES = ("route", "town", "weather")


def split_routes(routes: list[RouteInfo], spec: SplitConfig) -> dict[str, list[RouteInfo]]:
    """Assign every route to exactly one split; refuse a split left without routes."""
    routes = sorted(routes, key=lambda r: r.name)
    if spec.mode == "route":
        order = list(routes)
        random.Random(spec.seed).shuffle(order)
        total = sum(spec.ratio)
        n = len(order)
        n_val = round(n * spec.ratio[1] / total)
        n_test = round(n * spec.ratio[2] / total)
        n_train = n - n_val - n_test
        out = {
            "train": order[:n_train],
            "val": order[n_train : n_train + n_val],
            "test": order[n_train + n_val :],
        }
    else:
        key = (lambda r: r.town) if spec.mode == "town" else (lambda r: r.weather)
        val = {holdout_key(v, spec.mode) for v in spec.val_holdout}
        test = {holdout_key(v, spec.mode) for v in spec.test_holdout}
        out = {
            "train": [r for r in routes if key(r) not in val | test],
            "val": [r for r in routes if key(r) in val],
            "test": [r for r in routes if key(r) in test],
        }
        for s in out:
            out[s].sort(key=lambda r: r.name)
    for name, members in out.items():
        ratio = spec.ratio if spec.mode == "route" else None
        if spec.mode == "route" and ratio[SPLITS.index(name)] == 0:
            continue
        if not members:
            raise DataError(
                f"the {name} split has no routes ({len(routes)} routes, mode {spec.mode}"
                + (
                    f", ratio {tuple(round(x, 3) for x in spec.ratio)})"
                    if spec.mode == "route"
                    else ")"
                ),
                "use more routes, another ratio, or other held-out towns/weathers",
            )
    return out


def holdout_key(value, mode: str):
    """A held-out town (``town03``, from ``3`` too) or weather id as the routes carry it;
    ``ValueError`` when it is neither."""
    if mode == "weather":
        return int(value)
    text = str(value).lower()
    return text if text.startswith("town") else f"town{int(text):02d}"
