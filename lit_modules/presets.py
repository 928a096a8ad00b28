"""The control ladder (DESIGN §8) and the two presets, from which ``configs/`` is written.

``python -m lit_modules.presets`` rewrites ``configs/<preset>/<id>.yaml``; a test checks
that the committed files equal what this module renders, so the YAML and the table never
drift apart.
"""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path

import yaml

from datamodules.constants import N_SLOTS, K
from datamodules.splits import PAPER_RATIO
from lit_modules.config import LossWeights
from lit_modules.interfaces import get_interface

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
RU = {"obj": 1.0, "attr": 0.5, "sel": 1.0, "dyn": 1.0}
TEACHER = {"wpd": 0.05, "final": 0.05}


class Role(StrEnum):
    """What a row is in the paper's comparison.

    ``student``: a camera-first row with the road-user sidecar supervision under test (the
    RU-sidecar rows and their ablations). ``control``: a camera-first row without sidecar
    losses that the students are read against (the plain baseline, the reweighted and
    shuffled-teacher controls, the waypoint students). ``blind``: deployable without the
    cameras (ego status, constant velocity): what the cameras add. ``teacher``: the
    simulator-state model whose exported waypoints the teacher-aligned rows learn from.
    ``privileged``: given the exact simulator state of the road users (non-deployable).
    ``oracle``: given the sidecar's hindsight selection of the relevant actors
    (non-deployable).
    """

    STUDENT = "student"
    CONTROL = "control"
    BLIND = "blind"
    TEACHER = "teacher"
    PRIVILEGED = "privileged"
    ORACLE = "oracle"


@dataclass(frozen=True)
class LadderRow:
    """One row of the control ladder.

    Args:
        id: the config id (``configs/<preset>/<id>.yaml``, records, report rows).
        name: the row's name in the paper's table (``†``: non-deployable diagnostic).
        interface: the model interface (``lit_modules.models``).
        role: what the row is in the comparison (:class:`Role`).
        lambdas: loss weights beyond λ_wp = 1.
        teacher: teacher targets: ``none``, ``valid`` or ``shuffled``.
        control: the row it is paired against in the route-paired comparison beyond the
            baseline (RU-sidecar rows: the matched waypoint student of the same teacher
            regime), or ``None``.
        in_paper: a row of the paper's table (the others are references reported with it).
        ablates: the full recipe this row removes one loss from (the targeted ablations),
            paired against it in the route-paired comparison of what the loss is worth.
    """

    id: str
    name: str
    interface: str
    role: Role
    lambdas: dict[str, float] = field(default_factory=dict)
    teacher: str = "none"
    control: str | None = None
    in_paper: bool = True
    ablates: str | None = None

    @property
    def needs_teacher(self) -> bool:
        return self.teacher != "none"


_ROWS = (
    LadderRow("plain_wp", "Plain waypoint-only RGB", "plain", Role.CONTROL),
    LadderRow("fwd_final", "Forward/final weighted RGB", "plain", Role.CONTROL, {"fwd": 0.5}),
    LadderRow(
        "shuffled_teacher",
        "Shuffled-teacher control",
        "student",
        Role.CONTROL,
        {"fwd": 0.5, **TEACHER},
        "shuffled",
    ),
    LadderRow(
        "wp_student",
        "Waypoint student, no teacher (matched ctrl.)",
        "student",
        Role.CONTROL,
        {"fwd": 0.5},
    ),
    LadderRow(
        "wp_student_teacher",
        "Waypoint student, teacher-aligned",
        "student",
        Role.CONTROL,
        {"fwd": 0.5, **TEACHER},
        "valid",
    ),
    LadderRow(
        "ru_sidecar",
        "RU-sidecar, no teacher",
        "student",
        Role.STUDENT,
        {**RU, "fwd": 0.5},
        control="wp_student",
    ),
    LadderRow(
        "ru_no_dyn",
        "RU-sidecar, no actor-future loss",
        "student",
        Role.STUDENT,
        {**RU, "dyn": 0.0, "fwd": 0.5},
        control="wp_student",
        ablates="ru_sidecar",
    ),
    LadderRow(
        "ru_no_sel",
        "RU-sidecar, no selector loss",
        "student",
        Role.STUDENT,
        {**RU, "sel": 0.0, "fwd": 0.5},
        control="wp_student",
        ablates="ru_sidecar",
    ),
    LadderRow(
        "ru_sidecar_teacher",
        "RU-sidecar, teacher-aligned",
        "student",
        Role.STUDENT,
        {**RU, "fwd": 0.5, **TEACHER},
        "valid",
        control="wp_student_teacher",
    ),
    LadderRow(
        "oracle_selected",
        "Oracle sidecar-selected actor diagnostic†",
        "oracle",
        Role.ORACLE,
        {"fwd": 0.5},
    ),
    LadderRow(
        "sim_state_dyn",
        "Simulator-state actor-dynamics diagnostic†",
        "sim_state_dyn",
        Role.PRIVILEGED,
        {"fwd": 0.5},
    ),
    # Not rows of the paper's table but needed by, or reported with, it.
    LadderRow(
        "sim_state",
        "Simulator-state teacher†",
        "sim_state",
        Role.TEACHER,
        {"fwd": 0.5},
        in_paper=False,
    ),
    LadderRow(
        "sim_state_ru",
        "Simulator-state, road users only†",
        "sim_state_ru",
        Role.PRIVILEGED,
        {"fwd": 0.5},
        in_paper=False,
    ),
    LadderRow("ego_status", "Ego-status only (blind)", "ego_status", Role.BLIND, in_paper=False),
    LadderRow("const_vel", "Constant velocity", "const_vel", Role.BLIND, in_paper=False),
)
ALL: dict[str, LadderRow] = {r.id: r for r in _ROWS}
BASELINE = "plain_wp"  # every relative reduction and route-paired Δ is against it
PRIMARY = "ru_sidecar"  # the row of the paper's main claim
CONTROL = ALL[PRIMARY].control  # its matched control
LADDER = {k: r for k, r in ALL.items() if r.in_paper}
TEACHER_CONFIG = next(k for k, r in ALL.items() if r.role is Role.TEACHER)
TEACHER_FILE = "teacher.parquet"

