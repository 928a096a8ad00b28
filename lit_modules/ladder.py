"""``python -m lit_modules.ladder --configs all --seeds 0 1 2 --preset cpu --data ROOT --out DIR
[--ray [ADDRESS]]``: the control ladder over seeds, with the paper's protocol.

Order: the simulator-state teacher (seed 0) first, then its export; the runs go seed by
seed (every row of a seed before the next seed's, the teacher-aligned and shuffled-teacher
rows last within a seed, started as soon as the export exists), so an interrupted ladder
leaves whole seeds to publish (``reports publish --seeds``); each run's best
checkpoint (by validation FDE) evaluates the test split exactly once; then the analysis
(``python -m reports analyze`` over the ladder's seeds) writes ``DIR/results.json``. Runs
are subprocesses of ``python -m lit_modules.fit`` under ``DIR/runs/<config>/seed<s>``: a
finished run is skipped, a run killed half-way resumes from its ``last.ckpt``. ``--recipe
NAME`` lays the preset's named recipe (``configs/<preset>/recipes/NAME.yaml``, e.g. the
``cpu`` preset's ``converged``) over every row's config; arguments after ``--`` go to every
``fit`` call after it. Locally ``--jobs`` runs go side by side (default: the machine's CPUs
divided by the preset's CPUs per run).

With ``--ray`` every (config, seed) fit and its evaluation is one Ray task declaring the
preset's CPUs and GPUs per run; the teacher's task runs first and the rows that need its
export are submitted when it is done. A failed task is retried once, then reported. Every
fit runs with ``OMP_NUM_THREADS`` set to its CPUs, locally and on Ray alike, so the two
engines train the same weights and write the same records.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent import futures
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

from datamodules.errors import EXIT_TERMINATED, command
from datamodules.files import atomic_write_text
from lit_modules.convergence import run_convergence
from lit_modules.interfaces import get_interface
from lit_modules.presets import (
    ALL,
    LADDER,
    PRESETS,
    RECIPES,
    TEACHER_CONFIG,
    TEACHER_FILE,
    config_path,
    recipe_path,
)
from lit_modules.records import append_missing_ledger_lines, records_name

REFERENCES = ("sim_state", "sim_state_ru", "ego_status", "const_vel")
# The rows that answer the paper's question, with the references they are read against:
# a ladder runs them over every seed before the ablations and diagnostics.
DECISIVE = (
    "plain_wp",
    "wp_student",
    "ru_sidecar",
    "wp_student_teacher",
    "ru_sidecar_teacher",
    "sim_state",
    "ego_status",
    "const_vel",
)
GROUPS = {"all": (*LADDER, *REFERENCES), "decisive": DECISIVE}
DONE = "DONE.json"
_PRINT = threading.Lock()


def resolve_configs(names: list[str]) -> list[str]:
    """Config ids, with the groups (``all``, ``decisive``) expanded, each once in order."""
    unknown = [n for n in names if n not in ALL and n not in GROUPS]
    if unknown:
        raise SystemExit(
            f"error: unknown configs {unknown}; choose from {', '.join(ALL)} "
            f"or a group ({', '.join(GROUPS)})"
        )
    expanded = [c for n in names for c in GROUPS.get(n, (n,))]
    return list(dict.fromkeys(expanded))


def needs_teacher(cid: str) -> bool:
    return ALL[cid].needs_teacher


@dataclass(frozen=True)
class Resources:
    """What one fit declares: CPUs (also its ``OMP_NUM_THREADS``), GPUs and devices."""

    cpus: int
    gpus: float = 0.0
    devices: int | None = None

    @classmethod
    def for_preset(cls, preset: str, cpus=None, gpus=None, devices=None) -> Resources:
        r = PRESETS[preset]["resources"]
        return cls(
            int(cpus if cpus is not None else r["num_cpus"]),
            float(gpus if gpus is not None else r["num_gpus"]),
            devices,
        )


class RunFailed(RuntimeError):
    """A fit or evaluation that did not finish (Ray retries the task once)."""


class Ladder:
    def __init__(
        self,
        configs,
        seeds,
        preset,
        data,
        out,
        fit_args,
        generate=None,
        resources: Resources | None = None,
        jobs: int | None = None,
        split: str = "test",
        closed_loop: bool = False,
        recipe: str | None = None,
    ):
        self.configs, self.seeds, self.preset = configs, seeds, preset
        self.recipe = recipe
        self.closed_loop = closed_loop
        self.data, self.out, self.fit_args, self.generate = (
            Path(data),
            Path(out),
            fit_args,
            generate,
        )
        self.resources = resources or Resources.for_preset(preset)
        self.jobs = jobs or max(1, (os.cpu_count() or 1) // self.resources.cpus)
        self.split = split
        self.records = self.out / "records"
        self.teacher_file = self.out / TEACHER_FILE
        self.status: dict[tuple[str, int], str] = {}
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

    # --- one run ---------------------------------------------------------------------------

    def run_dir(self, cid: str, seed: int) -> Path:
        return self.out / "runs" / cid / f"seed{seed}"

    def _fit(self, cid: str, seed: int) -> dict | None:
        run = self.run_dir(cid, seed)
        done = run / DONE
        if done.exists():
            return json.loads(done.read_text())
        self.status[(cid, seed)] = (
            "resuming" if (run / "checkpoints" / "last.ckpt").exists() else "training"
        )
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
            self.status[(cid, seed)] = "stopped (resumes from its last.ckpt)"
            return None
        if rc != 0 or not best.exists():
            self.status[(cid, seed)] = f"failed (see {run / 'fit.log'})"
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
            self.status[(cid, seed)] = "evaluating"
            self.print_table()
            cmd = [
                sys.executable,
                "-m",
                "lit_modules.evaluate",
                "--split",
                self.split,
                "--out",
                str(self.records),
            ]
            if ckpt:
                cmd += ["--ckpt", ckpt]
            else:
                cmd += ["--config", str(self._reference_config(cid, seed))]
            rc, err = self._call(cmd)
            if rc != 0:
                self.status[(cid, seed)] = f"evaluation failed: {err.strip()[-300:]}"
                return None
        else:  # evaluated before an interruption: its ledger line may not have landed
            append_missing_ledger_lines(self.records)
        import pyarrow.parquet as pq

        fde = pq.read_table(target, columns=["fde"]).column("fde").to_numpy()
        return float(fde[fde == fde].mean())

    def _drive(self, cid: str, seed: int, drivers: list[str]) -> bool:
        """Closed-loop driving of the ladder's split (resumable per route)."""
        self.status[(cid, seed)] = "driving"
        self.print_table()
        cmd = [sys.executable, "-m", "lit_modules.drive", *drivers]
        cmd += ["--data", str(self.data), "--split", self.split, "--out", str(self.out)]
        rc, _ = self._call(cmd, log=self.run_dir(cid, seed) / "drive.log")
        if rc != 0:
            self.status[(cid, seed)] = (
                f"driving failed (see {self.run_dir(cid, seed) / 'drive.log'})"
            )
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

    def _fit_command(self, cid: str, seed: int) -> list[str]:
        cmd = [
            "--config",
            str(config_path(cid, self.preset)),
            *(["--config", str(recipe_path(self.recipe, self.preset))] if self.recipe else []),
            "--data.root",
            str(self.data),
            "--trainer.default_root_dir",
            str(self.run_dir(cid, seed)),
            "--seed_everything",
            str(seed),
            "--data.seed",
            str(seed),
        ]
        if self.generate:
            cmd += ["--data.generate_preset", self.generate]
        if self.resources.devices:
            cmd += ["--trainer.devices", str(self.resources.devices)]
        if needs_teacher(cid):
            cmd += ["--data.teacher_file", str(self.teacher_file)]
        return [*cmd, *self.fit_args]

    def _reference_config(self, cid: str, seed: int) -> Path:
        """The parameter-free reference's config resolved exactly as its ``fit`` call would
        be (same data, sample rule and overrides), so its records pair with the others'."""
        from lit_modules.fit import build_cli

        cli = build_cli(self._fit_command(cid, seed))
        path = self.run_dir(cid, seed) / "resolved.yaml"
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, cli.parser.dump(cli.config, format="yaml", skip_none=False))
        return path

    def _export(self, teacher: dict) -> bool:
        if self.teacher_file.exists():
            return True
        cmd = [sys.executable, "-m", "lit_modules.export_teacher", "--ckpt", teacher["best"]]
        rc, _ = self._call([*cmd, "--out", str(self.teacher_file)])
        return rc == 0

    # --- the ladder ------------------------------------------------------------------------

    def run_one(self, cid: str, seed: int) -> str:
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
            return f"done {self.split} {fde:.3f}"
        return f"done val {val:.3f} test {fde:.3f}"

    def teacher(self) -> bool:
        """Train the simulator-state teacher (first seed) and export it; True when ready."""
        info = self._fit(TEACHER_CONFIG, self.seeds[0])
        ok = info is not None and self._export(info)
        self.status[(TEACHER_CONFIG, self.seeds[0])] = (
            "done (teacher, exported)" if ok else "teacher failed"
        )
        if not ok:
            print(
                f"teacher training or export failed (see {self.run_dir(TEACHER_CONFIG, self.seeds[0]) / 'fit.log'})"
            )
        return ok

    def order(self) -> list[tuple[str, int]]:
        """Seed-major; within a seed the rows that need the teacher come last."""
        first = [c for c in self.configs if not needs_teacher(c)]
        late = [c for c in self.configs if needs_teacher(c)]
        return [(c, s) for s in self.seeds for c in first + late]

    def run(self, ray: str | None = None) -> int:
        t0 = time.time()
        for c in self.configs:
            for s in self.seeds:
                self.status[(c, s)] = "pending"
        previous = signal.signal(signal.SIGTERM, self.stop)
        try:
            self._schedule(_RayTasks(ray, self.resources) if ray else _Threads(self.jobs))
        finally:
            signal.signal(signal.SIGTERM, previous)
        if self.stopping.is_set():
            print(
                "stopped by SIGTERM: the interrupted runs keep their last.ckpt; rerun the "
                "same command to resume",
                flush=True,
            )
            return EXIT_TERMINATED
        failed = [k for k, v in self.status.items() if not v.startswith("done")]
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

    def _schedule(self, pool: _Pool) -> None:
        """Train the teacher first; keep ``pool.capacity`` runs going, each time starting the
        first run in :meth:`order` that can start (those needing the teacher's export once it
        exists, the teacher's own row once it is trained); record each status as it ends."""
        self._pool = pool
        teacher_key = (TEACHER_CONFIG, self.seeds[0])
        queue = self.order()
        gated = {k for k in queue if needs_teacher(k[0])}
        if gated and teacher_key in queue:
            gated.add(teacher_key)  # the teacher's own run: evaluated once it is trained
        pending, teacher_handle = {}, None
        if gated:
            teacher_handle = pool.submit(_task_teacher, self)
            pending[teacher_handle] = teacher_key

        def fill() -> None:
            while len(pending) < pool.capacity and not self.stopping.is_set():
                key = next((k for k in queue if k not in gated), None)
                if key is None:
                    return
                queue.remove(key)
                pending[pool.submit(_task_run_one, self, *key)] = key
                self.status[key] = "submitted"

        fill()
        self.print_table()
        while pending:
            handle = pool.wait_one(list(pending))
            key = pending.pop(handle)
            try:
                self.status[key] = pool.result(handle)
            except Exception as exc:  # failed (after Ray's retry): its own status or the error
                self.status[key] = str(getattr(exc, "cause", exc))[-300:]
            if teacher_handle is not None and key == teacher_key:
                teacher_handle = None
                if self.status[key].startswith("done"):
                    gated = set()
                else:
                    self.status[key] = f"teacher failed: {self.status[key]}"
                    for k in gated - {key}:
                        self.status[k] = "skipped (no teacher)"
                    queue = [k for k in queue if k not in gated]
            fill()
            self.print_table()

    def print_table(self) -> None:
        with _PRINT:
            self._print_table()

    def _print_table(self) -> None:
        width = max(len(c) for c in self.configs) + 2
        lines = [f"{'config':<{width}}" + "".join(f"seed {s:<28}" for s in self.seeds)]
        for c in self.configs:
            lines.append(
                f"{c:<{width}}" + "".join(f"{self.status.get((c, s), ''):<33}" for s in self.seeds)
            )
        print("\n".join(lines), flush=True)


