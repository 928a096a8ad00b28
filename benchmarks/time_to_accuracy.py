"""Time-to-accuracy: training wall-clock for a row to reach a validation FDE, by recipe.

Each recipe is one ``python -m lit_modules.fit`` of the same row and seed on the same data
(``--data``, e.g. the full ``mini``), one after the other on an otherwise idle machine,
each with ``OMP_NUM_THREADS`` of ``--threads`` (default 1: the ladder's layout, one core
per fit). Full validation runs every ``--val-every`` steps; the training clock
(``time/train_s`` beside ``val/fde`` in ``metrics.csv``, full validations excluded) at the
first validation at or below ``--target`` is the time-to-accuracy. A run stops there
(``--trainer.max_steps`` is its budget). Recipes:

* ``today``: the step and recipe the published ladder ran (``results/mini-cpu``): the
  ``cpu`` preset's MobileNetV3 from scratch, the gradient through every history frame,
  the per-parameter AdamW loop, 2,400 steps, scaled sidecar terms;
* ``preset``: the ``cpu`` preset as it stands.

    python benchmarks/time_to_accuracy.py --data data/mini [--config plain_wp] [--target 2.983]
        [--recipes today preset] [--val-every 400] [--max-steps 2400] [--out DIR]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RECIPES = {
    "today": [
        "--model.config.encoder.backbone",
        "mobilenetv3_small_050",
        "--model.config.encoder.pretrained_path",
        "null",
        "--model.config.encoder.history_grad",
        "true",
        "--model.config.losses.scaled",
        "true",
        "--model.fused_adamw",
        "false",
    ],
    "preset": [],
}


def first_reaching(metrics: Path, target: float) -> tuple[int, float, float] | None:
    """(step, val FDE, training seconds) of the first validation at or below ``target``."""
    with metrics.open() as f:
        rows = [r for r in csv.DictReader(f) if r.get("val/fde") and r.get("time/train_s")]
    for r in sorted(rows, key=lambda r: int(r["step"])):
        if float(r["val/fde"]) <= target:
            return int(r["step"]) + 1, float(r["val/fde"]), float(r["time/train_s"])
    return None


def best(metrics: Path) -> tuple[int, float, float]:
    with metrics.open() as f:
        rows = [r for r in csv.DictReader(f) if r.get("val/fde") and r.get("time/train_s")]
    r = min(rows, key=lambda r: float(r["val/fde"]))
    return int(r["step"]) + 1, float(r["val/fde"]), float(r["time/train_s"])


def stop_at(target: float) -> list[str]:
    """Fit arguments adding Lightning's early stop once ``val/fde`` reaches ``target``."""
    spec = {
        "class_path": "lightning.pytorch.callbacks.EarlyStopping",
        "init_args": {"monitor": "val/fde", "stopping_threshold": target, "patience": 10**6},
    }
    return ["--trainer.callbacks+", json.dumps(spec)]


def run(recipe: str, args, out: Path) -> dict:
    cmd = [sys.executable, "-m", "lit_modules.fit", "--config", f"configs/cpu/{args.config}.yaml"]
    cmd += ["--data.root", str(args.data), "--trainer.default_root_dir", str(out)]
    cmd += ["--trainer.max_steps", str(args.max_steps), "--trainer.max_epochs", "-1"]
    cmd += ["--trainer.val_check_interval", str(args.val_every)]
    cmd += ["--data.eval_sample_interval", "2", "--trainer.enable_progress_bar", "false"]
    cmd += ["--run.early_stop_patience", "1000000", "--run.resume", "false"]
    cmd += [*RECIPES[recipe], *stop_at(args.target)]
    env = {**os.environ, "OMP_NUM_THREADS": str(args.threads)}
    t0 = time.perf_counter()
    with open(out.parent / f"{recipe}.log", "w") as log:
        rc = subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env).returncode
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"{recipe}: fit failed, see {out.parent / f'{recipe}.log'}")
    reached = first_reaching(out / "metrics.csv", args.target)
    b = best(out / "metrics.csv")
    return {"recipe": recipe, "reached": reached, "best": b, "wall_s": wall}


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--config", default="plain_wp")
    p.add_argument("--target", type=float, default=2.983, help="validation FDE (m) to reach")
    p.add_argument("--recipes", nargs="+", default=list(RECIPES), choices=list(RECIPES))
    p.add_argument("--val-every", type=int, default=400)
    p.add_argument("--max-steps", type=int, default=2400)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/time_to_accuracy"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results = [run(r, args, args.out / r) for r in args.recipes]
    print(f"{args.config}, target val FDE {args.target} m, {args.threads} thread(s)")
    print("| recipe | reached at step | val FDE there | training time (s) | best val FDE (step) |")
    print("|---|---|---|---|---|")
    for r in results:
        reached = r["reached"]
        where = f"{reached[0]} | {reached[1]:.3f} | {reached[2]:.0f}" if reached else "– | – | –"
        print(f"| {r['recipe']} | {where} | {r['best'][1]:.3f} ({r['best'][0]}) |")
    if len(results) > 1 and all(r["reached"] for r in results):
        base = results[0]["reached"][2]
        for r in results[1:]:
            print(f"{r['recipe']} / {results[0]['recipe']}: {r['reached'][2] / base:.2f}× the time")
    (args.out / "time_to_accuracy.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
