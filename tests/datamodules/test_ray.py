"""Ray as the engine past one machine, on a local 2-CPU cluster: generation, labels and the
frame cache byte-identical to the local pool, and a ladder whose records equal the local
ladder's."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from datamodules.frame_cache.build import build_frame_cache
from datamodules.frame_cache.store import CacheKey
from datamodules.parallel import Engine
from datamodules.sidecar.build import build_labels
from datamodules.sim.generate import SUMMARY_FILE, generate
from datamodules.sim.presets import get_preset
from tests.conftest import LADDER_FIT

if os.environ.get("RU_SIDECAR_REQUIRE_RAY"):
    import ray  # CI installs the cluster extra: a Ray that does not import fails here
else:
    ray = pytest.importorskip("ray", reason="the cluster extra (pip install -e .[cluster])")


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield "local"
    ray.shutdown()


def _files(root: Path, skip: tuple[str, ...] = ()) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name not in skip
    }


def test_generation_via_ray_is_byte_identical(tiny_dataset, tmp_path, local_ray):
    local, summary = tiny_dataset
    out = tmp_path / "ray"
    s = generate(out, get_preset("tiny"), seed=0, progress=False, ray=local_ray)
    assert s["engine"] == "ray (local)" and s["routes_kept"] == summary["routes_kept"] == 2
    a = _files(local, (SUMMARY_FILE,))
    assert a and a == _files(out, (SUMMARY_FILE,))


def test_labels_and_cache_via_ray_are_byte_identical(tiny_dataset, tmp_path, local_ray):
    root = tmp_path / "data"
    shutil.copytree(tiny_dataset[0], root)
    key = CacheKey((64, 48))
    for name, engine in (("local", Engine(2)), ("ray", Engine(ray=local_ray))):
        s = build_labels(root, 2, tmp_path / name / "labels", progress=False, ray=engine.ray)
        assert s["status"] == {"built": 2}
        c = build_frame_cache(root, key, engine, tmp_path / name / "cache", progress=False)
        assert c["status"] == {"built": 2} and not c["failed_routes"]
    for part in ("labels", "cache"):
        a = _files(
            tmp_path / "local" / part, ("labels_summary.json", f"frame_cache_{key.name}.json")
        )
        b = _files(tmp_path / "ray" / part, ("labels_summary.json", f"frame_cache_{key.name}.json"))
        assert a and a.keys() == b.keys()
        assert all(a[k] == b[k] for k in a if not k.endswith("header.json")), part


def test_ladder_via_ray_equals_the_local_ladder(ladder, tmp_path, local_ray):
    from lit_modules.ladder import main

    root, local_out, rc = ladder
    assert rc == 0
    out = tmp_path / "ray-ladder"
    args = ["--configs", "plain_wp", "--seeds", "0", "1", "--data", str(root), "--out", str(out)]
    assert main([*args, "--ray", local_ray, "--", *LADDER_FIT]) == 0
    for seed in (0, 1):
        name = f"plain_wp_seed{seed}_test.parquet"
        a = pq.read_table(local_out / "records" / name).replace_schema_metadata(None)
        b = pq.read_table(out / "records" / name).replace_schema_metadata(None)
        assert a.num_rows > 0 and a.equals(b)
        assert np.isfinite(np.asarray(a.column("fde"))).all()
    # A second call finds every run on disk and only re-analyses.
    assert main([*args, "--ray", local_ray, "--", *LADDER_FIT]) == 0
