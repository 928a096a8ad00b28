"""Faults, injected: damaged dataset files are each reported by path under the documented
rule with nothing else lost; a ladder SIGKILLed five times inside its fits finishes exactly
like an uninterrupted one, and a SIGTERMed one stops at a checkpoint it resumes from; the
service under a ten-minute soak of mixed and hostile load answers no 5xx, drops no
connection and does not grow."""

from __future__ import annotations

import contextlib
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from datamodules.config import DataConfig, LoaderConfig, SplitConfig
from datamodules.datamodule import LMDriveDataModule
from datamodules.dataset import history_frames
from datamodules.errors import EXIT_TERMINATED, DataError
from datamodules.sidecar.build import build_labels
from datamodules.sidecar.generator import LABEL_DIR, label_dir
from lit_modules.records import EVALUATION_LOG
from tests.conftest import ladder_args
from tests.support.lmdrive_fixture import labelled_dataset

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return labelled_dataset(tmp_path_factory.mktemp("faultdata"), n=10)


def _dm(root, splits: SplitConfig) -> LMDriveDataModule:
    config = DataConfig(
        root=str(root),
        splits=splits,
        image_size=(32, 24),
        loader=LoaderConfig(batch_size=4, num_workers=0),
    )
    dm = LMDriveDataModule(config)
    dm.setup("fit")
    return dm


def _keys(dm) -> set[tuple[str, int]]:
    return {(ds.routes[r.route].info.name, r.frame) for ds in dm.datasets.values() for r in ds.refs}


def test_five_corrupt_files_are_each_reported_by_path_and_nothing_else_is_lost(dataset, tmp_path):
    """A dataset delivered with four damaged records and images, then a label array damaged
    after the build: each is named by path under its rule, and only what needs it is lost."""
    split = SplitConfig(ratio=(1.0, 0.0, 0.0))
    before = _keys(_dm(dataset, split))
    root = tmp_path / "copy"
    shutil.copytree(dataset, root, ignore=shutil.ignore_patterns(LABEL_DIR, "labels_summary.json"))
    rng = random.Random(5)
    routes = rng.sample(sorted(p for p in root.iterdir() if p.is_dir()), 5)

    def pick(route: Path, folder: str, pattern: str) -> Path:
        return rng.choice(sorted((route / folder).glob(pattern)))

    jpegs = [pick(routes[0], "rgb_front", "*.jpg"), pick(routes[1], "rgb_rear", "*.jpg")]
    measurement = pick(routes[2], "measurements", "*.json")
    actors = pick(routes[3], "actors_data", "*.json")
    for path in jpegs:
        path.write_bytes(path.read_bytes()[: rng.randint(50, 400)])  # truncated
    measurement.write_text('{"speed": 3.0, "x"')
    actors.write_bytes(os.urandom(64))

    summary = build_labels(root, progress=False)
    failed = {f["route"]: f["error"] for f in summary["failed_routes"]}
    # Rule: an unreadable record leaves its route out, named with the file and the cause.
    left_out = {routes[2].name, routes[3].name}
    assert set(failed) == left_out
    assert str(measurement.relative_to(routes[2])) in failed[routes[2].name]
    assert str(actors.relative_to(routes[3])) in failed[routes[3].name]
    # Rule: an undecodable image is listed by path; only the samples that need it go.
    assert {str(p) for p in jpegs} <= set(summary["bad_images"])

    # Rule: a damaged label array is refused by path, with the command that rebuilds it.
    array = rng.choice(sorted(label_dir(routes[4]).glob("*.npy")))
    array.write_bytes(b"\x93NUMPY" + os.urandom(40))
    with pytest.raises(DataError) as info:
        _dm(root, split)
    assert str(array) in str(info.value) and "build-labels" in str(info.value)
    assert build_labels(root, progress=False)["status"].get("rebuilt") == 1

    dm = _dm(root, split)
    assert set(dm.report["routes_without_labels"]) == left_out
    after = _keys(dm)
    assert after <= before
    bad = {(p.parent.parent.name, int(p.stem)) for p in jpegs}
    needs_bad = {
        (name, t)
        for name, t in before
        if any((name, f) in bad for f in history_frames(t, dm.config.history))
    }
    assert needs_bad  # the damaged images were in use
    assert before - after == {k for k in before if k[0] in left_out} | needs_bad
    assert dm.report["splits"]["train"]["skipped_bad_images"] == len(needs_bad)


