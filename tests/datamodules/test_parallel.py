"""The local process pool: jobs from importable modules run in spawned workers; a job
defined in a package's ``__main__`` is refused up front instead of failing in every worker."""

import os
import subprocess
import sys
from pathlib import Path

from datamodules.parallel import Engine, map_jobs
from lit_modules.drive.jobs import drive_job

ROOT = Path(__file__).resolve().parents[2]


def test_jobs_from_an_importable_module_run_in_spawned_workers():
    assert sorted(map_jobs(abs, [-3, -1, 2], Engine(workers=2))) == [1, 2, 3]


def test_a_job_defined_in_a_package_main_is_refused_with_the_fix(tmp_path):
    pkg = tmp_path / "jobpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "__main__.py").write_text(
        "from datamodules.parallel import Engine, map_jobs\n"
        "def square(x):\n    return x * x\n"
        "if __name__ == '__main__':\n"
        "    print(list(map_jobs(square, [1, 2, 3], Engine(workers=2))))\n"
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
