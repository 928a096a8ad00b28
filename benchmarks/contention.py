"""What one competing busy process costs a training step, by thread layout.

On a small shared machine another process often takes a core (a test run, a notebook, a
second fit). An OpenMP team of two threads then waits at every parallel region for the
thread that shares its core, which turns each of a step's thousands of small operators
into a scheduler time slice. This measures, for each layout, the step time alone and
beside ``python -c "while True: pass"`` (one busy process per ``--competitors``):

* ``loop T``: the training step of ``train_throughput.py`` (synthetic batches) in one
  process with ``OMP_NUM_THREADS=T``, with the OpenMP runtime's wait policy (spin a while,
  then sleep) and with ``OMP_WAIT_POLICY=PASSIVE`` (sleep at once: the package's default);
* ``fit …``: the real ``python -m lit_modules.fit`` (loader, Lightning, callbacks) on a
  few routes, its per-step time from two run lengths (the difference removes start-up),
  with one process of T threads or with DDP over two single-threaded processes (gloo).

    python benchmarks/contention.py [--config plain_wp] [--layouts loop1 loop2 ...]
        [--data DIR] [--routes 6] [--competitors 1]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
BUSY = "while True: pass"
# The OpenMP runtime's own wait policy (spin, then sleep): an empty value, which libgomp
# ignores (with a warning) and the package's PASSIVE default (lit_modules/__init__.py)
# does not replace.
RUNTIME = {"OMP_WAIT_POLICY": ""}
PASSIVE = {"OMP_WAIT_POLICY": "PASSIVE"}
# name: (kind, OpenMP threads, extra environment, DDP processes)
LAYOUTS = {
    "loop1": ("loop", 1, RUNTIME, 1),
    "loop2": ("loop", 2, RUNTIME, 1),
    "loop2-passive": ("loop", 2, PASSIVE, 1),
    "fit1": ("fit", 1, PASSIVE, 1),
    "fit2": ("fit", 2, RUNTIME, 1),
    "fit2-passive": ("fit", 2, PASSIVE, 1),
    "fit-ddp2x1": ("fit", 1, PASSIVE, 2),
}


@contextlib.contextmanager
def competitors(n: int):
    procs = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(n)]
    try:
        time.sleep(0.5 if n else 0.0)
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def loop_step_s(config: str, threads: int, env: dict, steps: int) -> float:
    one = json.dumps(["cpu", config, "preset", ["synthetic"], None])
    cmd = [sys.executable, str(BENCH / "train_throughput.py"), "--one", one]
    cmd += ["--steps", str(steps), "--rounds", "3"]
    out = subprocess.run(
        cmd, capture_output=True, text=True, env={**env, "OMP_NUM_THREADS": str(threads)}
    )
    if out.returncode != 0:
        raise SystemExit(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])[0]["step_s"]


def fit_wall_s(config: str, steps: int, procs: int, env: dict, data, out: Path) -> float:
    cmd = [sys.executable, "-m", "lit_modules.fit", "--config", f"configs/cpu/{config}.yaml"]
    cmd += ["--data.config.root", str(data.root), "--data.config.labels.dir", str(data.labels_dir)]
    cmd += ["--data.config.cache.dir", str(data.cache_dir), "--data.config.generate_preset", "null"]
    cmd += ["--data.config.splits.ratio", "[0.7, 0.15, 0.15]"]
    cmd += ["--data.config.labels.build", "false"]
    cmd += ["--trainer.max_steps", str(steps), "--trainer.limit_val_batches", "0"]
    cmd += ["--run.subset_val_every_n_steps", "0", "--run.checkpoint_every_n_steps", "100000"]
    cmd += ["--trainer.enable_progress_bar", "false", "--trainer.default_root_dir", str(out)]
    if procs > 1:
        cmd += ["--trainer.accelerator", "cpu", "--trainer.devices", str(procs)]
        cmd += ["--trainer.strategy", "ddp", "--data.config.loader.batch_size", str(16 // procs)]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env)
    if res.returncode != 0:
        raise SystemExit(res.stdout[-1500:] + res.stderr[-1500:])
    return time.perf_counter() - t0


def fit_step_s(config: str, threads: int, env: dict, procs: int, data, steps: int) -> float:
    env = {**env, "OMP_NUM_THREADS": str(threads)}
    with tempfile.TemporaryDirectory() as tmp:
        short = fit_wall_s(config, steps, procs, env, data, Path(tmp) / "a")
        long = fit_wall_s(config, 3 * steps, procs, env, data, Path(tmp) / "b")
    return (long - short) / (2 * steps)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--config", default="plain_wp")
    p.add_argument("--layouts", nargs="+", default=list(LAYOUTS), choices=list(LAYOUTS))
    p.add_argument("--competitors", type=int, default=1)
    p.add_argument("--steps", type=int, default=10, help="steps per timed loop round")
    p.add_argument("--fit-steps", type=int, default=40, help="steps of the short fit")
    p.add_argument("--data", type=Path, help="an existing dataset root (read only)")
    p.add_argument("--routes", type=int, default=6)
    args = p.parse_args()
    base_env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY",)}
    with contextlib.ExitStack() as stack:
        data = None
        if any(LAYOUTS[n][0] == "fit" for n in args.layouts):
            sys.path.insert(0, str(BENCH))
            from bench_data import bench_data

            from datamodules.frame_cache.store import CacheKey
            from lit_modules.presets import render

            d = render(args.config, "cpu")["data"]["config"]
            key = CacheKey(tuple(d["image_size"]), tuple(d["views"]))
            data = stack.enter_context(bench_data(args.data, args.routes, 2, key))
        print(f"{os.cpu_count()} CPUs, {args.config}, {args.competitors} busy competitor(s)")
        print("| layout | alone (s/step) | with competitor (s/step) | slowdown | samples/s alone |")
        print("|---|---|---|---|---|")
        for name in args.layouts:
            kind, threads, extra, procs = LAYOUTS[name]
            env = {**base_env, **extra}
            times = []
            for n in (0, args.competitors):
                with competitors(n):
                    if kind == "loop":
                        times.append(loop_step_s(args.config, threads, env, args.steps))
                    else:
                        times.append(fit_step_s(args.config, threads, env, procs, data, args.fit_steps))  # fmt: skip
            alone, loaded = times
            print(
                f"| {name} | {alone:.3f} | {loaded:.3f} | {loaded / alone:.2f}× | {16 / alone:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
