"""``python -m lit_modules.evaluate --ckpt PATH --split test --out DIR``: per-sample records.

Writes ``{config}_seed{seed}_{split}.parquet`` (one row per sample; schema in docs/evaluation.md)
and, for student-interface models, ``{config}_seed{seed}_{split}.diagnostics.json`` with
the learned actor diagnostics, and appends a line to the folder's ``evaluations.jsonl``
ledger. The test split is evaluated once: existing test records
are never overwritten unless ``--force`` is given. Parameter-free references
(``const_vel``) are evaluated from their config: ``--config configs/cpu/const_vel.yaml``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch
import yaml

from datamodules.config import run_data_config
from datamodules.constants import CYCLIST, HIGH_RELEVANCE, NEAR_M, PEDESTRIAN, ActorColumn, T
from datamodules.errors import command
from datamodules.files import atomic_write, atomic_write_text
from lit_modules.checkpoint import load_module, run_datamodule, run_seed, stored_run_config
from lit_modules.config import ConfigError, ModelConfig, run_model_section
from lit_modules.convergence import run_convergence
from lit_modules.diagnostics import ActorInterfaceHealth, slot_report
from lit_modules.metrics import waypoint_errors
from lit_modules.module import OPTIMISATION_KEYS, LadderModule
from lit_modules.provenance import provenance
from lit_modules.records import (
    DYN_COLUMNS,
    DYN_CV_COLUMNS,
    EVALUATION_KEY,
    OWN_HITS,
    SELECTOR_COUNTS,
    SLOT_SPREADS,
    STUDENT_COLUMNS,
    TAG_COLUMNS,
    append_missing_ledger_lines,
    record_schema,
    records_name,
)


def _module_from_config(path: Path) -> tuple[LadderModule, dict]:
    cfg = yaml.safe_load(path.read_text())
    m = dict(run_model_section(cfg))
    data = run_data_config(cfg)
    m["encoder"] = {
        **m.get("encoder", {}),
        "image_size": data.image_size,
        "history": data.history,
        "views": len(data.views),
    }
    optimisation = {k: v for k, v in cfg["model"].items() if k in OPTIMISATION_KEYS}
    module = LadderModule(ModelConfig.from_dict(m), **optimisation)
    if any(p.numel() for p in module.parameters()):
        raise ConfigError(
            f"{module.cfg.config_id!r} has parameters: evaluate its trained checkpoint with --ckpt"
        )
    return module.eval(), {
        "model_config": module.cfg.to_dict(),
        "run_config": yaml.safe_dump(cfg),
        "provenance": {},
    }


def sample_rows(batch: dict, pred: torch.Tensor, tags: dict[str, np.ndarray]) -> dict[str, list]:
    """The columns every record has, for one batch."""
    tgt, mask = batch["targets"]["waypoints"], batch["targets"]["waypoint_mask"]
    err = waypoint_errors(pred, tgt, mask)
    sc, meta = batch["sidecar"], batch["meta"]
    valid, cls = sc["actor_mask"], sc["actor_class"]
    vru = ((cls == PEDESTRIAN) | (cls == CYCLIST)) & valid
    sel = sc["selected"]
    sel_rel = sc["relevant"].gather(1, sel.clamp(min=0)) & (sel >= 0)
    e = err.cpu().numpy()
    b = pred.shape[0]
    rows = {
        "sample_id": list(meta["sample_id"]),
        "route_id": list(meta["route_id"]),
        "town": list(meta["town"]),
        "weather": [int(w) for w in meta["weather"]],
        "frame": [int(f) for f in meta["frame"]],
        "ade": np.nanmean(e, axis=1).tolist(),
        "fde": e[:, -1].tolist(),
        **{f"l2_h{h + 1}": e[:, h].tolist() for h in range(T)},
        "n_valid_actors": valid.sum(1).tolist(),
        "n_actors_20m": ((sc["actors"][..., ActorColumn.DISTANCE] <= NEAR_M) & valid)
        .sum(1)
        .tolist(),
        "vru_present": vru.any(1).tolist(),
        "high_relevance_present": ((sc["relevance"] >= HIGH_RELEVANCE) & valid).any(1).tolist(),
        "n_relevant": (sc["relevant"] & valid).sum(1).tolist(),
        "n_sidecar_selected": (sel >= 0).sum(1).tolist(),
        "n_sidecar_selected_relevant": sel_rel.sum(1).tolist(),
        "pred": pred.reshape(b, -1).cpu().tolist(),
        "target": tgt.reshape(b, -1).cpu().tolist(),
    }
    flags = np.stack([tags[s] for s in meta["sample_id"]])
    for j, name in enumerate(TAG_COLUMNS):
        rows[name] = flags[:, j].tolist()
    return rows


def student_rows(report: dict[str, torch.Tensor]) -> dict[str, list]:
    """The actor-interface columns of a student model (:func:`slot_report`), one batch."""
    rows = {
        name: report[name].tolist()
        for name in (*SELECTOR_COUNTS, *OWN_HITS, *DYN_COLUMNS, *DYN_CV_COLUMNS, *SLOT_SPREADS)
    }
    ok = report["matched"] >= 0
    rows["slot_centre_err"] = [e[m].tolist() for e, m in zip(report["centre_err"], ok, strict=True)]
    rows["slot_actor_dist"] = [d[m].tolist() for d, m in zip(report["actor_dist"], ok, strict=True)]
    rows["slot_objectness"] = report["objectness"].tolist()
    rows["slot_matched"] = ok.tolist()
    return rows


def split_tags(ds) -> dict[str, np.ndarray]:
    """Every sample's interaction tags, by ``sample_id``, from its route's labels."""
    return {
        ds.sample_id(i): np.asarray(ds.labels[ref.route]["tags"][ref.frame])
        for i, ref in enumerate(ds.refs)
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
    run_cfg = stored_run_config(entry.get("run_config"))
    seed = run_seed(run_cfg)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / records_name(cfg.config_id, seed, split)
    if target.exists() and split == "test" and not force:
        raise ConfigError(
            f"{target} exists: the test split of {cfg.config_id} seed {seed} was already evaluated; "
            "the protocol evaluates it once (pass --force to replace it)"
        )
    dm = run_datamodule(run_cfg, {"root": data_root, "loader.eval_batch_size": batch_size})
    dm.prepare_data()  # labels and frame cache of another --data-root, when missing
    dm.setup("test")
    tags = split_tags(dm.datasets[split])
    rows: dict[str, list] = {f.name: [] for f in record_schema()}
    health = ActorInterfaceHealth(cfg.k) if cfg.capabilities.has_slots else None
    for batch in dm.split_dataloader(split):
        batch = {
            g: ({k: v.to(device) for k, v in d.items()} if g != "meta" else d)
            for g, d in batch.items()
        }
        out = module(batch)
        pred = out["waypoints"].float()
        new = sample_rows(batch, pred, tags)
        b = pred.shape[0]
        new |= {"config": [cfg.config_id] * b, "seed": [seed] * b, "split": [split] * b}
        if health is not None:
            report = slot_report(out, batch["sidecar"])
            health.update(report)
            new |= student_rows(report)
        else:
            new |= {name: [None] * b for name in STUDENT_COLUMNS}
        for name, values in new.items():
            rows[name] += values
    if health is not None:  # before the records: their existence marks the evaluation done
        values = {k: float(v) for k, v in health.compute().items()}
        atomic_write_text(
            target.with_name(target.name.replace(".parquet", ".diagnostics.json")),
            json.dumps({"config": cfg.config_id, "seed": seed, "split": split, **values}, indent=2),
        )
    # The ledger line travels inside the records and is appended after their rename, so
    # "the test split was evaluated once" can be audited after the fact, even after a kill.
    line = {
        "records": target.name,
        "config": cfg.config_id,
        "seed": seed,
        "split": split,
        "checkpoint": str(ckpt) if ckpt else "",
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    table = pa.table(rows, schema=record_schema())
    _write(target, table, cfg, entry, run_cfg, ckpt, split, line)
    append_missing_ledger_lines(out_dir)
    return target


def _write(
    target: Path, table: pa.Table, cfg, entry: dict, run_cfg: dict, ckpt, split, line: dict
) -> None:
    """The records with the model config, run config, both provenances and their ledger
    line, atomically."""
    meta = {
        EVALUATION_KEY: json.dumps(line),
        "model_config": json.dumps(cfg.to_dict()),
        "run_config": entry.get("run_config")
        if isinstance(entry.get("run_config"), str)
        else json.dumps(run_cfg),
        "train_provenance": json.dumps(entry.get("provenance", {})),
        "eval_provenance": json.dumps(provenance()),
        "checkpoint": str(ckpt) if ckpt else "",
        "split": split,
    }
    convergence = run_convergence(ckpt) if ckpt else None
    if convergence is not None:
        meta["convergence"] = json.dumps(convergence.to_dict())
    table = table.replace_schema_metadata({k: str(v) for k, v in meta.items()})
    atomic_write(target, lambda tmp: pq.write_table(table, tmp))


@command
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
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
