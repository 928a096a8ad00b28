"""What a ladder runs and where: the config groups, each fit's resources, the run folders,
the ``fit`` command lines and the order of the runs."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from datamodules.files import atomic_write_text
from lit_modules.presets import (
    ALL,
    LADDER,
    PRESETS,
    TEACHER_FILE,
    config_path,
    recipe_path,
)

# The rows reported with the paper's table though not rows of it (the teacher among them).
REFERENCES = tuple(c for c, row in ALL.items() if not row.in_paper)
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
DONE = "DONE.json"  # in a run folder once its fit has finished: the run is skipped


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


class Plan:
    """The ladder's configs, seeds and settings, and what follows from them alone (no
    process is started here)."""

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

    def run_dir(self, cid: str, seed: int) -> Path:
        return self.out / "runs" / cid / f"seed{seed}"

    def _fit_command(self, cid: str, seed: int) -> list[str]:
        """The arguments of ``python -m lit_modules.fit`` for one (config, seed)."""
        cmd = [
            "--config",
            str(config_path(cid, self.preset)),
            *(["--config", str(recipe_path(self.recipe, self.preset))] if self.recipe else []),
            "--data.config.root",
            str(self.data),
            "--trainer.default_root_dir",
            str(self.run_dir(cid, seed)),
            "--seed_everything",
            str(seed),
            "--data.config.seed",
            str(seed),
        ]
        if self.generate:
            cmd += ["--data.config.generate_preset", self.generate]
        if self.resources.devices:
            cmd += ["--trainer.devices", str(self.resources.devices)]
        if needs_teacher(cid):
            cmd += ["--data.config.teacher.file", str(self.teacher_file)]
        return [*cmd, *self.fit_args]

    def _evaluate_command(self, ckpt: str | None, reference_config: Path | None) -> list[str]:
        """The arguments of ``python -m lit_modules.evaluate``: a trained row's best
        checkpoint, or a parameter-free reference's resolved config."""
        cmd = ["--split", self.split, "--out", str(self.records)]
        if ckpt:
            return [*cmd, "--ckpt", ckpt]
        return [*cmd, "--config", str(reference_config)]

    def _reference_config(self, cid: str, seed: int) -> Path:
        """The parameter-free reference's config resolved exactly as its ``fit`` call would
        be (same data, sample rule and overrides), so its records pair with the others'."""
        from lit_modules.fit import build_cli

        cli = build_cli(self._fit_command(cid, seed))
        path = self.run_dir(cid, seed) / "resolved.yaml"
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, cli.parser.dump(cli.config, format="yaml", skip_none=False))
        return path

    def order(self) -> list[tuple[str, int]]:
        """Seed-major; within a seed the rows that need the teacher come last."""
        first = [c for c in self.configs if not needs_teacher(c)]
        late = [c for c in self.configs if needs_teacher(c)]
        return [(c, s) for s in self.seeds for c in first + late]
