"""Shared fixtures: a hermetic town cache and one ``tiny`` dataset per test session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session", autouse=True)
def town_cache(tmp_path_factory) -> Path:
    cache = tmp_path_factory.mktemp("town-cache")
    os.environ["RU_SIDECAR_CACHE"] = str(cache)
    return cache


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory, town_cache) -> tuple[Path, dict]:
    """The ``tiny`` preset generated once (seed 0, one worker)."""
    from datamodules.sim.generate import generate
    from datamodules.sim.presets import get_preset

    out = tmp_path_factory.mktemp("tiny")
    summary = generate(out, get_preset("tiny"), seed=0, workers=1, progress=False)
    return out, summary
