"""Atomic outputs: complete or absent, no temporary left behind, and a replaced folder that
never disappears for a reader."""

from __future__ import annotations

import threading

import pytest

from datamodules.files import atomic_directory, atomic_write, atomic_write_text, exchange


def test_an_atomic_write_that_fails_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "results.json"
    atomic_write_text(target, "old")

    def half_then_fail(tmp):
        tmp.write_text("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        atomic_write(target, half_then_fail)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]
    atomic_write_text(target, "new")
    assert target.read_text() == "new" and len(list(tmp_path.iterdir())) == 1


def test_a_replaced_folder_is_never_missing_and_a_failed_one_changes_nothing(tmp_path):
    target = tmp_path / "published"
    with atomic_directory(target) as tmp:
        (tmp / "v").write_text("0")
    with pytest.raises(RuntimeError), atomic_directory(target) as tmp:
        (tmp / "v").write_text("broken")
        raise RuntimeError("interrupted")
    assert (target / "v").read_text() == "0"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["published"]
    if not exchange(target, target):
        pytest.skip("this filesystem cannot swap two folders in one step")
    missing, stop = [], threading.Event()

    def watch():
        while not stop.is_set():
            if not (target / "v").exists():
                missing.append(1)

    reader = threading.Thread(target=watch)
    reader.start()
    try:
        for i in range(1, 200):
            with atomic_directory(target) as tmp:
                (tmp / "v").write_text(str(i))
    finally:
        stop.set()
        reader.join()
    assert (target / "v").read_text() == "199" and not missing
    assert sorted(p.name for p in tmp_path.iterdir()) == ["published"]


HOLDER = """
import sys, time
from datamodules.files import output_lock
with output_lock(sys.argv[1], "test holder"):
    print("held", flush=True)
    time.sleep(float(sys.argv[2]))
    print("released", time.time(), flush=True)
"""


def test_one_thread_reenters_its_lock_and_another_thread_waits(tmp_path):
    import time

    from datamodules.files import output_lock

    order = []
    with output_lock(tmp_path, "outer"), output_lock(tmp_path, "inner"):  # no deadlock

        def second():
            with output_lock(tmp_path, "second"):
                order.append(("second", time.monotonic()))

        other = threading.Thread(target=second)
        other.start()
        time.sleep(0.5)
        order.append(("first done", time.monotonic()))
    other.join(timeout=10)
    assert [name for name, _ in order] == ["first done", "second"]


def test_a_second_command_on_a_dataset_waits_for_the_first_and_names_it(tmp_path):
    """``build-labels`` started while another process holds the dataset's lock says whom
    it waits for, writes nothing until that process is done, then completes."""
    import subprocess
    import sys
    import time
    from pathlib import Path

    from tests.support.lmdrive_fixture import labelled_dataset

    root = labelled_dataset(tmp_path / "data", n=3)
    repo = Path(__file__).resolve().parents[2]
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(root), "4"],
        cwd=repo,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline().strip() == "held"
    start = time.time()
    cmd = [sys.executable, "-m", "datamodules", "build-labels", str(root), "--force"]
    second = subprocess.run(cmd, cwd=repo, capture_output=True, text=True, timeout=300)
    released = float(holder.stdout.readline().split()[1])
    holder.wait(timeout=30)
    assert second.returncode == 0, second.stderr[-2000:]
    assert f"build-labels: waiting for pid {holder.pid} (test holder)" in second.stderr
    assert released - start > 2.0
    labels = [p for p in root.rglob("*") if p.is_file() and p.stat().st_mtime >= start]
    assert labels and min(p.stat().st_mtime for p in labels) >= released - 0.05


def test_the_next_write_removes_what_a_killed_writer_left_and_spares_live_ones(tmp_path):
    import os
    import subprocess

    from datamodules.files import temp_sibling

    dead = subprocess.Popen(["true"])
    dead.wait()
    target, shard = tmp_path / "results.json", tmp_path / "shard"
    stale = tmp_path / f".results.json.{dead.pid}.0123abcd.tmp"
    stale.write_text("half")
    live = temp_sibling(target)  # this process's own, still being written
    live.write_text("in progress")
    other = tmp_path / f".other.json.{dead.pid}.0123abcd.tmp"  # another output's
    other.write_text("x")
    stale_dir = tmp_path / f".shard.{dead.pid}.89abcdef.tmp"
    stale_dir.mkdir()
    (stale_dir / "frames.npy").write_bytes(b"0" * 10)
    atomic_write_text(target, "done")
    assert not stale.exists() and live.exists() and other.exists()
    with atomic_directory(shard) as tmp:
        (tmp / "v").write_text("1")
    assert not stale_dir.exists() and (shard / "v").read_text() == "1"
    assert os.getpid() != dead.pid
