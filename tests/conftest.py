"""Shared fixtures (a hermetic town cache, one ``tiny`` dataset per test session, the small
ladder) and the test tiers: every test is marked ``unit``, ``integration`` or ``system``
from what it needs (tests/README.md)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent

# What puts a test in a tier: the whole small ladder, a cluster, several processes or a
# browser (system); a generated or hand-made dataset, a simulated town or route
# (integration); nothing of the kind (unit). Files are named by their path under tests/.
SYSTEM_FILES = {"lit_modules/test_ddp.py", "datamodules/test_ray.py", "project/test_faults.py"}
SYSTEM_FIXTURES = {"ladder", "local_ray"}
INTEGRATION_FIXTURES = {
    "tiny_dataset",
    "tiny_route",
    "tiny_route_path",
    "dense_tiny",
    "dataset",
    "scored_route",
    "grid_town",
    "empty_town",
    "grid_net",
    "records",
    "pretrained",
    "small_disk",
}


# Tests that need no fixture of that kind but start processes, SUMO, a GL context or a
# training loop of their own.
SYSTEM_TESTS = {
    "test_two_process_ddp_equals_one_process",
    "test_a_second_command_on_a_dataset_waits_for_the_first_and_names_it",
}
INTEGRATION_FILES = {
    "datamodules/sim/test_sim_errors.py",
    "lit_modules/drive/test_drive.py",
    "project/test_published_results.py",
    "datamodules/test_inspect_and_labels_cli.py",
}
INTEGRATION_TESTS = {
    "test_a_few_steps_drive_the_waypoint_loss_down",
    "test_left_and_right_turns_end_at_plus_and_minus_y",  # real SUMO turns
}


def file_under_tests(item) -> str:
    """The test's file by its path under tests/ (``lit_modules/test_ddp.py``)."""
    path = Path(item.path).resolve()
    return path.relative_to(TESTS).as_posix() if path.is_relative_to(TESTS) else path.name


def tier(item) -> str:
    names = set(getattr(item, "fixturenames", ()))
    test, file = item.name.split("[")[0], file_under_tests(item)
    if file in SYSTEM_FILES or names & SYSTEM_FIXTURES or test in SYSTEM_TESTS:
        return "system"
    if names & INTEGRATION_FIXTURES or file in INTEGRATION_FILES:
        return "integration"
    return "integration" if test in INTEGRATION_TESTS else "unit"


def pytest_collection_modifyitems(config, items) -> None:
    missing = sorted(f for f in SYSTEM_FILES | INTEGRATION_FILES if not (TESTS / f).is_file())
    if missing:
        raise pytest.UsageError(f"tests/conftest.py names test files that do not exist: {missing}")
    for item in items:
        item.add_marker(tier(item))


_STATUS = pytest.StashKey[str | None]()


def _checkout_status() -> str | None:
    """``git status --porcelain`` of the checkout the tests run from (None outside git)."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    run = subprocess.run(
        ["git", "-C", str(root), "status", "--porcelain"], capture_output=True, text=True
    )
    return run.stdout if run.returncode == 0 else None


def pytest_sessionstart(session) -> None:
    session.config.stash[_STATUS] = _checkout_status()


def pytest_sessionfinish(session, exitstatus) -> None:
    """The suite leaves the checkout as it found it: a file a test writes into it would mark
    every artifact made from the checkout afterwards (and those of tests still running)
    ``+dirty``."""
    before, after = session.config.stash.get(_STATUS, None), _checkout_status()
    if before is not None and after is not None and after != before:
        new = sorted(set(after.splitlines()) - set(before.splitlines()))
        print(f"\nerror: the tests changed the checkout: {new}", flush=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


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
    "--data.config.image_size",
    "[64, 48]",
    "--data.config.loader.num_workers",
    "0",
    "--data.config.loader.batch_size",
    "4",
    "--data.config.splits.ratio",
    "[0.6, 0.2, 0.2]",
    "--data.config.generate_preset",
    "null",
    "--data.config.sample_interval",
    "3",
    "--data.config.eval_sample_interval",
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
    from tests.support.lmdrive_fixture import labelled_dataset

    root = labelled_dataset(tmp_path_factory.mktemp("ladderdata"), n=10)
    out = tmp_path_factory.mktemp("ladder")
    return root, out, run_ladder(root, out)
