"""The model-resolution frame cache: same pixels as decoding, keyed, resumable, atomic, and
every bad frame named by path."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from datamodules.config import DataConfig, LoaderConfig, SplitConfig
from datamodules.datamodule import LMDriveDataModule
from datamodules.errors import DataError
from datamodules.frame_cache import store
from datamodules.frame_cache.build import build_frame_cache
from datamodules.frame_cache.store import CacheKey, RouteFrames, cache_dir, cache_status
from datamodules.lmdrive.reader import Route, list_routes
from tests.support.lmdrive_fixture import labelled_dataset, mixed_route, write_route

SIZE = (32, 24)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return labelled_dataset(tmp_path_factory.mktemp("cachedata"), n=10)


SMALL = DataConfig(
    image_size=SIZE,
    splits=SplitConfig(ratio=(0.6, 0.2, 0.2)),
    loader=LoaderConfig(batch_size=4, num_workers=0),
)


def _dm(root, changes: dict | None = None) -> LMDriveDataModule:
    """The DataModule of ``SMALL`` on ``root`` with ``changes`` (dotted field paths)."""
    return LMDriveDataModule(SMALL.replaced({"root": str(root), **(changes or {})}))


def _ready(root, changes: dict | None = None) -> LMDriveDataModule:
    dm = _dm(root, {"cache.enabled": True, **(changes or {})})
    dm.prepare_data()
    dm.setup("fit")
    return dm


def test_cached_batches_equal_decoded_batches(dataset, tmp_path):
    plain = _dm(dataset)
    plain.setup("fit")
    cached = _ready(dataset, {"cache.dir": str(tmp_path / "cache")})
    assert not list(dataset.glob("*/frame_cache"))  # --cache-dir keeps the routes untouched
    for a, b in zip(plain.train_dataloader(), cached.train_dataloader(), strict=True):
        assert a["meta"]["sample_id"] == b["meta"]["sample_id"]
        assert torch.equal(a["inputs"]["images"], b["inputs"]["images"])
        assert b["inputs"]["images"].shape[-2:] == (SIZE[1], SIZE[0])
    one, other = plain.datasets["val"][2], cached.datasets["val"][2]
    assert torch.equal(one["inputs"]["images"], other["inputs"]["images"])


def test_rgb_full_routes_cache_the_same_pixels(tmp_path):
    views = write_route(tmp_path / "a", "routes_town01_short_w0_x", mixed_route(1))
    full = write_route(tmp_path / "b", "routes_town01_short_w0_x", mixed_route(1), full=True)
    key = CacheKey(SIZE, ("rear", "front"))
    for path in (views, full):
        store.build_route_cache(Route(list_routes(path.parent)[0]), key)
    a = np.load(cache_dir(views, key) / store.FRAMES)
    b = np.load(cache_dir(full, key) / store.FRAMES)
    assert a.shape == (45, 2, SIZE[1], SIZE[0], 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    # The views are stored in the key's order: rear first.
    rear = store.frame_views_at(Route(list_routes(views.parent)[0]), 7, ("rear",), SIZE)
    assert np.array_equal(a[7, 0], rear[0])


def test_missing_stale_and_foreign_caches(dataset, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(dataset, root)
    with pytest.raises(DataError, match="frame cache is not usable: 10 missing") as info:
        _dm(root, {"cache.enabled": True}).setup("fit")
    assert f"python -m datamodules cache {root} --image-size 32x24" in str(info.value)
    key = CacheKey(SIZE)
    first = build_frame_cache(root, key, progress=False)
    assert first["status"] == {"built": 10} and first["frames_cached"] == 450
    assert first["bytes_cached"] == 450 * 4 * 32 * 24 * 3
    again = build_frame_cache(root, key, progress=False)
    assert again["status"] == {"skipped": 10}
    routes = [Route(i) for i in list_routes(root)]
    header = cache_dir(routes[0].path, key) / store.HEADER
    header.write_text(json.dumps({**json.loads(header.read_text()), "key_hash": "0" * 16}))
    other = cache_dir(routes[1].path, key) / store.HEADER
    other.write_text(json.dumps({**json.loads(other.read_text()), "fingerprint": "f" * 16}))
    assert [cache_status(r, key) for r in routes[:3]] == ["stale", "foreign", "ok"]
    with pytest.raises(DataError, match=r"1 foreign .*; 1 stale"):
        _dm(root, {"cache.enabled": True}).setup("fit")
    # The DataModule rebuilds what is not up to date, and only that, on demand.
    _ready(root)
    assert [cache_status(r, key) for r in routes[:3]] == ["ok"] * 3
    # Another size or view set is another cache beside it.
    assert cache_status(routes[0], CacheKey((16, 12))) == "missing"
    assert CacheKey(SIZE, ("front",)).name == "32x24_v0" and key.name == "32x24_v0123"
    assert CacheKey(SIZE).hash != CacheKey(SIZE, resize="nearest").hash


def test_bad_frames_are_named_and_their_samples_left_out(dataset, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(dataset, root)
    route = sorted(p for p in root.iterdir() if p.is_dir())[2]
    # Markers intact, content garbage: passes the label build's check, fails to decode.
    garbled = route / "rgb_front" / "0035.jpg"
    data = bytearray(garbled.read_bytes())
    data[20:-2] = b"\x00" * (len(data) - 22)
    garbled.write_bytes(bytes(data))
    summary = build_frame_cache(root, CacheKey(SIZE), progress=False)
    assert summary["bad_images"] == [str(garbled)]
    frames = RouteFrames(cache_dir(route, CacheKey(SIZE)))
    assert not frames.frame_ok[35] and frames.frame_ok.sum() == 44
    assert not frames.frames[35].any()
    dm = _ready(root, {"splits.ratio": (1.0, 0.0, 0.0)})
    ds = dm.datasets["train"]
    # Frame 35 is the current or a history frame of samples 35, 40 and 45; of these only 35
    # is a sample of the 45-frame route (40 has no valid waypoint left).
    assert dm.report["splits"]["train"]["skipped_bad_images"] == 1
    assert not any(r.frame == 35 and ds.routes[r.route].path == route for r in ds.refs)
    assert any(r.frame == 30 and ds.routes[r.route].path == route for r in ds.refs)
    for i in range(len(ds)):  # everything else loads
        ds[i]


def test_an_interrupted_build_leaves_nothing_behind(dataset, tmp_path, monkeypatch):
    route = Route(list_routes(dataset)[0])
    calls = {"n": 0}
    real = store.frame_views_at

    def dies_on_the_fifth_frame(*args):
        calls["n"] += 1
        if calls["n"] == 5:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(store, "frame_views_at", dies_on_the_fifth_frame)
    with pytest.raises(KeyboardInterrupt):
        store.build_route_cache(route, CacheKey(SIZE), tmp_path)
    assert list(tmp_path.rglob("*")) == [tmp_path / route.info.name]
    assert cache_status(route, CacheKey(SIZE), tmp_path) == "missing"


def test_cache_cli(dataset, tmp_path):
    out = tmp_path / "cache"
    cmd = [sys.executable, "-m", "datamodules", "cache", str(dataset), "--image-size", "16x12"]
    cmd += ["--views", "front", "rear", "--cache-dir", str(out), "--workers", "2", "--quiet"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "frame_cache_16x12_v03.json").read_text())
    assert summary["status"] == {"built": 10} and summary["views"] == ["front", "rear"]
    assert '"frames_cached": 450' in proc.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "datamodules", "cache", str(dataset), "--image-size", "16by12"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "expected WxH" in bad.stderr


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MB tmpfs (root only; skipped where it cannot be mounted)."""
    mount = tmp_path / "small"
    mount.mkdir()
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mount)], capture_output=True
    )
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=True)


