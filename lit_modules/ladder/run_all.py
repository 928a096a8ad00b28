"""The whole ladder: every run scheduled, then the closed-loop references and the analysis
into ``results.json``, and the exit code."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from datamodules.errors import EXIT_TERMINATED
from lit_modules.ladder.runs import Runs
from lit_modules.ladder.schedule import _RayTasks, _Threads, schedule
from lit_modules.ladder.status import RunState, RunStatus


class Ladder(Runs):
    """The control ladder: its runs, their statuses and the analysis over them."""

    def run(self, ray: str | None = None) -> int:
        t0 = time.time()
        for c in self.configs:
            for s in self.seeds:
                self.status[(c, s)] = RunStatus(RunState.PENDING)
        previous = signal.signal(signal.SIGTERM, self.stop)
        try:
            schedule(self, _RayTasks(ray, self.resources) if ray else _Threads(self.jobs))
        finally:
            signal.signal(signal.SIGTERM, previous)
        if self.stopping.is_set():
            print(
                "stopped by SIGTERM: the interrupted runs keep their last.ckpt; rerun the "
                "same command to resume",
                flush=True,
            )
            return EXIT_TERMINATED
        failed = [k for k, v in self.status.items() if not v.done]
        if self.closed_loop and not self._drive_references():
            failed.append(("closed-loop references", -1))
        rc = subprocess.run(
            [
                sys.executable,
                "-m",
                "reports",
                "analyze",
                "--records",
                str(self.records),
                "--out",
                str(self.out / "results.json"),
                "--split",
                self.split,
                "--seeds",  # this run's seeds: other seeds' records in DIR may be incomplete
                *map(str, self.seeds),
            ],
            capture_output=True,
            text=True,
        )
        if rc.returncode == 0:
            print(f"analysis written to {self.out / 'results.json'}")
        else:  # the analysis names what is wrong with the records
            print(f"analysis not written: {rc.stderr.strip()[-500:]}")
            failed.append(("analysis", -1))
        print(f"ladder finished in {(time.time() - t0) / 60:.1f} min; {len(failed)} problems")
        return 1 if failed else 0