def _task_run_one(ladder: Ladder, cid: str, seed: int) -> str:
    status = ladder.run_one(cid, seed)
    if not status.startswith("done"):
        raise RunFailed(status)
    return status


def _task_teacher(ladder: Ladder) -> str:
    if not ladder.teacher():
        raise RunFailed(ladder.status[(TEACHER_CONFIG, ladder.seeds[0])])
    return ladder.status[(TEACHER_CONFIG, ladder.seeds[0])]


class _Pool:
    """Where the ladder's runs execute: submit, wait for one, take its result; at most
    ``capacity`` submitted at a time."""

    capacity: int

    def submit(self, fn, *args): ...
    def wait_one(self, handles: list): ...
    def result(self, handle) -> str: ...
    def cancel(self) -> None:
        """Stop the submitted runs that this process cannot signal itself."""


class _Threads(_Pool):
    """``jobs`` runs at a time on this machine (each run is its own subprocesses)."""

    def __init__(self, jobs: int):
        self.capacity = jobs
        self.executor = ThreadPoolExecutor(max_workers=jobs)

    def submit(self, fn, *args):
        return self.executor.submit(fn, *args)

    def wait_one(self, handles: list):
        return next(iter(futures.wait(handles, return_when=futures.FIRST_COMPLETED).done))

    def result(self, handle) -> str:
        return handle.result()


