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


LADDER_CONFIGS = ["plain_wp", "ru_sidecar", "shuffled_teacher", "const_vel"]
# Small models and data settings for end-to-end runs on the hand-made datasets.
FIT_SMALL = [
    "--model.config.planner.hidden",
    "32",
    "--model.config.planner.layers",
    "1",
    "--model.config.planner.heads",
    "2",
    "--data.image_size",
    "[64, 48]",
    "--data.num_workers",
    "0",
    "--data.batch_size",
    "4",
    "--data.split_ratio",
    "[0.6, 0.2, 0.2]",
    "--data.generate_preset",
    "null",
    "--data.sample_interval",
    "3",
    "--data.eval_sample_interval",
    "3",
    "--trainer.enable_progress_bar",
    "false",
    "--trainer.log_every_n_steps",
    "1",
]
LADDER_FIT = [
    *FIT_SMALL,
    "--trainer.max_steps",
    "3",
    "--trainer.val_check_interval",
    "3",
    "--run.subset_val_every_n_steps",
    "0",
]


def ladder_args(root, out, configs=LADDER_CONFIGS) -> list[str]:
    """The small ladder's command line: ``configs`` x seeds 0 1, few steps each."""
    return [
        "--configs",
        *configs,
        "--seeds",
        "0",
        "1",
        "--data",
        str(root),
        "--out",
        str(out),
        "--",
        *LADDER_FIT,
    ]


def run_ladder(root, out) -> int:
    from lit_modules.ladder import main

    return main(ladder_args(root, out))


@pytest.fixture(scope="session")
def ladder(tmp_path_factory):
    """A small ladder run (4 configs x 2 seeds, 3 steps each) on a hand-made dataset."""
    from tests.lmdrive_fixture import labelled_dataset

    root = labelled_dataset(tmp_path_factory.mktemp("ladderdata"), n=10)
    out = tmp_path_factory.mktemp("ladder")
    return root, out, run_ladder(root, out)