def test_a_full_disk_names_the_file_and_the_space_and_keeps_the_earlier_cache(tmp_path, small_disk):
    """The cache built onto a disk too small for it: each route that does not fit fails
    with the path and the space it needs (not a SIGBUS), nothing temporary is left, and the
    cache already there is untouched."""
    root = labelled_dataset(tmp_path / "data", n=3)
    small = CacheKey(image_size=(16, 12))
    assert build_frame_cache(root, small, cache_root=small_disk, progress=False)["status"] == {
        "built": 3
    }
    before = {p: p.read_bytes() for p in small_disk.rglob("*") if p.is_file()}
    cmd = [sys.executable, "-m", "datamodules", "cache", str(root), "--image-size", "64x48"]
    run = subprocess.run(
        [*cmd, "--cache-dir", str(small_disk)], capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 1, run.stderr[-2000:]
    summary = json.loads(run.stdout)
    assert summary["status"].get("failed", 0) >= 1
    big = CacheKey(image_size=(64, 48))
    for failed in summary["failed_routes"]:
        shard = cache_dir(root / failed["route"], big, small_disk) / store.FRAMES
        assert failed["error"].startswith(f"{shard}: no space left on its disk: it needs ")
        assert "MB are free" in failed["error"] and "fix: " in failed["error"]
        assert not shard.parent.exists()
    assert not [p for p in small_disk.rglob(".*") if p.name != ".ru-sidecar.lock"]
    assert all(p.read_bytes() == data for p, data in before.items())
