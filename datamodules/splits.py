"""Route-disjoint train/val/test splits: by route (the paper's protocol), or holding out
whole towns or weathers (LMDrive's own practice)."""

from __future__ import annotations

import random
from dataclasses import dataclass

from datamodules.errors import DataError
from datamodules.lmdrive.reader import RouteInfo

# The paper's 9,417 / 1,494 / 1,494 routes.
PAPER_RATIO = (9417 / 12405, 1494 / 12405, 1494 / 12405)
SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class SplitSpec:
    """How routes are assigned to splits.

    ``mode="route"`` shuffles routes with ``seed`` and cuts them by ``ratio``;
    ``mode="town"`` / ``"weather"`` puts the routes of ``val_holdout`` / ``test_holdout``
    (town ids such as ``town03``, or weather ids) in val / test and the rest in train.
    """

    mode: str = "route"
    ratio: tuple[float, float, float] = PAPER_RATIO
    seed: int = 0
    val_holdout: tuple = ()
    test_holdout: tuple = ()

    def __post_init__(self) -> None:
        if self.mode not in ("route", "town", "weather"):
            raise DataError(
                f"unknown split mode {self.mode!r}", "use split_mode route, town or weather"
            )
        if self.mode == "route":
            if len(self.ratio) != 3 or min(self.ratio) < 0 or sum(self.ratio) <= 0:
                raise DataError(
                    f"split ratio {self.ratio} is not three non-negative numbers",
                    "pass e.g. [0.76, 0.12, 0.12]",
                )
        elif not self.val_holdout or not self.test_holdout:
            raise DataError(
                f"split mode {self.mode} needs val_holdout and test_holdout",
                "name the held-out towns (e.g. town03) or weather ids for val and for test",
            )


def split_routes(routes: list[RouteInfo], spec: SplitSpec) -> dict[str, list[RouteInfo]]:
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
        val = {_norm(v, spec.mode) for v in spec.val_holdout}
        test = {_norm(v, spec.mode) for v in spec.test_holdout}
        if val & test:
            raise DataError(
                f"{sorted(val & test)} held out for both val and test",
                "hold each out for one split only",
            )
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


def _norm(value, mode: str):
    if mode == "weather":
        return int(value)
    text = str(value).lower()
    return text if text.startswith("town") else f"town{int(text):02d}"