PRESETS = {
    "paper": {
        "encoder": {"backbone": "convnext_tiny"},
        "planner": {
            "hidden": 512,
            "layers": 8,
            "heads": 8,
            "mlp_ratio": 4.0,
            "dropout": 0.1,
            "slot_layers": 3,
        },
        "data": {
            "root": "data/lmdrive",
            "image_size": [224, 224],
            "history": 3,
            "sample_interval": 1,
            "eval_sample_interval": 1,
            "subset_val_size": 4096,
            "loader": {"batch_size": 128, "num_workers": 8, "pin_memory": True},
            "cache": {"frozen_features": False},
        },
        "trainer": {
            "max_steps": 50000,
            "max_epochs": 12,
            "precision": "bf16-mixed",
            # Full validation every 2k steps (not only at epoch ends, ~25.6k steps apart at
            # batch 128), so best-by-validation and plateau stopping act within 50k steps.
            "val_check_interval": 2000,
            "check_val_every_n_epoch": None,
        },
        "run": {
            "checkpoint_every_n_steps": 1000,
            "subset_val_every_n_steps": 1000,
            "early_stop_patience": 4,
        },
        # What one fit declares to the ladder's Ray scheduler (per device).
        "resources": {"num_cpus": 8, "num_gpus": 1},
        # The paper's recipe: constant learning rate, sidecar regression in metres.
        "recipe": {"lr_schedule": "constant", "warmup_steps": 0, "scaled_sidecar_losses": False},
    },
    "cpu": {
        # The embedded pretrained LCNet-0.35 (weights/, python -m lit_modules.pretrain), its
        # first three feature stages (to 1/8 resolution) fixed, the gradient through the
        # newest history frame only: the faster step of benchmarks/train_throughput.py.
        "encoder": {
            "backbone": "lcnet_035",
            "pretrained_path": "weights/lcnet_035_pretrained.safetensors",
            "history_grad": False,
            "frozen_stages": 3,
        },
        "planner": {
            "hidden": 128,
            "layers": 2,
            "heads": 4,
            "mlp_ratio": 4.0,
            "dropout": 0.1,
            "slot_layers": 1,
        },
        "data": {
            "root": "data/quick",
            "image_size": [128, 96],
            "history": 2,
            "sample_interval": 2,
            "eval_sample_interval": 10,
            "subset_val_size": 256,
            # With the frame cache a batch costs ~4 ms to assemble in the training process;
            # loader workers would only take CPU from the model on a small machine.
            "loader": {"batch_size": 16, "num_workers": 0, "pin_memory": False},
            # The frozen stages' output read from the frozen-feature cache (lit_modules/
            # frozen_features.py) instead of recomputed at every step.
            "cache": {"frozen_features": True},
        },
        "trainer": {
            "max_steps": 1200,
            "max_epochs": 12,
            "precision": "32-true",
            "val_check_interval": 400,
            "check_val_every_n_epoch": None,
        },
        "run": {
            "checkpoint_every_n_steps": 400,
            "subset_val_every_n_steps": 200,
            "early_stop_patience": 3,
        },
        # Two single-threaded fits side by side train 1.4x faster than one on both cores.
        "resources": {"num_cpus": 1, "num_gpus": 0},
        "recipe": {"lr_schedule": "constant", "warmup_steps": 0, "scaled_sidecar_losses": False},
    },
}


# The embedded dataset a preset's fit generates where its root holds none (``fit
# --data.config.generate_preset``); the paper preset trains on LMDrive's data only.
GENERATED_DATA: dict[str, str] = {"cpu": "quick"}

