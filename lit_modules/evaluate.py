"""``python -m lit_modules.evaluate --ckpt PATH --split test --out DIR``: per-sample records.

Writes ``{config}_seed{seed}_{split}.parquet`` (one row per sample; schema in the README)
and, for student-interface models, ``{config}_seed{seed}_{split}.diagnostics.json`` with
the learned actor diagnostics. The test split is evaluated once: existing test records
are never overwritten unless ``--force`` is given. Parameter-free references
(``const_vel``) are evaluated from their config: ``--config configs/cpu/const_vel.yaml``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch
import yaml

from datamodules.constants import HIGH_RELEVANCE, T
from datamodules.errors import DataError
from lit_modules.checkpoint import load_module
from lit_modules.config import ConfigError
from lit_modules.export_teacher import datamodule_from_run
from lit_modules.matching import greedy_match
from lit_modules.metrics import (
    DynADE,
    DynFDE,
    PrecisionAtK,
    RecallAtK,
    dynamics_errors,
    selector_counts,
)
from lit_modules.module import LadderModule
from lit_modules.provenance import provenance

PEDESTRIAN, CYCLIST = 1, 2
DIAG_COUNTS = ("sel_relevant", "sel_hits@3", "sel_top@3", "sel_hits@5", "sel_top@5")
DYN_COLUMNS = ("dyn_ade_sum", "dyn_ade_n", "dyn_fde_sum", "dyn_fde_n")


def records_name(config_id: str, seed: int, split: str) -> str:
    return f"{config_id}_seed{seed}_{split}.parquet"


def record_schema() -> pa.Schema:
    fields = [
        ("sample_id", pa.string()),
        ("route_id", pa.string()),
        ("town", pa.string()),
        ("weather", pa.int32()),
        ("frame", pa.int32()),
        ("config", pa.string()),
        ("seed", pa.int32()),
        ("split", pa.string()),
        ("ade", pa.float32()),
        ("fde", pa.float32()),
        *[(f"l2_h{h + 1}", pa.float32()) for h in range(T)],
        ("n_valid_actors", pa.int32()),
        ("vru_present", pa.bool_()),
        ("high_relevance_present", pa.bool_()),
        ("n_relevant", pa.int32()),
        ("n_sidecar_selected", pa.int32()),
        ("n_sidecar_selected_relevant", pa.int32()),
        ("pred", pa.list_(pa.float32(), 2 * T)),
        ("target", pa.list_(pa.float32(), 2 * T)),
        # Learned actor diagnostics of student-interface models (null for the others).
        *[(name, pa.int32()) for name in DIAG_COUNTS],
        ("dyn_ade_sum", pa.float32()),
        ("dyn_ade_n", pa.int32()),
        ("dyn_fde_sum", pa.float32()),
        ("dyn_fde_n", pa.int32()),
    ]
    return pa.schema(fields)


def _module_from_config(path: Path) -> tuple[LadderModule, dict]:
    cfg = yaml.safe_load(path.read_text())
    m = dict(cfg["model"])
    m["encoder"] = {
        **m.get("encoder", {}),
        "image_size": tuple(cfg["data"]["image_size"]),
        "history": cfg["data"]["history"],
        "views": len(cfg["data"]["views"]),
    }
    module = LadderModule(**m)
    if any(p.numel() for p in module.parameters()):
        raise ConfigError(
            f"{module.cfg.config_id!r} has parameters: evaluate its trained checkpoint with --ckpt"
        )
    return module.eval(), {
        "model_config": module.cfg.to_dict(),
        "run_config": yaml.safe_dump(cfg),
        "provenance": {},
    }


@torch.no_grad()
def evaluate(
    ckpt: Path | None,
    split: str,
    out_dir: Path,
    config: Path | None = None,
    data_root: str | None = None,
    batch_size: int = 64,
    force: bool = False,
    device: str = "cpu",
) -> Path:
    module, entry = load_module(ckpt, device) if ckpt else _module_from_config(config)
    cfg = module.cfg
    run_cfg = (
        yaml.safe_load(entry["run_config"])
        if isinstance(entry.get("run_config"), str)
        else (entry.get("run_config") or {})
    )
    seed = int(run_cfg.get("seed_everything", 0))
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / records_name(cfg.config_id, seed, split)
    if target.exists() and split == "test" and not force:
        raise ConfigError(
            f"{target} exists: the test split of {cfg.config_id} seed {seed} was already evaluated; "
            "the protocol evaluates it once (pass --force to replace it)"
        )
    dm = datamodule_from_run(run_cfg, root=data_root, eval_batch_size=batch_size)
    dm.prepare_data()  # labels and frame cache of another --data-root, when missing
    dm.setup("test")
    rows: dict[str, list] = {f.name: [] for f in record_schema()}
    diag = {
        "recall@3": RecallAtK(3),
        "recall@5": RecallAtK(5),
        "precision@3": PrecisionAtK(3),
        "precision@5": PrecisionAtK(5),
        "dyn_ade": DynADE(),
        "dyn_fde": DynFDE(),
    }
    for batch in dm.split_dataloader(split):
        batch = {
            g: ({k: v.to(device) for k, v in d.items()} if g != "meta" else d)
            for g, d in batch.items()
        }
        out = module(batch)
        pred = out["waypoints"].float()
        tgt, mask = batch["targets"]["waypoints"], batch["targets"]["waypoint_mask"]
        err = torch.linalg.vector_norm(pred - tgt, dim=-1).masked_fill(~mask, float("nan"))
        sc = batch["sidecar"]
        valid = sc["actor_mask"]
        cls = sc["actor_class"]
        vru = ((cls == PEDESTRIAN) | (cls == CYCLIST)) & valid
        sel = sc["selected"]
        sel_rel = sc["relevant"].gather(1, sel.clamp(min=0)) & (sel >= 0)
        meta = batch["meta"]
        b = pred.shape[0]
        rows["sample_id"] += meta["sample_id"]
        rows["route_id"] += meta["route_id"]
        rows["town"] += meta["town"]
        rows["weather"] += [int(w) for w in meta["weather"]]
        rows["frame"] += [int(f) for f in meta["frame"]]
        rows["config"] += [cfg.config_id] * b
        rows["seed"] += [seed] * b
        rows["split"] += [split] * b
        e = err.cpu().numpy()
        rows["ade"] += np.nanmean(e, axis=1).tolist()
        rows["fde"] += e[:, -1].tolist()
        for h in range(T):
            rows[f"l2_h{h + 1}"] += e[:, h].tolist()
        rows["n_valid_actors"] += valid.sum(1).tolist()
        rows["vru_present"] += vru.any(1).tolist()
        rows["high_relevance_present"] += (
            ((sc["relevance"] >= HIGH_RELEVANCE) & valid).any(1).tolist()
        )
        rows["n_relevant"] += (sc["relevant"] & valid).sum(1).tolist()
        rows["n_sidecar_selected"] += (sel >= 0).sum(1).tolist()
        rows["n_sidecar_selected_relevant"] += sel_rel.sum(1).tolist()
        rows["pred"] += pred.reshape(b, -1).cpu().tolist()
        rows["target"] += tgt.reshape(b, -1).cpu().tolist()
        if cfg.interface == "student":
            matched = greedy_match(out["slots"]["centre"], sc["actors"][..., :2], valid)
            for name, metric in diag.items():
                if name.startswith("dyn"):
                    metric.update(
                        out["futures"],
                        out["selected"],
                        matched,
                        sc["actor_future"],
                        sc["actor_future_mask"],
                    )
                else:
                    metric.update(out["scores"], matched, sc["relevant"])
            h3, t3, rel = selector_counts(out["scores"], matched, sc["relevant"], 3)
            h5, t5, _ = selector_counts(out["scores"], matched, sc["relevant"], 5)
            for name, v in zip(DIAG_COUNTS, (rel, h3, t3, h5, t5), strict=True):
                rows[name] += v.tolist()
            dyn = dynamics_errors(
                out["futures"],
                out["selected"],
                matched,
                sc["actor_future"],
                sc["actor_future_mask"],
            )
            for name, v in zip(DYN_COLUMNS, dyn, strict=True):
                rows[name] += v.tolist()
        else:
            for name in (*DIAG_COUNTS, *DYN_COLUMNS):
                rows[name] += [None] * b
    table = pa.table(rows, schema=record_schema())
    meta = {
        "model_config": json.dumps(cfg.to_dict()),
        "run_config": entry.get("run_config")
        if isinstance(entry.get("run_config"), str)
        else json.dumps(run_cfg),
        "train_provenance": json.dumps(entry.get("provenance", {})),
        "eval_provenance": json.dumps(provenance()),
        "checkpoint": str(ckpt) if ckpt else "",
        "split": split,
    }
    table = table.replace_schema_metadata({k: str(v) for k, v in meta.items()})
    tmp = target.with_name(f".{target.name}.tmp")
    pq.write_table(table, tmp)
    tmp.replace(target)
    if cfg.interface == "student":
        values = {k: float(m.compute()) for k, m in diag.items()}
        dtarget = target.with_name(target.name.replace(".parquet", ".diagnostics.json"))
        dtmp = dtarget.with_name(f".{dtarget.name}.tmp")
        dtmp.write_text(
            json.dumps({"config": cfg.config_id, "seed": seed, "split": split, **values}, indent=2)
        )
        dtmp.replace(dtarget)
    return target


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lit_modules.evaluate", description=__doc__)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--ckpt", type=Path, help="checkpoint to evaluate (best by validation FDE)")
    src.add_argument("--config", type=Path, help="config of a parameter-free reference (const_vel)")
    p.add_argument("--split", default="test", choices=["train", "val", "test"])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--data-root")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--force", action="store_true", help="replace existing test records")
    args = p.parse_args(argv)
    try:
        path = evaluate(
            args.ckpt,
            args.split,
            args.out,
            args.config,
            args.data_root,
            args.batch_size,
            args.force,
            args.device,
        )
    except (ConfigError, DataError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
