"""The local process pool: jobs from importable modules run in spawned workers; a job
defined in a package's ``__main__`` is refused up front instead of failing in every worker;
a worker that dies loses only its own job, reported as failed, and a job's own error
propagates."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from datamodules.parallel import Engine, map_jobs
from lit_modules.drive.jobs import drive_job
from tests.support.dying_jobs import square_or_die

ROOT = Path(__file__).resolve().parents[2]


def test_jobs_from_an_importable_module_run_in_spawned_workers():
    assert sorted(map_jobs(abs, [-3, -1, 2], Engine(workers=2))) == [1, 2, 3]


@pytest.mark.parametrize("engine", [Engine(workers=2), Engine(workers=1, isolate=True)])
def test_a_worker_killed_by_a_signal_loses_only_its_job_which_is_reported(engine):
    """Two of seven jobs kill their worker: every other job yields its result exactly once
    (those in flight beside a death run again alone), and each killer yields one failed row
    naming the signal; the map neither hangs nor raises."""
    jobs = [1, 2, -3, 4, 5, -6, 7]
    results = list(map_jobs(square_or_die, jobs, engine))
    values = sorted(r for r in results if isinstance(r, int))
    failed = [r for r in results if isinstance(r, dict)]
    assert values == [1, 4, 16, 25, 49]
    assert sorted(r["job"] for r in failed) == [-6, -3]
    assert all(r["status"] == "failed" and "SIGKILL" in r["error"] for r in failed)


def test_a_jobs_own_error_propagates_from_the_pool():
    with pytest.raises(ValueError, match="zero is refused"):
        list(map_jobs(square_or_die, [1, 2, 0, 3], Engine(workers=2)))


def test_a_job_defined_in_a_package_main_is_refused_with_the_fix(tmp_path):
    pkg = tmp_path / "jobpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "__main__.py").write_text(
        "from datamodules.parallel import Engine, map_jobs\n"
        "def square(x):\n    return x * x\n"
        "if __name__ == '__main__':\n"
        "    print(sorted(map_jobs(square, [1, 2, 3], Engine(workers=2))))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)])}
    run = subprocess.run(
        [sys.executable, "-m", "jobpkg"], env=env, capture_output=True, text=True, timeout=120
    )
    assert run.returncode != 0
    assert "square is defined in jobpkg.__main__" in run.stderr
    assert "importable module" in run.stderr
    # The same job from a plain script's main module is importable by the workers.
    script = tmp_path / "script.py"
    script.write_text((pkg / "__main__.py").read_text())
    run = subprocess.run(
        [sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[1, 4, 9]"


def test_the_closed_loop_job_lives_where_workers_can_import_it():
    assert drive_job.__module__ == "lit_modules.drive.jobs"