# Named recipes: partial configs laid over a row's (``fit --config ROW --config RECIPE``,
# ``ladder --recipe NAME``), the same for every row of the ladder.
RECIPES: dict[str, dict[str, dict]] = {
    "cpu": {
        # C4 of results/mini-cpu-v3/recipe.md, frozen on validation (seed 0): every row
        # trained at 2e-4, the rate halved after five full validations (1,000 steps
        # apart) without a better FDE, at most three times, and stopped after ten without
        # one once its best is at most 0.8 of its steps (the convergence rule); sidecar
        # terms scaled. The budget, 150,000 steps, is 1.6 times the longest stop measured.
        "converged": {
            "trainer": {"max_steps": 150000, "max_epochs": -1, "val_check_interval": 1000},
            "model": {"config": {"losses": {"scaled": True}}},
            "data": {"config": {"eval_sample_interval": 2}},
            "run": {
                "checkpoint_every_n_steps": 1000,
                "subset_val_every_n_steps": 0,
                "early_stop_patience": 10,
                "lr_decays": 3,
                "lr_decay_patience": 4,
            },
        },
    },
    "paper": {},
}


def recipe_path(name: str, preset: str) -> Path:
    return CONFIGS / preset / "recipes" / f"{name}.yaml"


def render(config_id: str, preset: str, seed: int = 0) -> dict:
    """The full LightningCLI config of one ladder row in one preset."""
    row = ALL[config_id]
    interface, lambdas, teacher = row.interface, row.lambdas, row.teacher
    p = PRESETS[preset]
    losses = {**asdict(LossWeights()), "scaled": p["recipe"]["scaled_sidecar_losses"]}
    losses.update(lambdas)
    if not get_interface(interface).trainable:
        losses["wp"] = 0.0  # nothing to train
    d = p["data"]
    data = {
        "root": d["root"],
        "generate_preset": GENERATED_DATA.get(preset),
        "labels": {"dir": None, "build": True, "workers": 2},
        "splits": {"mode": "route", "ratio": [round(r, 6) for r in PAPER_RATIO], "seed": 0},
        "image_size": d["image_size"],
        "views": ["front", "left", "right", "rear"],
        "history": d["history"],
        "sample_interval": d["sample_interval"],
        "eval_sample_interval": d["eval_sample_interval"],
        "sidecar_in_eval": True,
        "seed": seed,
        "subset_val_size": d["subset_val_size"],
        "loader": {**d["loader"]},
        "teacher": {
            "mode": teacher,
            "file": f"runs/{preset}/{TEACHER_CONFIG}/{TEACHER_FILE}" if teacher != "none" else None,
        },
        "cache": {"enabled": True, "dir": None, **d["cache"]},
    }
    return {
        "seed_everything": seed,
        "trainer": {
            "default_root_dir": f"runs/{preset}/{config_id}/seed{seed}",
            "accelerator": "auto",
            "devices": 1,
            "gradient_clip_val": 1.0,
            "log_every_n_steps": 10,
            **p["trainer"],
        },
        "model": {
            "config": {
                "config_id": config_id,
                "interface": interface,
                "encoder": {
                    "backbone": p["encoder"]["backbone"],
                    "pretrained_path": p["encoder"].get("pretrained_path"),
                    "history_grad": p["encoder"].get("history_grad", True),
                    "frozen_stages": p["encoder"].get("frozen_stages", 0),
                },
                "planner": p["planner"],
                "losses": losses,
                "n_slots": N_SLOTS,
                "k": K,
            },
            "lr": 2.0e-4,
            "weight_decay": 1.0e-4,
            "lr_schedule": p["recipe"]["lr_schedule"],
            "warmup_steps": p["recipe"]["warmup_steps"],
            "fused_adamw": True,
        },
        "data": {"config": data},
        "run": {**p["run"], "resume": True},
    }


def header(config_id: str, preset: str) -> str:
    name = ALL[config_id].name
    return f"# {name} ({config_id}), {preset} preset. Written by python -m lit_modules.presets.\n"


def config_path(config_id: str, preset: str) -> Path:
    return CONFIGS / preset / f"{config_id}.yaml"


def write_all() -> list[Path]:
    out = []
    for preset in PRESETS:
        for cid in ALL:
            path = config_path(cid, preset)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(
                header(cid, preset) + yaml.safe_dump(render(cid, preset), sort_keys=False)
            )
            out.append(path)
        for name, recipe in RECIPES[preset].items():
            path = recipe_path(name, preset)
            path.parent.mkdir(parents=True, exist_ok=True)
            head = (
                f"# The {name} recipe, {preset} preset. Written by python -m lit_modules.presets.\n"
            )
            path.write_text(head + yaml.safe_dump(recipe, sort_keys=False))
            out.append(path)
    return out


if __name__ == "__main__":
    for p in write_all():
        print(p.relative_to(CONFIGS.parent))
    sys.exit(0)
