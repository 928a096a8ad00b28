"""Faults, injected: damaged dataset files are each reported by path under the documented
rule with nothing else lost; a ladder SIGKILLed at random points finishes exactly like an
uninterrupted one; the service under a minute of mixed load answers no 5xx, drops no
connection and does not grow."""

from __future__ import annotations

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

from datamodules.datamodule import LMDriveDataModule
from datamodules.dataset import history_frames
from datamodules.errors import DataError
from datamodules.sidecar.build import build_labels
from datamodules.sidecar.generator import LABEL_DIR, label_dir
from lit_modules.records import EVALUATION_LOG
from tests.conftest import ladder_args
from tests.lmdrive_fixture import labelled_dataset

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return labelled_dataset(tmp_path_factory.mktemp("faultdata"), n=10)


def _dm(root, **kw) -> LMDriveDataModule:
    dm = LMDriveDataModule(root=str(root), num_workers=0, batch_size=4, image_size=(32, 24), **kw)
    dm.setup("fit")
    return dm


def _keys(dm) -> set[tuple[str, int]]:
    return {(ds.routes[r.route].info.name, r.frame) for ds in dm.datasets.values() for r in ds.refs}


def test_five_corrupt_files_are_each_reported_by_path_and_nothing_else_is_lost(dataset, tmp_path):
    """A dataset delivered with four damaged records and images, then a label array damaged
    after the build: each is named by path under its rule, and only what needs it is lost."""
    split = {"split_ratio": (1.0, 0.0, 0.0)}
    before = _keys(_dm(dataset, **split))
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
        _dm(root, **split)
    assert str(array) in str(info.value) and "build-labels" in str(info.value)
    assert build_labels(root, progress=False)["status"].get("rebuilt") == 1

    dm = _dm(root, **split)
    assert set(dm.report["routes_without_labels"]) == left_out
    after = _keys(dm)
    assert after <= before
    bad = {(p.parent.parent.name, int(p.stem)) for p in jpegs}
    needs_bad = {
        (name, t)
        for name, t in before
        if any((name, f) in bad for f in history_frames(t, dm.history))
    }
    assert needs_bad  # the damaged images were in use
    assert before - after == {k for k in before if k[0] in left_out} | needs_bad
    assert dm.report["splits"]["train"]["skipped_bad_images"] == len(needs_bad)


def _ladder(root: Path, out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "lit_modules.ladder",
        *ladder_args(root, out, ("plain_wp", "ru_sidecar")),
    ]


@pytest.mark.slow
def test_a_ladder_killed_at_five_random_points_ends_like_an_uninterrupted_one(dataset, tmp_path):
    root = tmp_path / "data"
    shutil.copytree(dataset, root)
    t0 = time.perf_counter()
    whole = subprocess.run(
        _ladder(root, tmp_path / "whole"), cwd=REPO, capture_output=True, text=True, timeout=900
    )
    assert whole.returncode == 0, whole.stdout[-3000:]
    duration = time.perf_counter() - t0
    seed = random.randrange(2**32)
    rng = random.Random(seed)
    out = tmp_path / "killed"
    kills = []
    for _ in range(5):
        at = rng.uniform(0.1, 0.6) * duration
        ladder = subprocess.Popen(
            _ladder(root, out),
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # its fits too: the whole process group dies
        )
        try:
            ladder.wait(timeout=at)
        except subprocess.TimeoutExpired:
            os.killpg(ladder.pid, signal.SIGKILL)
            ladder.wait()
            kills.append(round(at, 1))
    assert kills, f"the ladder always finished first (seed {seed})"
    final = subprocess.run(
        _ladder(root, out), cwd=REPO, capture_output=True, text=True, timeout=900
    )
    assert final.returncode == 0, (seed, kills, final.stdout[-3000:])
    runs = [(c, s) for c in ("plain_wp", "ru_sidecar") for s in (0, 1)]
    assert all((out / "runs" / c / f"seed{s}" / "DONE.json").exists() for c, s in runs)
    ledger = [
        json.loads(line) for line in (out / "records" / EVALUATION_LOG).read_text().splitlines()
    ]
    tested = sorted((e["config"], e["seed"]) for e in ledger if e["split"] == "test")
    assert tested == sorted(runs), (seed, kills, ledger)
    a = json.loads((tmp_path / "whole" / "results.json").read_text())
    b = json.loads((out / "results.json").read_text())
    steps = {k: v.get("global_step") for k, v in a["meta"].pop("provenance").items()}
    assert steps == {k: v.get("global_step") for k, v in b["meta"].pop("provenance").items()}
    # The run configs differ only in the output folder they name.
    whole_dir, killed_dir = str(tmp_path / "whole"), str(out)
    runs_a = {k: v.replace(whole_dir, killed_dir) for k, v in a["meta"].pop("run_configs").items()}
    assert runs_a == b["meta"].pop("run_configs")
    assert a == b, (seed, kills)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_minute_of_mixed_load_gets_no_5xx_and_the_server_does_not_grow(ladder):
    import httpx

    from app.loadtest import run_load

    _, out, rc = ladder
    assert rc == 0
    ckpt = out / "runs" / "ru_sidecar" / "seed0" / "checkpoints" / "best.ckpt"
    port = _free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "app", "--checkpoint", str(ckpt), "--port", str(port)],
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
        report = run_load(url, seconds=60, concurrency=16, invalid=0.25, pid=server.pid)
    finally:
        server.terminate()
        server.wait(timeout=30)
    summary = report.summary()
    print(json.dumps(summary))
    assert report.server_errors == 0 and report.dropped == 0, summary
    assert report.unexpected == 0, summary
    assert summary["statuses"]["200"] > 100 and summary["statuses"].get("422", 0) > 10
    assert report.rss_after <= 1.10 * report.rss_before, summary
