"""The control ladder (DESIGN §8) and the two presets, from which ``configs/`` is written.

``python -m lit_modules.presets`` rewrites ``configs/<preset>/<id>.yaml``; a test checks
that the committed files equal what this module renders, so the YAML and the table never
drift apart.
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

from datamodules.splits import PAPER_RATIO

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
RU = {"obj": 1.0, "attr": 0.5, "sel": 1.0, "dyn": 1.0}
TEACHER = {"wpd": 0.05, "final": 0.05}

# id -> (paper row name, interface, λ (beyond λ_wp = 1), teacher targets)
LADDER: dict[str, tuple[str, str, dict[str, float], str]] = {
    "plain_wp": ("Plain waypoint-only RGB", "plain", {}, "none"),
    "fwd_final": ("Forward/final weighted RGB", "plain", {"fwd": 0.5}, "none"),
    "shuffled_teacher": (
        "Shuffled-teacher control",
        "student",
        {"fwd": 0.5, **TEACHER},
        "shuffled",
    ),
    "wp_student": ("Waypoint student, no teacher (matched ctrl.)", "student", {"fwd": 0.5}, "none"),
    "wp_student_teacher": (
        "Waypoint student, teacher-aligned",
        "student",
        {"fwd": 0.5, **TEACHER},
        "valid",
    ),
    "ru_sidecar": ("RU-sidecar, no teacher", "student", {**RU, "fwd": 0.5}, "none"),
    "ru_no_dyn": (
        "RU-sidecar, no actor-future loss",
        "student",
        {**RU, "dyn": 0.0, "fwd": 0.5},
        "none",
    ),
    "ru_no_sel": (
        "RU-sidecar, no selector loss",
        "student",
        {**RU, "sel": 0.0, "fwd": 0.5},
        "none",
    ),
    "ru_sidecar_teacher": (
        "RU-sidecar, teacher-aligned",
        "student",
        {**RU, "fwd": 0.5, **TEACHER},
        "valid",
    ),
    "oracle_selected": (
        "Oracle sidecar-selected actor diagnostic†",
        "oracle",
        {"fwd": 0.5},
        "none",
    ),
    "sim_state_dyn": (
        "Simulator-state actor-dynamics diagnostic†",
        "sim_state_dyn",
        {"fwd": 0.5},
        "none",
    ),
}
# Not rows of the paper's table but needed by, or reported with, it.
EXTRA: dict[str, tuple[str, str, dict[str, float], str]] = {
    "sim_state": ("Simulator-state teacher†", "sim_state", {"fwd": 0.5}, "none"),
    "ego_status": ("Ego-status only (blind)", "ego_status", {}, "none"),
    "const_vel": ("Constant velocity", "const_vel", {}, "none"),
}
ALL = {**LADDER, **EXTRA}
TEACHER_CONFIG = "sim_state"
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
            "batch_size": 128,
            "num_workers": 8,
            "pin_memory": True,
            "sample_interval": 1,
            "eval_sample_interval": 1,
            "subset_val_size": 4096,
        },
        "trainer": {
            "max_steps": 50000,
            "max_epochs": 12,
            "precision": "bf16-mixed",
            "val_check_interval": 1.0,
            "check_val_every_n_epoch": 1,
        },
        "run": {
            "checkpoint_every_n_steps": 1000,
            "subset_val_every_n_steps": 2000,
            "early_stop_patience": 4,
        },
        # What one fit declares to the ladder's Ray scheduler (per device).
        "resources": {"num_cpus": 8, "num_gpus": 1},
    },
    "cpu": {
        "encoder": {"backbone": "mobilenetv3_small_050"},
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
            "batch_size": 16,
            # With the frame cache a batch costs ~4 ms to assemble in the training process;
            # loader workers would only take CPU from the model on a small machine.
            "num_workers": 0,
            "pin_memory": False,
            "sample_interval": 2,
            "eval_sample_interval": 10,
            "subset_val_size": 256,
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
    },
}


def render(config_id: str, preset: str, seed: int = 0) -> dict:
    """The full LightningCLI config of one ladder row in one preset."""
    _, interface, lambdas, teacher = ALL[config_id]
    p = PRESETS[preset]
    losses = {
        "wp": 1.0,
        "obj": 0.0,
        "attr": 0.0,
        "sel": 0.0,
        "dyn": 0.0,
        "fwd": 0.0,
        "lat": 0.0,
        "wpd": 0.0,
        "final": 0.0,
        "fwdT": 0.0,
        "sel_rank": 0.0,
    }
    losses.update(lambdas)
    if interface == "const_vel":
        losses["wp"] = 0.0  # nothing to train
    data = {
        **p["data"],
        "labels_dir": None,
        "build_labels": True,
        "label_workers": 2,
        "generate_preset": "quick" if preset == "cpu" else None,
        "split_mode": "route",
        "split_ratio": [round(r, 6) for r in PAPER_RATIO],
        "split_seed": 0,
        "views": ["front", "left", "right", "rear"],
        "seed": seed,
        "teacher": teacher,
        "teacher_file": f"runs/{preset}/{TEACHER_CONFIG}/{TEACHER_FILE}"
        if teacher != "none"
        else None,
        "sidecar_in_eval": True,
        "cache": True,
        "cache_dir": None,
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
            "config_id": config_id,
            "interface": interface,
            "encoder": {"backbone": p["encoder"]["backbone"], "pretrained_path": None},
            "planner": p["planner"],
            "losses": losses,
            "n_slots": 16,
            "k": 5,
            "lr": 2.0e-4,
            "weight_decay": 1.0e-4,
        },
        "data": data,
        "run": {**p["run"], "resume": True},
    }


def header(config_id: str, preset: str) -> str:
    name = ALL[config_id][0]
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
    return out


if __name__ == "__main__":
    for p in write_all():
        print(p.relative_to(CONFIGS.parent))
    sys.exit(0)
