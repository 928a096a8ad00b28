"""Bad input to ``python -m datamodules.sim generate``: one clear message, non-zero exit,
nothing half-written."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from datamodules.sim.demand import Densities
from datamodules.sim.episode import start_sumo
from datamodules.sim.errors import SimError
from datamodules.sim.towns import build_town, get_town


def _generate(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "datamodules.sim", "generate", "--quiet", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=120,
    )


def _assert_clear_failure(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip()
    assert err.startswith("error: ") and "fix:" in err, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err


def _nothing_written(out: Path) -> bool:
    return not out.exists() or not any(out.iterdir())


def test_unknown_preset(tmp_path):
    out = tmp_path / "ds"
    _assert_clear_failure(
        _generate("--out", str(out), "--preset", "huge"), "unknown preset 'huge'", "tiny"
    )
    assert _nothing_written(out)


def test_unknown_town(tmp_path):
    out = tmp_path / "ds"
    proc = _generate("--out", str(out), "--preset", "tiny", "--towns", "atlantis")
    _assert_clear_failure(proc, "unknown town 'atlantis'", "grid")
    assert _nothing_written(out)


def test_bad_resolution_and_routes(tmp_path):
    out = tmp_path / "ds"
    _assert_clear_failure(
        _generate("--out", str(out), "--preset", "tiny", "--resolution", "8x8"), "8x8"
    )
    _assert_clear_failure(
        _generate("--out", str(out), "--preset", "tiny", "--routes", "0"), "--routes"
    )
    assert _nothing_written(out)


def test_unwritable_output(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    _assert_clear_failure(
        _generate("--out", str(blocker / "ds"), "--preset", "tiny"), "cannot write", "--out"
    )


def test_missing_egl(tmp_path):
    out = tmp_path / "ds"
    proc = _generate(
        "--out", str(out), "--preset", "tiny", env={"RU_SIDECAR_EGL": str(tmp_path / "libEGL.so.1")}
    )
    _assert_clear_failure(proc, "EGL", "apt-get install -y libegl1 libgl1-mesa-dri")
    assert _nothing_written(out)


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_damaged_town_cache_leaves_nothing(tmp_path, monkeypatch, damage):
    cache = tmp_path / "cache"
    monkeypatch.setenv("RU_SIDECAR_CACHE", str(cache))
    net = build_town(get_town("grid"))
    net.write_text("<net><edge id='broken'" if damage == "truncated" else "this is not a network")
    out = tmp_path / "ds"
    proc = _generate("--out", str(out), "--preset", "tiny")
    _assert_clear_failure(proc, "town network", "rebuilt")
    assert _nothing_written(out)


def test_sumo_refusing_the_network_is_a_sim_error(tmp_path):
    bad = tmp_path / "town.net.xml"
    bad.write_text(
        '<net version="1.20"><location netOffset="0,0"/><edge id="x" from="a" to="b"/></net>'
    )
    with pytest.raises(SimError) as info:
        start_sumo(bad, tmp_path, seed=0, densities=Densities(10.0, 0.0, 0.0), end_s=10.0)
    assert "fix:" in str(info.value)


def test_a_gl_context_then_torch_in_one_process():
    """Mesa's LLVM loaded before Triton's used to crash the process at torch's first
    compile-stack import (as in closed-loop driving or a fit that generates its data)."""
    code = (
        "from datamodules.sim.renderer import create_context\n"
        "create_context().release()\n"
        "import torch._dynamo\n"
        "print('alive')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "alive" in proc.stdout, proc.stderr[-2000:]
