"""The DataModule: route-disjoint splits, the batch contract, teacher targets, bad input."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from datamodules.config import DataConfig, LabelConfig, LoaderConfig, SplitConfig, TeacherConfig
from datamodules.constants import T
from datamodules.datamodule import LMDriveDataModule
from datamodules.errors import ConfigError, DataError
from datamodules.samples import INPUT_KEYS, SIDECAR_KEYS, TARGET_KEYS
from datamodules.sidecar.build import build_labels
from tests.support.lmdrive_fixture import labelled_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return labelled_dataset(tmp_path_factory.mktemp("lmdrive"))


SMALL = DataConfig(
    image_size=(32, 24),
    splits=SplitConfig(ratio=(0.6, 0.2, 0.2)),
    loader=LoaderConfig(batch_size=4, num_workers=0),
)


def _dm(root, changes: dict | None = None) -> LMDriveDataModule:
    """The DataModule of ``SMALL`` on ``root`` with ``changes`` (dotted field paths), set up."""
    dm = LMDriveDataModule(SMALL.replaced({"root": str(root), **(changes or {})}))
    dm.setup("fit")
    return dm


def _split_routes(dm) -> dict[str, set[str]]:
    return {s: {r.info.name for r in ds.routes} for s, ds in dm.datasets.items()}


def test_splits_are_route_disjoint_and_seeded(dataset):
    a = _split_routes(_dm(dataset, {"splits.seed": 1}))
    assert {k: len(v) for k, v in a.items()} == {"train": 9, "val": 3, "test": 3}
    assert (
        not (a["train"] & a["val"]) and not (a["train"] & a["test"]) and not (a["val"] & a["test"])
    )
    assert len(a["train"] | a["val"] | a["test"]) == 15
    assert _split_routes(_dm(dataset, {"splits.seed": 1})) == a
    assert _split_routes(_dm(dataset, {"splits.seed": 2})) != a


def test_town_and_weather_held_out(dataset):
    dm = _dm(
        dataset,
        {"splits.mode": "town", "splits.val_holdout": ["town02"], "splits.test_holdout": ["05"]},
    )
    towns = {s: {r.info.town for r in ds.routes} for s, ds in dm.datasets.items()}
    assert towns == {"train": {"town01", "town03", "town04"}, "val": {"town02"}, "test": {"town05"}}
    dm = _dm(
        dataset, {"splits.mode": "weather", "splits.val_holdout": [1], "splits.test_holdout": [3]}
    )
    weathers = {s: {r.info.weather for r in ds.routes} for s, ds in dm.datasets.items()}
    assert weathers == {"train": {0, 2}, "val": {1}, "test": {3}}


def test_batch_contract_and_inputs_carry_no_sidecar(dataset):
    dm = _dm(dataset)
    batch = next(iter(dm.train_dataloader()))
    assert set(batch) == {"inputs", "targets", "sidecar", "meta"}
    assert tuple(batch["inputs"]) == INPUT_KEYS
    assert not set(batch["inputs"]) & (set(SIDECAR_KEYS) | set(TARGET_KEYS) | {"teacher_waypoints"})
    assert tuple(batch["targets"]) == TARGET_KEYS and tuple(batch["sidecar"]) == SIDECAR_KEYS
    b = 4
    assert (
        batch["inputs"]["images"].shape == (b, 3, 4, 3, 24, 32)
        and batch["inputs"]["images"].dtype == torch.uint8
    )
    assert (
        batch["inputs"]["ego"].shape == (b, 3) and batch["inputs"]["command"].dtype == torch.int64
    )
    assert batch["targets"]["waypoints"].shape == (b, T, 2)
    assert batch["sidecar"]["actors"].shape == (b, 64, 10) and batch["sidecar"][
        "selected"
    ].shape == (b, 5)
    assert batch["sidecar"]["actor_future"].shape == (b, 64, 6, 6)
    assert batch["sidecar"]["actor_mask"].sum(1).tolist() == [2] * b
    assert set(batch["meta"]) == {"sample_id", "route_id", "town", "weather", "frame"}
    # The batched fast path (decoding into one buffer) equals per-sample assembly.
    ds = dm.datasets["train"]
    fast = ds.__getitems__([0, 5])
    for j, i in enumerate((0, 5)):
        one = ds[i]
        assert torch.equal(fast["inputs"]["images"][j], one["inputs"]["images"])
        for group in ("targets", "sidecar"):
            for key, value in one[group].items():
                assert torch.equal(fast[group][key][j], value), (group, key)
    # Evaluation batches: only samples whose final waypoint is valid.
    for vb in dm.val_dataloader():
        assert vb["targets"]["waypoint_mask"][:, -1].all()


def test_sample_interval_history_and_order(dataset):
    dm = _dm(dataset, {"sample_interval": 4})
    frames = sorted({ref.frame for ref in dm.datasets["train"].refs})
    assert frames[0] == 10 and all((f - 10) % 4 == 0 for f in frames)
    ids = lambda d: next(iter(d.train_dataloader()))["meta"]["sample_id"]  # noqa: E731
    assert ids(_dm(dataset, {"seed": 5})) == ids(_dm(dataset, {"seed": 5}))
    assert ids(_dm(dataset, {"seed": 5})) != ids(_dm(dataset, {"seed": 6}))
    sub = _dm(dataset, {"subset_val_size": 7}).subset_val_dataloader()
    assert len(sub.dataset) == 7


def _teacher(dataset, tmp_path):
    dm = _dm(dataset)
    ds = dm.datasets["train"]
    ids = [ds.sample_id(i) for i in range(len(ds))]
    wps = {s: np.full((T, 2), float(i), np.float32) for i, s in enumerate(ids)}
    path = tmp_path / "teacher.parquet"
    pq.write_table(
        pa.table({"sample_id": ids, "waypoints": [w.reshape(-1).tolist() for w in wps.values()]}),
        path,
    )
    return path, wps


def test_teacher_valid_and_shuffled(dataset, tmp_path):
    path, wps = _teacher(dataset, tmp_path)
    dm = _dm(dataset, {"teacher.mode": "valid", "teacher.file": str(path)})
    ds = dm.datasets["train"]
    for i in range(0, len(ds), 17):
        s = ds[i]
        np.testing.assert_array_equal(
            s["teacher"]["teacher_waypoints"].numpy(), wps[s["meta"]["sample_id"]]
        )
    shuffled = (
        _dm(dataset, {"teacher.mode": "shuffled", "teacher.file": str(path)})
        .datasets["train"]
        .teacher
    )
    got = [float(shuffled[s][0, 0]) for s in wps]
    own = [float(w[0, 0]) for w in wps.values()]
    assert sorted(got) == sorted(own) and all(g != o for g, o in zip(got, own, strict=True))
    again = (
        _dm(dataset, {"teacher.mode": "shuffled", "teacher.file": str(path)})
        .datasets["train"]
        .teacher
    )
    assert all(np.array_equal(again[s], shuffled[s]) for s in wps)


def test_teacher_errors_at_setup(dataset, tmp_path):
    with pytest.raises(ConfigError, match=r"teacher\.mode 'valid' needs a teacher export"):
        LMDriveDataModule(DataConfig(root=str(dataset), teacher=TeacherConfig(mode="valid")))
    with pytest.raises(DataError, match="teacher export not found"):
        _dm(dataset, {"teacher.mode": "valid", "teacher.file": str(tmp_path / "none.parquet")})
    path = tmp_path / "partial.parquet"
    pq.write_table(pa.table({"sample_id": ["x/0001"], "waypoints": [[0.0] * (2 * T)]}), path)
    with pytest.raises(DataError, match="lacks"):
        _dm(dataset, {"teacher.mode": "valid", "teacher.file": str(path)})


def test_empty_split_and_ratio_errors(dataset, tmp_path):
    with pytest.raises(DataError, match="val split has no routes"):
        _dm(dataset, {"splits.ratio": (0.98, 0.01, 0.01)})
    with pytest.raises(ConfigError, match=r"needs splits\.val_holdout"):
        _dm(dataset, {"splits.mode": "town"})
    with pytest.raises(DataError, match="test split has no routes"):
        _dm(
            dataset,
            {
                "splits.mode": "town",
                "splits.val_holdout": ["town01"],
                "splits.test_holdout": ["town09"],
            },
        )
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataError, match="no routes found"):
        _dm(empty)


def _copy(dataset, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(dataset, root)
    return root


def test_stale_and_foreign_labels_are_refused_then_rebuilt(dataset, tmp_path):
    root = _copy(dataset, tmp_path)
    route = sorted(p for p in root.iterdir() if p.is_dir())[0]
    header = route / "sidecar_labels" / "header.json"
    h = json.loads(header.read_text())
    header.write_text(json.dumps({**h, "generator_hash": "0000000000000000"}))
    with pytest.raises(DataError, match="1 stale") as info:
        _dm(root)
    assert "build-labels" in str(info.value)
    other = sorted(p for p in root.iterdir() if p.is_dir())[1] / "sidecar_labels" / "header.json"
    h2 = json.loads(other.read_text())
    other.write_text(json.dumps({**h2, "fingerprint": "feedfacefeedface"}))
    with pytest.raises(DataError, match="1 foreign"):
        _dm(root)
    summary = build_labels(root, progress=False)
    assert summary["status"] == {"rebuilt": 2, "skipped": 13}
    _dm(root)
    dm = LMDriveDataModule(
        DataConfig(
            root=str(root),
            labels=LabelConfig(build=True),
            splits=SplitConfig(ratio=(0.6, 0.2, 0.2)),
            image_size=(32, 24),
            loader=LoaderConfig(num_workers=0),
        )
    )
    dm.prepare_data()
    dm.setup()


def test_broken_records_skip_the_route_and_name_it(dataset, tmp_path):
    root = _copy(dataset, tmp_path)
    routes = sorted(p for p in root.iterdir() if p.is_dir())
    (routes[0] / "measurements" / "0012.json").unlink()
    (routes[1] / "actors_data" / "0003.json").write_text("{not json")
    summary = build_labels(root, force=True, progress=False)
    failed = {f["route"]: f["error"] for f in summary["failed_routes"]}
    assert set(failed) == {routes[0].name, routes[1].name}
    assert (
        "measurements/0012.json" in failed[routes[0].name] and "missing" in failed[routes[0].name]
    )
    assert (
        "actors_data/0003.json" in failed[routes[1].name]
        and "malformed JSON" in failed[routes[1].name]
    )
    dm = _dm(root, {"splits.ratio": (0.62, 0.2, 0.2)})
    assert set(dm.report["routes_without_labels"]) == {routes[0].name, routes[1].name}
    assert sum(v["routes"] for v in dm.report["splits"].values()) == 13


def test_corrupt_jpegs_are_skipped_or_named(dataset, tmp_path):
    root = _copy(dataset, tmp_path)
    route = sorted(p for p in root.iterdir() if p.is_dir())[2]
    truncated = route / "rgb_left" / "0020.jpg"
    truncated.write_bytes(truncated.read_bytes()[:100])
    summary = build_labels(root, progress=False, force=True)
    assert str(truncated) in summary["bad_images"]
    dm = _dm(root, {"splits.ratio": (1.0, 0.0, 0.0)})
    ds = dm.datasets["train"]
    # Frame 20 is the current or a history frame of samples 20, 25 and 30.
    assert dm.report["splits"]["train"]["skipped_bad_images"] == 3
    assert not any(r.frame in (20, 25, 30) and ds.routes[r.route].path == route for r in ds.refs)
    # Damage the middle of another JPEG, keeping its markers: decoding names the file.
    garbled = route / "rgb_front" / "0035.jpg"
    data = bytearray(garbled.read_bytes())
    data[20:-2] = b"\x00" * (len(data) - 22)
    garbled.write_bytes(bytes(data))
    i = next(k for k, r in enumerate(ds.refs) if r.frame == 35 and ds.routes[r.route].path == route)
    with pytest.raises(DataError) as info:
        ds[i]
    assert str(garbled) in str(info.value)


def test_camera_free_batches_read_no_image(dataset, tmp_path):
    root = _copy(dataset, tmp_path)
    seeing = _dm(root)
    a = next(iter(seeing.train_dataloader()))
    for jpeg in root.rglob("*.jpg"):  # labels are built: nothing may read an image now
        jpeg.unlink()
    blind = _dm(root, {"images": False})
    b = next(iter(blind.train_dataloader()))
    assert a["meta"]["sample_id"] == b["meta"]["sample_id"]
    images = b["inputs"]["images"]
    assert images.shape == a["inputs"]["images"].shape and images.dtype == torch.uint8
    assert not images.any() and images.untyped_storage().nbytes() == 1
    assert torch.equal(a["sidecar"]["actors"], b["sidecar"]["actors"])
    assert not blind.datasets["val"][0]["inputs"]["images"].any()
    with pytest.raises(DataError, match="image file is missing"):
        next(iter(seeing.train_dataloader()))