class _RayTasks(_Pool):
    """Ray tasks declaring the run's CPUs and GPUs, each retried once on failure."""

    def __init__(self, address: str, r: Resources):
        from datamodules.parallel import init_ray

        self.ray = init_ray(address)
        self.capacity = sys.maxsize  # every run at once: Ray places them by their resources
        self.options = {
            "num_cpus": r.cpus,
            "num_gpus": r.gpus * (r.devices or 1),
            "max_retries": 1,
            "retry_exceptions": True,
        }
        self.submitted: list = []

    def submit(self, fn, *args):
        handle = self.ray.remote(fn).options(**self.options).remote(*args)
        self.submitted.append(handle)
        return handle

    def wait_one(self, handles: list):
        return self.ray.wait(handles, num_returns=1)[0][0]

    def cancel(self) -> None:
        for handle in self.submitted:
            self.ray.cancel(handle)  # a no-op for finished tasks

    def result(self, handle) -> str:
        return self.ray.get(handle)


def _best_val_fde(run: Path) -> float | None:
    import csv

    path = run / "metrics.csv"
    if not path.exists():
        return None
    vals = [float(r["val/fde"]) for r in csv.DictReader(path.open()) if r.get("val/fde")]
    return min(vals) if vals else None


@command
def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    fit_args = argv[argv.index("--") + 1 :] if "--" in argv else []
    argv = argv[: argv.index("--")] if "--" in argv else argv
    p = argparse.ArgumentParser(prog="python -m lit_modules.ladder", description=__doc__)
    p.add_argument("--configs", nargs="+", default=["all"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--preset", default="cpu", choices=["cpu", "paper"])
    p.add_argument(
        "--recipe",
        help="a named recipe laid over every row's config (configs/<preset>/recipes/): "
        + "; ".join(f"{p}: {', '.join(r)}" for p, r in RECIPES.items() if r),
    )
    p.add_argument("--data", required=True, help="dataset root")
    p.add_argument("--out", required=True, help="ladder directory (runs, records, results.json)")
    p.add_argument(
        "--generate", help="embedded preset to generate at --data when it holds no dataset"
    )
    p.add_argument(
        "--ray",
        nargs="?",
        const="local",
        metavar="ADDRESS",
        help="run every fit as a Ray task: 'auto', a cluster address, or none for a local cluster",
    )
    p.add_argument("--cpus-per-run", type=int, help="CPUs per fit (default: the preset's)")
    p.add_argument(
        "--gpus-per-run", type=float, help="GPUs per device of a fit (default: the preset's)"
    )
    p.add_argument("--devices", type=int, help="devices per fit (DDP when > 1): --trainer.devices")
    p.add_argument(
        "--split",
        default="test",
        choices=["test", "val"],
        help="where best checkpoints are evaluated: test (once, the protocol) or val (a "
        "recipe search, the test split untouched)",
    )
    p.add_argument(
        "--closed-loop",
        action="store_true",
        help="drive every deployable row's best checkpoint on the split's routes after its "
        "evaluation (python -m lit_modules.drive), and the expert-waypoint and "
        "constant-velocity references once",
    )
    p.add_argument(
        "--jobs",
        type=int,
        help="runs at a time without --ray (default: this machine's CPUs / CPUs per run)",
    )
    args = p.parse_args(argv)
    if args.recipe and args.recipe not in RECIPES[args.preset]:
        known = ", ".join(RECIPES[args.preset]) or "none"
        p.error(f"the {args.preset} preset has no recipe {args.recipe!r} (it has: {known})")
    ladder = Ladder(
        resolve_configs(args.configs),
        args.seeds,
        args.preset,
        args.data,
        args.out,
        fit_args,
        args.generate,
        Resources.for_preset(args.preset, args.cpus_per_run, args.gpus_per_run, args.devices),
        args.jobs,
        args.split,
        args.closed_loop,
        args.recipe,
    )
    return ladder.run(args.ray)


if __name__ == "__main__":
    sys.exit(main())
