"""Time-to-accuracy: training wall-clock for a row to reach a validation FDE, by recipe.

Each recipe is one ``python -m lit_modules.fit`` of the same row and seed on the same data
(``--data``, e.g. the full ``mini``), one after the other on an otherwise idle machine,
each with ``OMP_NUM_THREADS`` of ``--threads`` (default 1: the ladder's layout, one core
per fit). Full validation runs every ``--val-every`` steps; the training clock
(``time/train_s`` beside ``val/fde`` in ``metrics.csv``, full validations excluded) at the
first validation at or below ``--target`` is the time-to-accuracy. Every run trains its
whole ``--max-steps`` (so the runs also compare at equal steps) unless ``--stop-at-target``;
``--jobs 2`` runs two single-threaded fits side by side (the ladder's layout). Recipes:

* ``today``: the step and recipe the published ladder ran (``results/mini-cpu``): the
  ``cpu`` preset's MobileNetV3 from scratch, the gradient through every history frame,
  the per-parameter AdamW loop, scaled sidecar terms, images decoded at every step;
* ``preset``: the ``cpu`` preset as it stands;
* ``preset-scratch``: the preset's step with its encoder from scratch (no pretrained
  weights, no frozen stages).

    python benchmarks/time_to_accuracy.py --data data/mini [--config plain_wp] [--target 3.076]
        [--recipes today preset] [--val-every 400] [--max-steps 2400] [--jobs 1] [--out DIR]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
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
        "--model.config.encoder.frozen_stages",
        "0",
        "--model.fused_adamw",
        "false",
        "--data.config.cache.frozen_features",
        "false",
    ],
    "preset": [],
    "preset-scratch": [
        "--model.config.encoder.pretrained_path",
        "null",
        "--model.config.encoder.frozen_stages",
        "0",
        "--data.config.cache.frozen_features",
        "false",
    ],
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
    cmd += ["--data.config.root", str(args.data), "--trainer.default_root_dir", str(out)]
    cmd += ["--trainer.max_steps", str(args.max_steps), "--trainer.max_epochs", "-1"]
    cmd += ["--trainer.val_check_interval", str(args.val_every)]
    cmd += ["--data.config.eval_sample_interval", "2", "--trainer.enable_progress_bar", "false"]
    cmd += ["--run.early_stop_patience", "1000000", "--run.resume", "false"]
    # No subset validations (the training clock would count them) and the same checkpoints.
    cmd += [
        "--run.subset_val_every_n_steps",
        "0",
        "--run.checkpoint_every_n_steps",
        str(args.val_every),
    ]
    cmd += [*RECIPES[recipe], *(stop_at(args.target[0]) if args.stop_at_target else [])]
    env = {**os.environ, "OMP_NUM_THREADS": str(args.threads)}
    t0 = time.perf_counter()
    with open(out.parent / f"{recipe}.log", "w") as log:
        rc = subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env).returncode
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"{recipe}: fit failed, see {out.parent / f'{recipe}.log'}")
    reached = {t: first_reaching(out / "metrics.csv", t) for t in args.target}
    b = best(out / "metrics.csv")
    return {"recipe": recipe, "reached": reached, "best": b, "wall_s": wall}


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--config", default="plain_wp")
    p.add_argument(
        "--target",
        type=float,
        nargs="+",
        default=[3.076, 2.983],
        help="validation FDEs (m) to reach (the first also stops a run with --stop-at-target)",
    )
    p.add_argument("--stop-at-target", action="store_true")
    p.add_argument("--jobs", type=int, default=1, help="fits side by side")
    p.add_argument("--recipes", nargs="+", default=list(RECIPES), choices=list(RECIPES))
    p.add_argument("--val-every", type=int, default=400)
    p.add_argument("--max-steps", type=int, default=2400)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/time_to_accuracy"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda r: run(r, args, args.out / r), args.recipes))
    layout = f"{args.threads} thread(s) per fit, {args.jobs} fit(s) at a time"
    print(f"{args.config}, {layout}")
    for t in args.target:
        print(f"\ntarget val FDE {t} m")
        print(
            "| recipe | reached at step | val FDE there | training time (s) | best val FDE (step) |"
        )
        print("|---|---|---|---|---|")
        for r in results:
            hit = r["reached"][t]
            where = f"{hit[0]} | {hit[1]:.3f} | {hit[2]:.0f}" if hit else "– | – | –"
            print(f"| {r['recipe']} | {where} | {r['best'][1]:.3f} ({r['best'][0]}) |")
        base = results[0]["reached"][t]
        for r in results[1:]:
            if base and r["reached"][t]:
                ratio = r["reached"][t][2] / base[2]
                print(f"{r['recipe']} / {results[0]['recipe']}: {ratio:.2f}x the time")
    (args.out / "time_to_accuracy.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
