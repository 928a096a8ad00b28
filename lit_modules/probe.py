"""``python -m lit_modules.probe --ckpt A.ckpt --ckpt B.ckpt --out probe.json``: how much
actor information a trained image encoder holds, by linear probes on its frozen features.

For each checkpoint, the encoder's tokens of the current frame are average-pooled per view
(``views x hidden`` features) over training samples and validation samples; closed-form
ridge regressions (standardised features, the ridge chosen on a held-out part of the
training samples) then predict, from those features alone, actor targets of the sidecar:

* ``actors_20m``: the number of road users within 20 m (R² on validation);
* ``nearest_x``, ``nearest_y``: the nearest road user's position in the ego frame (R²);
* ``lead_present``: a road user ahead in the ego's lane corridor within 30 m (AUROC of the
  regression score);
* ``vru_20m``: a pedestrian or cyclist within 20 m (AUROC).

Comparing the matched control (``wp_student``) with RU-sidecar says whether the sidecar
losses put actors into the features at all, whatever the planner then does with them.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from datamodules.constants import CYCLIST, NEAR_M, PEDESTRIAN, ActorColumn
from datamodules.errors import command
from datamodules.files import atomic_write_text
from lit_modules.checkpoint import load_module, run_datamodule, run_seed
from lit_modules.config import ConfigError
from lit_modules.provenance import provenance

# 512 features on a few thousand samples: the grid reaches strong ridges too.
RIDGES = (1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5)
LEAD_RANGE_M, LEAD_HALF_WIDTH_M = 30.0, 1.75
REGRESSION = ("actors_20m", "nearest_x", "nearest_y")
DETECTION = ("lead_present", "vru_20m")


def actor_targets(sidecar: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
    """The probes' targets of one batch from its sidecar group."""
    a, m, cls = sidecar["actors"].float(), sidecar["actor_mask"], sidecar["actor_class"]
    dist = a[..., ActorColumn.DISTANCE].masked_fill(~m, float("inf"))
    nearest = dist.argmin(1)
    xy = a[torch.arange(a.shape[0]), nearest, ActorColumn.XY]
    any_actor = m.any(1)
    ahead = (
        m
        & (a[..., ActorColumn.X] > 0)
        & (a[..., ActorColumn.X] <= LEAD_RANGE_M)
        & (a[..., ActorColumn.Y].abs() <= LEAD_HALF_WIDTH_M)
    )
    vru = m & ((cls == PEDESTRIAN) | (cls == CYCLIST)) & (dist <= NEAR_M)
    return {
        "actors_20m": (m & (dist <= NEAR_M)).sum(1).float().numpy(),
        "nearest_x": torch.where(any_actor, xy[:, 0], torch.nan).numpy(),
        "nearest_y": torch.where(any_actor, xy[:, 1], torch.nan).numpy(),
        "lead_present": ahead.any(1).float().numpy(),
        "vru_20m": vru.any(1).float().numpy(),
    }


