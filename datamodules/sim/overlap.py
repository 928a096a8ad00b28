"""Route fingerprints: which simulator routes two datasets share.

A route is its town and the ego's edge sequence (``meta.json``: ``town``,
``ego_route_edges``); traffic, weather and start position do not make another route. Data
used to pretrain an encoder must share no route with a dataset whose splits must stay
unseen (the benchmark), so generation can re-draw such routes and pretraining refuses
them.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path

from datamodules.errors import DataError

META_FILE = "meta.json"


def route_fingerprint(meta: dict, source: Path | str | None = None) -> str:
    """``town:sha256(edges)[:16]`` of one route's ``meta.json`` contents."""
    try:
        town = str(meta["town"])
        edges = [str(e) for e in meta["ego_route_edges"]]
    except (KeyError, TypeError):
        raise DataError(
            "meta.json lacks town or ego_route_edges",
            "regenerate the route with python -m datamodules.sim generate",
            source,
        ) from None
    digest = hashlib.sha256("\n".join(edges).encode()).hexdigest()[:16]
    return f"{town}:{digest}"


def read_fingerprint(route: Path) -> str:
    path = Path(route) / META_FILE
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataError(
            "meta.json is missing: not a simulator route",
            "pass routes of the embedded simulator",
            path,
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(
            f"malformed JSON ({exc})", "restore or regenerate the route", path
        ) from None
    return route_fingerprint(meta, path)


def simulator_routes(root: Path) -> list[Path]:
    """The complete simulator routes of a dataset root (folders holding ``meta.json``)."""
    root = Path(root)
    if not root.is_dir():
        raise DataError("dataset root does not exist", "pass the folder of the routes", root)
    return sorted(
        p.parent for p in root.glob(f"*/{META_FILE}") if not p.parent.name.startswith(".")
    )


def dataset_fingerprints(root: Path) -> dict[str, list[str]]:
    """Fingerprint -> the route folders holding it, over a dataset root."""
    routes = simulator_routes(root)
    if not routes:
        raise DataError(
            "holds no simulator routes (no */meta.json)",
            "pass the root of a dataset written by python -m datamodules.sim generate",
            root,
        )
    out: dict[str, list[str]] = {}
    for route in routes:
        out.setdefault(read_fingerprint(route), []).append(route.name)
    return out


def excluded_fingerprints(roots: Iterable[Path]) -> dict[str, str]:
    """Fingerprint -> ``root/route`` over every excluded dataset."""
    out: dict[str, str] = {}
    for root in roots:
        for fp, names in dataset_fingerprints(root).items():
            out.setdefault(fp, f"{Path(root)}/{names[0]}")
    return out


def overlapping(routes: dict[str, str], excluded: dict[str, str]) -> list[tuple[str, str]]:
    """``(route, excluded route)`` pairs sharing a fingerprint; ``routes`` maps route names
    to fingerprints."""
    return sorted((name, excluded[fp]) for name, fp in routes.items() if fp in excluded)


def describe(pairs: list[tuple[str, str]], limit: int = 10) -> str:
    shown = "; ".join(f"{a} = {b}" for a, b in pairs[:limit])
    more = f" and {len(pairs) - limit} more" if len(pairs) > limit else ""
    return f"{len(pairs)} route(s) also in an excluded dataset: {shown}{more}"
