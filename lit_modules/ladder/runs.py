"""One (config, seed) of the ladder: its fit, evaluation, closed-loop drive and, for the
teacher, its export, each a subprocess to which a SIGTERM to the ladder is passed on."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING

from datamodules.errors import EXIT_TERMINATED
from datamodules.files import atomic_write_text
from lit_modules.convergence import run_convergence
from lit_modules.interfaces import get_interface
from lit_modules.ladder.plan import DONE, Plan
from lit_modules.ladder.status import RunState, RunStatus, print_table, progress_lines
from lit_modules.presets import ALL, TEACHER_CONFIG
from lit_modules.records import append_missing_ledger_lines, records_name

if TYPE_CHECKING:
    from lit_modules.ladder.schedule import _Pool

STOPPED = RunStatus(RunState.STOPPED, "stopped (resumes from its last.ckpt)")


class Runs(Plan):
    """The plan's runs, each started on its own (by a thread or a Ray task), with the
    statuses they leave and the children that are running now."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.status: dict[tuple[str, int], RunStatus] = {}
        self._children: set[subprocess.Popen] = set()
        self._children_lock = threading.Lock()
        self.stopping = threading.Event()
        self._pool: _Pool | None = None

    def __getstate__(self) -> dict:
        # A Ray task gets the plan, not this process's children, lock or event.
        state = dict(self.__dict__)
        for key in ("_children", "_children_lock", "stopping", "_pool"):
            state.pop(key)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._children, self._children_lock = set(), threading.Lock()
        self.stopping, self._pool = threading.Event(), None

    def _call(self, cmd: list[str], log: Path | None = None) -> tuple[int, str]:
        """Run one subprocess (output appended to ``log``, else captured) and its exit code
        and stderr; while it runs a SIGTERM to the ladder is passed on to it."""
        with self._children_lock:
            if self.stopping.is_set():
                return EXIT_TERMINATED, "the ladder is stopping"
            with open(log, "a") if log else nullcontext() as out:
                child = subprocess.Popen(
                    cmd,
                    stdout=out if log else subprocess.PIPE,
                    stderr=subprocess.STDOUT if log else subprocess.PIPE,
                    text=True,
                    env=self._env(),
                )
            self._children.add(child)
        try:
            _, err = child.communicate()
        except BaseException:  # a Ray task cancelled (KeyboardInterrupt): stop the child too
            child.send_signal(signal.SIGTERM)
            child.wait()
            raise
        finally:
            with self._children_lock:
                self._children.discard(child)
        return child.returncode, err or ""

    def stop(self, signum=signal.SIGTERM, _frame=None) -> None:
        """Start no more runs; pass SIGTERM on to the running ones (a fit saves its step
        and exits), so that a rerun of the same command resumes them."""
        with self._children_lock:
            self.stopping.set()
            for child in self._children:
                child.send_signal(signal.SIGTERM)
        if self._pool is not None:
            self._pool.cancel()

    def _env(self) -> dict[str, str]:
        return {**os.environ, "OMP_NUM_THREADS": str(self.resources.cpus)}

    def print_table(self) -> None:
        print_table(self.configs, self.seeds, self.status)

    def print_progress(self) -> None:
        """Each training run's newest progress line (from its ``fit.log``)."""
        lines = progress_lines(self.status, lambda c, s: self.run_dir(c, s) / "fit.log")
        if lines:
            print("\n".join(lines), flush=True)

    def _fit(self, cid: str, seed: int) -> dict | None:
        run = self.run_dir(cid, seed)
        done = run / DONE
        if done.exists():
            return json.loads(done.read_text())
        resumes = (run / "checkpoints" / "last.ckpt").exists()
        self.status[(cid, seed)] = RunStatus(RunState.RESUMING if resumes else RunState.TRAINING)
        self.print_table()
        cmd = [
            sys.executable,
            "-m",
            "lit_modules.fit",
            *self._fit_command(cid, seed),
            "--trainer.enable_progress_bar",
            "false",
        ]
        run.mkdir(parents=True, exist_ok=True)
        rc, _ = self._call(cmd, log=run / "fit.log")
        best = run / "checkpoints" / "best.ckpt"
        if rc == EXIT_TERMINATED:
            self.status[(cid, seed)] = STOPPED
            return None
        if rc != 0 or not best.exists():
            self.status[(cid, seed)] = RunStatus(RunState.FAILED, f"failed (see {run / 'fit.log'})")
            return None
        info = {"best": str(best), "val_fde": _best_val_fde(run)}
        convergence = run_convergence(best)
        if convergence is not None:
            info["convergence"] = convergence.to_dict()
        atomic_write_text(done, json.dumps(info))  # its existence marks the run done
        return info

    def _evaluate(self, cid: str, seed: int, ckpt: str | None) -> float | None:
        target = self.records / records_name(cid, seed, self.split)
        if not target.exists():
            self.status[(cid, seed)] = RunStatus(RunState.EVALUATING)
            self.print_table()
            reference = None if ckpt else self._reference_config(cid, seed)
            cmd = [sys.executable, "-m", "lit_modules.evaluate"]
            rc, err = self._call([*cmd, *self._evaluate_command(ckpt, reference)])
            if rc != 0:
                detail = f"evaluation failed: {err.strip()[-300:]}"
                self.status[(cid, seed)] = RunStatus(RunState.FAILED, detail)
                return None
        else:  # evaluated before an interruption: its ledger line may not have landed
            append_missing_ledger_lines(self.records)
        import pyarrow.parquet as pq

        fde = pq.read_table(target, columns=["fde"]).column("fde").to_numpy()
        return float(fde[fde == fde].mean())

    def _drive(self, cid: str, seed: int, drivers: list[str]) -> bool:
        """Closed-loop driving of the ladder's split (resumable per route)."""
        self.status[(cid, seed)] = RunStatus(RunState.DRIVING)
        self.print_table()
        cmd = [sys.executable, "-m", "lit_modules.drive", *drivers]
        cmd += ["--data", str(self.data), "--split", self.split, "--out", str(self.out)]
        log = self.run_dir(cid, seed) / "drive.log"
        rc, _ = self._call(cmd, log=log)
        if rc != 0:
            self.status[(cid, seed)] = RunStatus(RunState.FAILED, f"driving failed (see {log})")
        return rc == 0

    def _drive_references(self) -> bool:
        """The reference drivers (the recording, the expert's waypoints, constant velocity)
        on the same routes (those of a driven checkpoint's split, whose own results are
        already there)."""
        for cid, seed in self.order():
            done = self.run_dir(cid, seed) / DONE
            if get_interface(ALL[cid].interface).deployable and done.exists():
                best = json.loads(done.read_text())["best"]
                refs = ["--ckpt", best, "--reference", "expert", "expert_waypoints", "const_vel"]
                status = self.status[(cid, seed)]
                ok = self._drive(cid, seed, refs)
                self.status[(cid, seed)] = status if ok else self.status[(cid, seed)]
                return ok
        return True

    def _export(self, teacher: dict) -> bool:
        if self.teacher_file.exists():
            return True
        cmd = [sys.executable, "-m", "lit_modules.export_teacher", "--ckpt", teacher["best"]]
        rc, _ = self._call([*cmd, "--out", str(self.teacher_file)])
        return rc == 0

    def run_one(self, cid: str, seed: int) -> RunStatus:
        """Fit (unless parameter-free) and evaluate one (config, seed) on the ladder's split
        (test, once); its status."""
        ckpt = None
        if get_interface(ALL[cid].interface).trainable:
            info = self._fit(cid, seed)
            if info is None:
                return self.status[(cid, seed)]
            ckpt = info["best"]
        fde = self._evaluate(cid, seed, ckpt)
        if fde is None:
            return self.status[(cid, seed)]
        drives = self.closed_loop and ckpt and get_interface(ALL[cid].interface).deployable
        if drives and not self._drive(cid, seed, ["--ckpt", ckpt, "--reference"]):
            return self.status[(cid, seed)]
        val = json.loads((self.run_dir(cid, seed) / DONE).read_text())["val_fde"] if ckpt else None
        if self.split == "val" or val is None:
            return RunStatus(RunState.DONE, f"done {self.split} {fde:.3f}")
        return RunStatus(RunState.DONE, f"done val {val:.3f} test {fde:.3f}")

    def teacher(self) -> bool:
        """Train the simulator-state teacher (first seed) and export it; True when ready."""
        key = (TEACHER_CONFIG, self.seeds[0])
        info = self._fit(*key)
        ok = info is not None and self._export(info)
        self.status[key] = (
            RunStatus(RunState.DONE, "done (teacher, exported)")
            if ok
            else RunStatus(RunState.FAILED, "teacher failed")
        )
        if not ok:
            print(f"teacher training or export failed (see {self.run_dir(*key) / 'fit.log'})")
        return ok


def _best_val_fde(run: Path) -> float | None:
    import csv

    path = run / "metrics.csv"
    if not path.exists():
        return None
    vals = [float(r["val/fde"]) for r in csv.DictReader(path.open()) if r.get("val/fde")]
    return min(vals) if vals else None