@torch.no_grad()
def features(module, loader, limit: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per-view pooled encoder features of the newest history frame, and the targets."""
    encoder = module.model.encoder
    feats, targets = [], {}
    seen = 0
    for batch in loader:
        images = batch["inputs"]["images"]
        b, h, v = images.shape[:3]
        tokens = encoder(images)  # [B, H*V*cells, d]
        cells = tokens.shape[1] // (h * v)
        pooled = tokens.view(b, h, v, cells, -1)[:, -1].mean(2)  # newest frame, per view
        feats.append(pooled.reshape(b, -1).float().numpy())
        for k, t in actor_targets(batch["sidecar"]).items():
            targets.setdefault(k, []).append(t)
        seen += b
        if seen >= limit:
            break
    return np.concatenate(feats)[:limit], {k: np.concatenate(v)[:limit] for k, v in targets.items()}


def ridge(x: np.ndarray, y: np.ndarray, lam: float) -> np.ndarray:
    """Closed-form ridge weights with an unpenalised bias (x already standardised)."""
    xb = np.hstack([x, np.ones((len(x), 1))])
    reg = lam * np.eye(xb.shape[1])
    reg[-1, -1] = 0.0
    return np.linalg.solve(xb.T @ xb + reg, xb.T @ y)


def predict(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.hstack([x, np.ones((len(x), 1))]) @ w


def r2(y: np.ndarray, p: np.ndarray) -> float:
    ss = float(((y - y.mean()) ** 2).sum())
    return 1.0 - float(((y - p) ** 2).sum()) / ss if ss > 0 else float("nan")


def auroc(y: np.ndarray, p: np.ndarray) -> float:
    from torchmetrics.functional.classification import binary_auroc

    if y.min() == y.max():
        return float("nan")
    return float(
        binary_auroc(torch.from_numpy(p.astype(np.float32)), torch.from_numpy(y.astype(np.int64)))
    )


def probe(train_x, train_t, val_x, val_t) -> dict[str, dict]:
    """Every probe: the ridge chosen on the last fifth of the training samples, then refit
    on all of them and scored on validation."""
    mu, sd = train_x.mean(0), train_x.std(0) + 1e-6
    tx, vx = (train_x - mu) / sd, (val_x - mu) / sd
    cut = int(0.8 * len(tx))
    out = {}
    for name in (*REGRESSION, *DETECTION):
        score = r2 if name in REGRESSION else auroc
        ok_t, ok_v = np.isfinite(train_t[name]), np.isfinite(val_t[name])
        fit_x, fit_y = tx[ok_t], train_t[name][ok_t]
        c = int(0.8 * len(fit_x)) if len(fit_x) else cut
        picked = max(
            RIDGES,
            key=lambda lam: np.nan_to_num(
                score(fit_y[c:], predict(fit_x[c:], ridge(fit_x[:c], fit_y[:c], lam))), nan=-1e9
            ),
        )
        w = ridge(fit_x, fit_y, picked)
        value = score(val_t[name][ok_v], predict(vx[ok_v], w))
        out[name] = {
            "metric": "r2" if name in REGRESSION else "auroc",
            "value": value,
            "ridge": picked,
        }
    return out


def run(ckpt: Path, train_samples: int, val_samples: int, batch_size: int) -> dict:
    module, entry = load_module(ckpt)
    if not hasattr(module.model, "encoder"):
        raise ConfigError(
            f"{ckpt} holds {module.cfg.config_id!r}, which has no image encoder to probe"
        )
    dm = run_datamodule(
        entry.get("run_config"),
        {"loader.batch_size": batch_size, "loader.eval_batch_size": batch_size},
    )
    dm.setup("fit")
    tx, tt = features(module, dm.subset_dataloader("train", train_samples), train_samples)
    vx, vt = features(module, dm.subset_dataloader("val", val_samples), val_samples)
    return {
        "config": module.cfg.config_id,
        "seed": run_seed(entry.get("run_config")),
        "checkpoint": str(ckpt),
        "provenance": provenance(),
        "train_samples": len(tx),
        "val_samples": len(vx),
        "features": int(tx.shape[1]),
        "probes": probe(tx, tt, vx, vt),
    }


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lit_modules.probe", description=__doc__)
    p.add_argument("--ckpt", type=Path, action="append", required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--train-samples", type=int, default=4000)
    p.add_argument("--val-samples", type=int, default=2000)
    p.add_argument("--batch-size", type=int, default=64)
    args = p.parse_args(argv)
    results = [run(c, args.train_samples, args.val_samples, args.batch_size) for c in args.ckpt]
    atomic_write_text(args.out, json.dumps(results, indent=1))
    for r in results:
        line = ", ".join(f"{k} {v['metric']} {v['value']:.3f}" for k, v in r["probes"].items())
        print(f"{r['config']}: {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
