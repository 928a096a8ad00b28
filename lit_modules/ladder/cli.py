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
import sys

from datamodules.errors import command
from lit_modules.ladder.plan import Resources, resolve_configs
from lit_modules.ladder.run_all import Ladder
from lit_modules.presets import RECIPES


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
