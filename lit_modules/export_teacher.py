"""``python -m lit_modules.export_teacher --ckpt PATH --splits train val test --out FILE``:
the simulator-state teacher's waypoints for every sample, keyed by ``sample_id``.

The DataModule of the checkpoint's own run (same root, splits and sample rule, unless
overridden with ``--data-root``) supplies the samples; the export is a Parquet table
(``sample_id``, ``split``, ``waypoints`` = 2·T floats), written atomically.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import torch
import yaml

from datamodules.datamodule import LMDriveDataModule
from datamodules.errors import DataError
from lit_modules.checkpoint import load_module
from lit_modules.config import ConfigError
from lit_modules.models import looks_at_cameras


def datamodule_from_run(run_config: str | dict | None, **overrides) -> LMDriveDataModule:
    """The DataModule a run trained on, rebuilt from its stored config."""
    cfg = yaml.safe_load(run_config) if isinstance(run_config, str) else (run_config or {})
    data = dict(cfg.get("data") or {})
    data.update({k: v for k, v in overrides.items() if v is not None})
    data["teacher"], data["teacher_file"] = "none", None
    data["generate_preset"] = None  # rebuilding a run's data never simulates new routes
    interface = (cfg.get("model") or {}).get("interface")
    if interface is not None:
        data["images"] = looks_at_cameras(interface)
    return LMDriveDataModule(**data)


@torch.no_grad()
def export(
    ckpt: Path, splits: list[str], out: Path, data_root: str | None = None, batch_size: int = 64
) -> int:
    module, entry = load_module(ckpt)
    if module.cfg.interface != "sim_state":
        raise ConfigError(
            f"{ckpt} holds {module.cfg.config_id!r} ({module.cfg.interface}); the teacher is the sim_state configuration"
        )
    dm = datamodule_from_run(entry.get("run_config"), root=data_root, eval_batch_size=batch_size)
    # The teacher covers every training sample: export with the training sample rule.
    dm.eval_sample_interval = dm.sample_interval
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
    try:
        n = export(args.ckpt, args.splits, args.out, args.data_root, args.batch_size)
    except (ConfigError, DataError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote teacher waypoints for {n} samples to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