# Fits with room for five kills: 24 steps, a periodic checkpoint every 3. A step of these
# tiny models takes about 0.1 s, so kills are timed by checkpoints, not by seconds.
MID_FIT = ["--trainer.max_steps", "24", "--trainer.val_check_interval", "6"]
MID_FIT += ["--run.checkpoint_every_n_steps", "3"]
KILL_AFTER_CHECKPOINTS = (1, 2)  # new checkpoint files since the (re)start, drawn per kill
KILL_JITTER_S = 0.25  # then a random delay below about two steps


def _ladder(root: Path, out: Path, configs=("plain_wp", "ru_sidecar")) -> list[str]:
    return [sys.executable, "-m", "lit_modules.ladder", *ladder_args(root, out, configs), *MID_FIT]


def _checkpoints(out: Path) -> dict[Path, float]:
    """Every checkpoint under the ladder's runs, with its modification time."""
    found = {}
    for p in (out / "runs").glob("*/seed*/checkpoints/*.ckpt"):
        with contextlib.suppress(FileNotFoundError):  # replaced between listing and stat
            found[p] = p.stat().st_mtime_ns
    return found


@pytest.mark.slow
def test_a_ladder_killed_five_times_mid_fit_ends_like_an_uninterrupted_one(dataset, tmp_path):
    """Five SIGKILLs of the whole ladder (its fits too), each once its fits have written one
    or two new checkpoints since the ladder (re)started, a random 0-0.25 s later: so every
    kill lands inside a fit that has progress to resume, mid-step or mid-save. The reruns
    end exactly like a ladder that never stopped: every run done, each evaluated on test
    once, the same results."""
    root = tmp_path / "data"
    shutil.copytree(dataset, root)
    whole = subprocess.run(
        _ladder(root, tmp_path / "whole"), cwd=REPO, capture_output=True, text=True, timeout=900
    )
    assert whole.returncode == 0, whole.stdout[-3000:]
    seed = random.randrange(2**32)
    print(f"kill delays drawn with seed {seed}")
    rng = random.Random(seed)
    out = tmp_path / "killed"
    kills = []
    for _ in range(5):
        before = _checkpoints(out) if out.exists() else {}
        ladder = subprocess.Popen(
            _ladder(root, out),
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # its fits too: the whole process group dies
        )
        wanted = rng.choice(KILL_AFTER_CHECKPOINTS)
        deadline = time.monotonic() + 600
        while ladder.poll() is None and time.monotonic() < deadline:
            now = _checkpoints(out) if out.exists() else {}
            if sum(before.get(p) != t for p, t in now.items()) >= wanted:
                break
            time.sleep(0.02)
        assert ladder.poll() is None, (
            f"the ladder finished before kill {len(kills) + 1} (seed {seed})"
        )
        delay = rng.uniform(0.0, KILL_JITTER_S)
        time.sleep(delay)
        os.killpg(ladder.pid, signal.SIGKILL)
        ladder.wait()
        kills.append(round(delay, 2))
    assert len(kills) == 5, (seed, kills)
    resumed = [
        p for p in (out / "runs").glob("*/seed*/fit.log") if "resuming from" in p.read_text()
    ]
    assert resumed, (seed, kills)  # at least one fit continued from a checkpoint
    final = subprocess.run(
        _ladder(root, out), cwd=REPO, capture_output=True, text=True, timeout=900
    )
    assert final.returncode == 0, (seed, kills, final.stdout[-3000:])
    _same_ladders(tmp_path / "whole", out, seed)


def _same_ladders(whole: Path, out: Path, note) -> None:
    """Two ladders over plain_wp and ru_sidecar, seeds 0 1: every run done, each tested
    once, the same results (their run configs differ only in the folder they name)."""
    runs = [(c, s) for c in ("plain_wp", "ru_sidecar") for s in (0, 1)]
    assert all((out / "runs" / c / f"seed{s}" / "DONE.json").exists() for c, s in runs)
    ledger = [
        json.loads(line) for line in (out / "records" / EVALUATION_LOG).read_text().splitlines()
    ]
    tested = sorted((e["config"], e["seed"]) for e in ledger if e["split"] == "test")
    assert tested == sorted(runs), (note, ledger)
    a = json.loads((whole / "results.json").read_text())
    b = json.loads((out / "results.json").read_text())
    steps = {k: v.get("global_step") for k, v in a["meta"].pop("provenance").items()}
    assert steps == {k: v.get("global_step") for k, v in b["meta"].pop("provenance").items()}
    runs_a = {k: v.replace(str(whole), str(out)) for k, v in a["meta"].pop("run_configs").items()}
    assert runs_a == b["meta"].pop("run_configs")
    assert a == b, note


