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
