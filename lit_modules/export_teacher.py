"""``python -m lit_modules.export_teacher --ckpt PATH --splits train val test --out FILE``:
the simulator-state teacher's waypoints for every sample, keyed by ``sample_id``.

The DataModule of the checkpoint's own run (same root, splits and sample rule, unless
overridden with ``--data-root``) supplies the samples; the export is a Parquet table
(``sample_id``, ``split``, ``waypoints`` = 2·T floats), written atomically.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import torch

from datamodules.datamodule import LMDriveDataModule
from datamodules.errors import command
from lit_modules.checkpoint import load_module, run_datamodule
from lit_modules.config import ConfigError
from lit_modules.presets import ALL, TEACHER_CONFIG


def teacher_datamodule(
    run_config: str | dict | None, data_root: str | None = None, batch_size: int | None = None
) -> LMDriveDataModule:
    """The teacher run's DataModule with the training sample rule on every split, so that
    the export covers every training sample."""
    dm = run_datamodule(run_config, {"root": data_root, "loader.eval_batch_size": batch_size})
    return LMDriveDataModule(replace(dm.config, eval_sample_interval=dm.config.sample_interval))


@torch.no_grad()
def export(
    ckpt: Path, splits: list[str], out: Path, data_root: str | None = None, batch_size: int = 64
) -> int:
    module, entry = load_module(ckpt)
    teacher = ALL[TEACHER_CONFIG]  # the ladder's row whose role is the teacher
    if module.cfg.interface != teacher.interface:
        raise ConfigError(
            f"{ckpt} holds {module.cfg.config_id!r} ({module.cfg.interface}); the teacher is "
            f"the {teacher.id} configuration"
        )
    dm = teacher_datamodule(entry.get("run_config"), data_root, batch_size)
    dm.prepare_data()
    dm.setup("fit")
    ids, split_col, wps = [], [], []
    for split in splits:
        for batch in dm.split_dataloader(split):
            pred = module(batch)["waypoints"].float()
            ids += batch["meta"]["sample_id"]
            split_col += [split] * pred.shape[0]
            wps += pred.reshape(pred.shape[0], -1).tolist()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    table = pa.table({"sample_id": ids, "split": split_col, "waypoints": wps})
    pq.write_table(table, tmp)
    tmp.replace(out)
    return len(ids)


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lit_modules.export_teacher", description=__doc__)
    p.add_argument("--ckpt", type=Path, required=True)
    p.add_argument(
        "--splits", nargs="+", default=["train", "val", "test"], choices=["train", "val", "test"]
    )
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--data-root", help="dataset root (default: the one the teacher trained on)")
    p.add_argument("--batch-size", type=int, default=64)
    args = p.parse_args(argv)
    n = export(args.ckpt, args.splits, args.out, args.data_root, args.batch_size)
    print(f"wrote teacher waypoints for {n} samples to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
