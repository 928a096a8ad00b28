"""Dense targets of a ``tiny`` generation and the encoder's pretraining on them: depth
against the rig's geometry, road users never named, RGB unchanged by the flag, the route
overlap rule, a short pretraining run whose weights load into the encoder, bad target
files reported by path."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from datamodules.errors import DataError
from datamodules.files import file_sha256
from datamodules.lmdrive.conventions import CAMERA_RIG, VIEWS
from datamodules.sim.dense import (
    DENSE_FILE,
    DEPTH_DIR,
    DEPTH_UNITS_PER_M,
    LAYOUT_DIR,
    LAYOUT_IGNORE,
    LAYOUT_OTHER,
    LAYOUT_ROAD,
    NUM_LAYOUT_CLASSES,
)
from datamodules.sim.overlap import (
    dataset_fingerprints,
    excluded_fingerprints,
    overlapping,
    route_fingerprint,
)
from datamodules.sim.presets import get_preset
from lit_modules.config import EncoderConfig
from lit_modules.encoder import ImageEncoder
from lit_modules.pretrain import DEFAULT_BACKBONE, encoder_backbone, main
from lit_modules.pretrain_data import (
    build_dense_set,
    check_disjoint,
    list_pretrain_routes,
    provenance_path,
)

BACKBONE = DEFAULT_BACKBONE  # what pretrain writes unless told otherwise


def _routes(root: Path) -> list[Path]:
    return sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))


@pytest.fixture(scope="module")
def dense_tiny(tmp_path_factory) -> Path:
    """The ``tiny`` preset (seed 0, the session dataset's routes) with dense targets."""
    from datamodules.sim.generate import generate

    out = tmp_path_factory.mktemp("tiny-dense")
    generate(out, get_preset("tiny").with_overrides(dense_targets=True), seed=0, progress=False)
    return out


def _fake_dataset(root: Path, routes: dict[str, tuple[str, list[str]]]) -> Path:
    for name, (town, edges) in routes.items():
        (root / name).mkdir(parents=True)
        (root / name / "meta.json").write_text(json.dumps({"town": town, "ego_route_edges": edges}))
    return root


def _png(route: Path, folder: str, i: int) -> np.ndarray:
    with Image.open(route / folder / f"{i:04d}.png") as im:
        return np.array(im)


def test_depth_is_the_ground_plane_seen_by_the_rig(dense_tiny):
    """Road pixels below the horizon lie on z = 0: depth along the axis is z_cam f / (v - cy)."""
    w, h = get_preset("tiny").resolution
    checked = 0
    for route in _routes(dense_tiny):
        for i in (0, 21, 42):
            depth = _png(route, DEPTH_DIR, i).astype(np.float64) / DEPTH_UNITS_PER_M
            layout = _png(route, LAYOUT_DIR, i)
            for v, cam in enumerate(CAMERA_RIG):
                f = w / (2.0 * math.tan(math.radians(cam.fov_deg) / 2.0))
                rows = np.arange(h // 2 + 4, h)
                below = rows + 0.5 - h / 2.0
                expected = (cam.z * f / below)[:, None].repeat(w, axis=1)
                d = depth[v * h : (v + 1) * h][rows]
                road = layout[v * h : (v + 1) * h][rows] == LAYOUT_ROAD
                # Junction surfaces lie 4 mm up; centimetre rounding adds 5 mm.
                tol = 0.006 + 0.005 * f / below[:, None]
                assert np.all(np.abs(d - expected)[road] <= np.broadcast_to(tol, d.shape)[road])
                checked += int(road.sum())
    assert checked > 2000


def test_road_users_are_ignored_and_sky_has_no_depth(dense_tiny):
    seen = 0
    for route in _routes(dense_tiny):
        n = json.loads((route / "meta.json").read_text())["num_frames"]
        assert len(list((route / DEPTH_DIR).glob("*.png"))) == n
        for i in range(0, n, 3):
            ids = _png(route, "instance_full", i)
            layout = _png(route, LAYOUT_DIR, i)
            depth = _png(route, DEPTH_DIR, i)
            assert layout.shape == ids.shape == depth.shape and depth.dtype == np.uint16
            assert np.all(layout[ids > 0] == LAYOUT_IGNORE)
            seen += int((ids > 0).sum())
            values = set(np.unique(layout).tolist())
            assert values <= {*range(NUM_LAYOUT_CLASSES), LAYOUT_IGNORE}
            top = slice(0, 2)  # the front view's top rows look at the sky
            assert np.all(layout[top][depth[top] == 0] == LAYOUT_OTHER)
            assert (depth[top] == 0).any()
    assert seen > 100


def test_the_flag_changes_no_other_byte(dense_tiny, tiny_dataset):
    root, _ = tiny_dataset
    plain, dense = _routes(root), _routes(dense_tiny)
    assert [r.name for r in plain] == [r.name for r in dense]
    for a, b in zip(plain, dense, strict=True):
        files_a = {p.relative_to(a) for p in a.rglob("*") if p.is_file()}
        files_b = {p.relative_to(b) for p in b.rglob("*") if p.is_file()}
        assert files_a < files_b
        assert {p.parts[0] for p in files_b - files_a} == {DEPTH_DIR, LAYOUT_DIR, DENSE_FILE}
        for rel in sorted(files_a):
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), f"{a.name}/{rel} differs"


def test_route_fingerprints_and_overlap(tmp_path):
    a = _fake_dataset(
        tmp_path / "a", {"a1": ("town01", ["e1", "e2"]), "a2": ("town02", ["e3", "e4"])}
    )
    b = _fake_dataset(
        tmp_path / "b",
        {
            "b1": ("town01", ["e1", "e2"]),  # the same route as a1
            "b2": ("town01", ["e2", "e1"]),  # the reverse is another route
            "b3": ("town02", ["e1", "e2"]),  # so are the same edge ids in another town
        },
    )
    fa = {names[0]: fp for fp, names in dataset_fingerprints(a).items()}
    assert overlapping(fa, excluded_fingerprints([b])) == [("a1", f"{b}/b1")]
    assert route_fingerprint({"town": "town01", "ego_route_edges": ["e1", "e2"]}) == fa["a1"]
    with pytest.raises(DataError, match="ego_route_edges"):
        route_fingerprint({"town": "town01"})
    with pytest.raises(DataError, match="no simulator routes"):
        dataset_fingerprints(tmp_path)


def test_pretraining_refuses_routes_of_an_excluded_dataset(dense_tiny, tiny_dataset, capsys):
    root, _ = tiny_dataset  # the same seed: the same routes
    assert main(["--data", str(dense_tiny), "--exclude", str(root), "--max-steps", "1"]) == 2
    err = capsys.readouterr().err
    assert "2 route(s) also in an excluded dataset" in err
    for route in _routes(dense_tiny):
        assert f"{route.name} = {root / route.name}" in err


@pytest.fixture(scope="module")
def pretrained(dense_tiny, tmp_path_factory) -> tuple[Path, Path]:
    """A 12-step run (two epochs of six batches) with a disjoint excluded dataset."""
    tmp = tmp_path_factory.mktemp("pretrain")
    other = _fake_dataset(tmp / "other", {"o1": ("town01", ["x1", "x2"])})
    out = tmp / "enc.safetensors"
    args = ["--data", str(dense_tiny), "--out", str(out), "--exclude", str(other)]
    args += ["--max-steps", "12", "--batch-size", "8", "--warmup-steps", "2", "--lr", "2e-3"]
    assert main(args) == 0
    return out, other


def test_pretraining_learns_and_its_weights_load_into_the_encoder(pretrained, dense_tiny):
    from safetensors.torch import load_file

    out, other = pretrained
    prov = json.loads(provenance_path(out).read_text())
    history = prov["history"]
    assert [h["step"] for h in history] == [6, 12]
    assert history[-1]["train_loss"] < history[0]["train_loss"]
    assert all(math.isfinite(prov["validation"][k]) for k in ("abs_rel", "miou"))
    state = load_file(str(out))
    result = encoder_backbone(BACKBONE).load_state_dict(state, strict=False)
    assert result.missing_keys == [] and result.unexpected_keys == []
    encoder = ImageEncoder(EncoderConfig(backbone=BACKBONE, pretrained_path=str(out)), 128)
    own = encoder.backbone.state_dict()
    assert set(own) == set(state) and all(torch.equal(own[k], state[k]) for k in state)
    assert prov["sha256"] == file_sha256(out) and prov["file_bytes"] == out.stat().st_size
    assert prov["state_bytes"] == sum(v.numel() * v.element_size() for v in state.values())
    assert prov["pretraining_data"]["route_fingerprints"] == sorted(
        dataset_fingerprints(dense_tiny)
    )
    assert prov["pretraining_data"]["dataset_seed"] == 0
    assert prov["excluded"][str(other)]["route_fingerprints"] == sorted(dataset_fingerprints(other))
    assert prov["backbone"] == BACKBONE and prov["command"].startswith("python -m lit_modules")
    assert {"git_revision", "torch", "timm"} <= set(prov["versions"])


def test_check_disjoint_refuses_the_pretraining_routes(pretrained, dense_tiny, tmp_path):
    out, other = pretrained
    with pytest.raises(DataError, match="among these weights' pretraining routes") as exc:
        check_disjoint(out, _routes(dense_tiny))
    assert all(r.name in str(exc.value) for r in _routes(dense_tiny))
    lmdrive = tmp_path / "lmdrive_route"  # no meta.json: not a simulator route
    lmdrive.mkdir()
    assert check_disjoint(out, [*_routes(other), lmdrive]) == 1
    copy = tmp_path / out.name
    shutil.copy(out, copy)
    with pytest.raises(DataError, match="no provenance"):
        check_disjoint(copy, _routes(other))


def test_bad_dense_targets_are_reported_by_path(dense_tiny, tiny_dataset, tmp_path):
    root, _ = tiny_dataset
    with pytest.raises(DataError, match="no dense targets") as exc:
        list_pretrain_routes(root)
    assert _routes(root)[0].name in str(exc.value)
    route = _routes(dense_tiny)[0]
    shutil.copytree(route, tmp_path / route.name)
    copy = tmp_path / route.name
    (copy / DEPTH_DIR / "0005.png").unlink()
    with pytest.raises(DataError, match="depth target file is missing") as exc:
        build_dense_set(list_pretrain_routes(tmp_path), (128, 96), frame_stride=5, threads=1)
    assert str(copy / DEPTH_DIR / "0005.png") in str(exc.value)
    (copy / LAYOUT_DIR / "0000.png").write_bytes(b"not a png")
    with pytest.raises(DataError, match="corrupt layout target") as exc:
        build_dense_set(list_pretrain_routes(tmp_path), (128, 96), frame_stride=5, threads=1)
    assert str(copy / LAYOUT_DIR / "0000.png") in str(exc.value)


def test_views_and_targets_share_the_input_size(dense_tiny):
    """Generated at 128x96, sampled at 64x48: targets are nearest samples, never blends."""
    routes = list_pretrain_routes(dense_tiny)[:1]
    data = build_dense_set(routes, (64, 48), frame_stride=20, threads=1)
    frames = len(range(0, routes[0].num_frames, 20))
    assert data.images.shape == (frames * len(VIEWS), 48, 64, 3)
    assert data.depth.shape == data.layout.shape == (frames * len(VIEWS), 48, 64)
    full = _png(routes[0].path, LAYOUT_DIR, 0)
    np.testing.assert_array_equal(data.layout[0], full[:96][1::2, 1::2])


def test_a_fit_refuses_data_the_weights_were_pretrained_on_and_checkpoints_need_no_weights(
    pretrained, dense_tiny, tmp_path
):
    from types import SimpleNamespace

    from lit_modules.checkpoint import load_module
    from lit_modules.config import ModelConfig
    from lit_modules.module import LadderModule

    out, other = pretrained
    cfg = ModelConfig(
        config_id="plain_wp",
        interface="plain",
        encoder=EncoderConfig(backbone=BACKBONE, pretrained_path=str(out), image_size=(64, 48)),
    )
    module = LadderModule(cfg)

    def data(routes):
        ds = SimpleNamespace(routes=[SimpleNamespace(path=p) for p in routes])
        return SimpleNamespace(datamodule=SimpleNamespace(datasets={"train": ds}, teacher="none"))

    module._trainer = data(_routes(other))
    module.setup("fit")  # disjoint: accepted
    module._trainer = data(_routes(dense_tiny))
    with pytest.raises(DataError, match="pretraining routes"):
        module.setup("fit")
    # A checkpoint holds every weight: it loads where the pretrained file is gone.
    ckpt = tmp_path / "run.ckpt"
    torch.save(
        {
            "state_dict": module.state_dict(),
            "ru_sidecar": {"model_config": cfg.to_dict(), "run_config": None},
        },
        ckpt,
    )
    moved = tmp_path / "moved.safetensors"
    shutil.move(out, moved)
    try:
        loaded, _ = load_module(ckpt)
    finally:
        shutil.move(moved, out)
    assert loaded.cfg == cfg
    assert all(torch.equal(v, loaded.state_dict()[k]) for k, v in module.state_dict().items())