@pytest.mark.slow
def test_sigterm_to_the_ladder_stops_its_fit_at_a_checkpoint_and_the_rerun_resumes(
    dataset, tmp_path
):
    """SIGTERM to the ladder's own process only (what a scheduler or ``kill`` sends): the
    ladder passes it on to its running fits (seeds 0 and 1 side by side), each saves the
    step it stopped at; the ladder starts nothing more, evaluates nothing, skips the
    analysis and exits 143; the rerun resumes each fit from that checkpoint and finishes."""
    out = tmp_path / "ladder"
    cmd = _ladder(dataset, out, ("plain_wp",))
    ladder = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, text=True)
    runs = out / "runs" / "plain_wp"
    deadline = time.monotonic() + 600
    while not (runs / "seed0" / "checkpoints" / "step-step=3.ckpt").exists():
        assert ladder.poll() is None and time.monotonic() < deadline
        time.sleep(0.1)
    ladder.send_signal(signal.SIGTERM)
    stdout, _ = ladder.communicate(timeout=300)
    assert ladder.returncode == EXIT_TERMINATED, stdout[-3000:]
    assert "stopped by SIGTERM" in stdout and "analysis" not in stdout
    assert "stopped (resumes from its last.ckpt)" in stdout
    stopped = {}
    for run in sorted(runs.iterdir()):
        log = (run / "fit.log").read_text()
        assert "stopped by SIGTERM; " in log and not (run / "DONE.json").exists(), log[-2000:]
        if "checkpoint saved at step " in log:
            stopped[run] = int(log.split("checkpoint saved at step ")[1].split(":")[0])
            last = run / "checkpoints" / "last.ckpt"
            assert torch.load(last, weights_only=True)["global_step"] == stopped[run]
    assert runs / "seed0" in stopped and 3 <= stopped[runs / "seed0"] < 24
    assert not list((out / "records").glob("*.parquet"))  # nothing was evaluated
    final = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert final.returncode == 0, final.stdout[-3000:]
    for run in stopped:
        resumed = (run / "fit.log").read_text()
        assert f"resuming from {run / 'checkpoints' / 'last.ckpt'}" in resumed
        assert (run / "DONE.json").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


SOAK_S = float(os.environ.get("RU_SIDECAR_SOAK_S", "600"))  # CI soaks the full 10 minutes


@pytest.mark.slow
def test_a_soak_of_mixed_and_hostile_load_gets_no_5xx_and_the_server_does_not_grow(ladder):
    """Ten minutes at 16 clients (``RU_SIDECAR_SOAK_S`` to shorten it locally) against the
    real server process: valid JSON and multipart requests mixed with every hostile kind
    (decompression bomb, GIF, booleans for numbers, an extra part, bodies over the limit,
    broken base64 and JSON...). No 5xx, no dropped connection, every request answered the
    documented status, and the server's resident memory grows by at most 2 % after the
    warm-up: the median of the last third of its samples against the first third's, since
    one reading swings by ±1 % under load with no trend (measured over nine minutes)."""
    import httpx

    from app.loadtest import HOSTILE, run_load

    _, out, rc = ladder
    assert rc == 0
    ckpt = out / "runs" / "ru_sidecar" / "seed0" / "checkpoints" / "best.ckpt"
    port = _free_port()
    serve = ["-m", "app", "--checkpoint", str(ckpt), "--port", str(port), "--max-body-mb", "1"]
    server = subprocess.Popen(
        [sys.executable, *serve],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(300):
            try:
                if httpx.get(f"{url}/healthz").status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.1)
        report = run_load(
            url,
            seconds=SOAK_S,
            concurrency=16,
            invalid=0.25,
            pid=server.pid,
            warmup_s=60,
            max_body_bytes=2**20,
        )
    finally:
        server.terminate()
        server.wait(timeout=30)
    summary = report.summary()
    print(json.dumps(summary))
    assert report.server_errors == 0 and report.dropped == 0, summary
    assert report.unexpected == 0, summary
    assert set(summary["kinds"]) == {*HOSTILE, "json", "multipart"}, summary
    assert summary["kinds"]["multipart"] > 10 and summary["statuses"]["413"] > 0, summary
    assert len(report.rss_samples) >= 3 and report.rss_growth <= 1.02, summary
