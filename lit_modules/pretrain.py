"""``python -m lit_modules.pretrain``: pretrain the image encoder's timm backbone on the
simulator's dense targets (static-scene depth and road layout), the embedded analogue of
the ImageNet initialisation the paper's ConvNeXt-T starts from.

The backbone is the one :class:`lit_modules.encoder.ImageEncoder` builds (``features_only``),
here returning every stage from 1/4 resolution on to a light FPN-style decoder that
predicts log-depth and layout logits at 1/4 of the input, upsampled to it for the losses:
L1 on log-depth over pixels where geometry was hit and no road user is drawn, and
cross-entropy over the layout classes with road-user pixels ignored. The targets never
name a road user, so the encoder learns the scene, not the actors the sidecar supervises.

Writes the backbone's state dict (exactly what ``ImageEncoder`` loads through
``encoder.pretrained_path``, checked before the command returns) as safetensors and, beside
it, a JSON provenance (data, excluded datasets, route fingerprints, versions, validation
AbsRel and mIoU). A pretraining route that an ``--exclude`` dataset also holds is refused.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import timm
import torch
import torch.nn.functional as F
from torch import nn

from datamodules.cli import image_size
from datamodules.errors import DataError, command
from datamodules.files import atomic_write, atomic_write_text, file_sha256
from datamodules.provenance import git_revision, versions
from datamodules.sim.dense import (
    DEPTH_UNITS_PER_M,
    LAYOUT_IGNORE,
    LAYOUT_NAMES,
    NUM_LAYOUT_CLASSES,
    conventions,
)
from datamodules.sim.overlap import describe, excluded_fingerprints, overlapping
from lit_modules.config import ConfigError, EncoderConfig
from lit_modules.encoder import ImageEncoder
from lit_modules.presets import PRESETS as FIT_PRESETS
from lit_modules.pretrain_data import (
    FRAME_STRIDE,
    VAL_FRACTION,
    DenseSet,
    build_dense_set,
    list_pretrain_routes,
    provenance_path,
    split_routes,
    valid_depth,
)

DEFAULT_BACKBONE = FIT_PRESETS["cpu"]["encoder"]["backbone"]
DEFAULT_IMAGE_SIZE = tuple(FIT_PRESETS["cpu"]["data"]["image_size"])
PREDICT_REDUCTION = 4  # the decoder predicts at 1/4 of the input
DECODER_CHANNELS = 32
ABS_REL_MAX_M = 80.0  # AbsRel over valid pixels up to this depth (the KITTI convention)
MIN_DEPTH_M = 0.1
PROVENANCE_FORMAT = 1


@dataclass(frozen=True)
class PretrainConfig:
    """Everything that decides a pretraining run (the data root and budget included)."""

    data: str
    out: str
    backbone: str = DEFAULT_BACKBONE
    image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE
    exclude: tuple[str, ...] = ()
    frame_stride: int = FRAME_STRIDE
    val_fraction: float = VAL_FRACTION
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    max_steps: int = 6000
    minutes: float | None = None
    decoder_channels: int = DECODER_CHANNELS
    seed: int = 0
    threads: int = 2
    log_every: int = 50

    def __post_init__(self) -> None:
        if not self.out.endswith(".safetensors"):
            raise ConfigError(
                f"--out {self.out} must end in .safetensors (the encoder reads weights by suffix)"
            )
        for name in ("batch_size", "max_steps", "frame_stride", "decoder_channels"):
            if getattr(self, name) < 1:
                raise ConfigError(f"--{name.replace('_', '-')} must be at least 1")
        if self.minutes is not None and self.minutes <= 0:
            raise ConfigError(f"--minutes {self.minutes} must be positive")


def backbone_stages(name: str) -> tuple[int, ...]:
    """Indices of the backbone's feature stages at 1/4 resolution and coarser."""
    try:
        probe = timm.create_model(name, pretrained=False, features_only=True)
    except RuntimeError as exc:
        raise ConfigError(f"timm has no backbone {name!r}: {exc}") from None
    reductions = probe.feature_info.reduction()
    stages = tuple(i for i, r in enumerate(reductions) if r >= PREDICT_REDUCTION)
    if not stages or reductions[stages[0]] != PREDICT_REDUCTION:
        raise ConfigError(
            f"backbone {name!r} has no feature stage at 1/{PREDICT_REDUCTION} resolution "
            f"(its reductions: {reductions}); choose another --backbone"
        )
    return stages


def encoder_backbone(name: str) -> nn.Module:
    """The backbone exactly as :class:`ImageEncoder` builds it (last stage only)."""
    return timm.create_model(name, pretrained=False, features_only=True, out_indices=(-1,))


class DenseDecoder(nn.Module):
    """FPN-style: a 1x1 lateral per stage, top-down nearest upsampling and sums, then a
    depthwise-separable 3x3 block at the finest (1/4) level (a full 3x3 there would cost half
    the backbone's time) and two 1x1 heads (log-depth, layout logits)."""

    def __init__(self, channels: list[int], width: int, classes: int):
        super().__init__()
        self.lateral = nn.ModuleList(nn.Conv2d(c, width, 1) for c in channels)
        self.fuse = nn.Sequential(
            nn.Conv2d(width, width, 3, padding=1, groups=width, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
            nn.Conv2d(width, width, 1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
        )
        self.depth = nn.Conv2d(width, 1, 1)
        self.layout = nn.Conv2d(width, classes, 1)
        # Start near the middle of the depth range in log space (about 10 m).
        nn.init.constant_(self.depth.bias, math.log(10.0))

    def forward(self, feats: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.lateral[-1](feats[-1])
        for lateral, f in zip(self.lateral[-2::-1], feats[-2::-1], strict=True):
            x = lateral(f) + F.interpolate(x, size=f.shape[-2:], mode="nearest")
        x = self.fuse(x)
        return self.depth(x)[:, 0], self.layout(x)


class DensePretrainer(nn.Module):
    """Backbone (all stages from 1/4 on) + decoder; uint8 ``[B, h, w, 3]`` in, log-depth
    ``[B, h, w]`` and layout logits ``[B, C, h, w]`` at the input size out."""

    def __init__(self, backbone: str, decoder_channels: int = DECODER_CHANNELS):
        super().__init__()
        self.backbone = timm.create_model(
            backbone, pretrained=False, features_only=True, out_indices=backbone_stages(backbone)
        )
        check_same_state(self.backbone, encoder_backbone(backbone), backbone)
        data = self.backbone.pretrained_cfg
        # The encoder's normalisation (lit_modules/encoder.py), so the weights see the same inputs.
        mean = torch.tensor(data.get("mean", (0.485, 0.456, 0.406))).view(1, 3, 1, 1) * 255
        std = torch.tensor(data.get("std", (0.229, 0.224, 0.225))).view(1, 3, 1, 1) * 255
        self.register_buffer("mean", mean)
        self.register_buffer("std", std)
        self.decoder = DenseDecoder(
            self.backbone.feature_info.channels(), decoder_channels, NUM_LAYOUT_CLASSES
        )

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = images.permute(0, 3, 1, 2).float()
        x = ((x - self.mean) / self.std).contiguous(memory_format=torch.channels_last)
        log_depth, logits = self.decoder(self.backbone(x))
        size = images.shape[1:3]
        log_depth = F.interpolate(log_depth[:, None], size=size, mode="bilinear")[:, 0]
        logits = F.interpolate(logits, size=size, mode="bilinear")
        return log_depth, logits


def check_same_state(model: nn.Module, reference: nn.Module, backbone: str) -> None:
    """The multi-stage backbone must hold exactly the encoder backbone's tensors, or its
    weights would not load into :class:`ImageEncoder`."""
    a, b = model.state_dict(), reference.state_dict()
    if set(a) != set(b) or any(a[k].shape != b[k].shape for k in a):
        missing = sorted(set(b) - set(a))[:5]
        extra = sorted(set(a) - set(b))[:5]
        raise ConfigError(
            f"backbone {backbone!r} holds other tensors with all feature stages than with the "
            f"last one only (missing {missing}, extra {extra}); choose another --backbone"
        )


@dataclass
class Batch:
    images: torch.Tensor  # [B, h, w, 3] uint8
    depth_m: torch.Tensor  # [B, h, w] float32
    depth_valid: torch.Tensor  # [B, h, w] bool
    layout: torch.Tensor  # [B, h, w] int64, LAYOUT_IGNORE ignored


def make_batch(data: DenseSet, idx: np.ndarray, flip: np.ndarray | None = None) -> Batch:
    """Rows ``idx`` of the set; ``flip`` mirrors the chosen rows left to right (depth and
    layout are symmetric under it)."""
    images, depth, layout = data.images[idx], data.depth[idx], data.layout[idx]
    if flip is not None and flip.any():
        images[flip] = images[flip][:, :, ::-1]
        depth[flip] = depth[flip][:, :, ::-1]
        layout[flip] = layout[flip][:, :, ::-1]
    valid = valid_depth(depth, layout)
    return Batch(
        torch.from_numpy(images),
        torch.from_numpy(depth.astype(np.float32) / DEPTH_UNITS_PER_M),
        torch.from_numpy(valid),
        torch.from_numpy(layout.astype(np.int64)),
    )


def dense_losses(
    log_depth: torch.Tensor, logits: torch.Tensor, batch: Batch
) -> tuple[torch.Tensor, dict[str, float]]:
    """L1 on log-depth over valid pixels plus layout cross-entropy (road users ignored)."""
    # Weights, not boolean indexing: the gather and scatter of indexing cost more than the
    # whole decoder on a CPU.
    valid = batch.depth_valid.float()
    error = (log_depth - torch.log(batch.depth_m.clamp_min(MIN_DEPTH_M))).abs()
    depth_loss = (error * valid).sum() / valid.sum().clamp_min(1.0)
    layout_loss = F.cross_entropy(logits, batch.layout, ignore_index=LAYOUT_IGNORE)
    if torch.isnan(layout_loss):  # every pixel ignored
        layout_loss = logits.sum() * 0.0
    total = depth_loss + layout_loss
    return total, {
        "loss": total.item(),
        "depth_l1_log": depth_loss.item(),
        "layout_ce": layout_loss.item(),
    }


@torch.no_grad()
def evaluate(model: DensePretrainer, data: DenseSet, batch_size: int) -> dict:
    """AbsRel over valid pixels up to ``ABS_REL_MAX_M`` and the layout mIoU over classes
    present in the targets or the predictions, summed over the whole set."""
    was_training = model.training
    model.eval()
    rel_sum, rel_n = 0.0, 0
    confusion = torch.zeros(NUM_LAYOUT_CLASSES, NUM_LAYOUT_CLASSES, dtype=torch.int64)
    for start in range(0, len(data), batch_size):
        batch = make_batch(data, np.arange(start, min(start + batch_size, len(data))))
        log_depth, logits = model(batch.images)
        sel = batch.depth_valid & (batch.depth_m <= ABS_REL_MAX_M)
        gt = batch.depth_m[sel]
        rel_sum += float(((log_depth[sel].exp() - gt).abs() / gt).sum())
        rel_n += int(sel.sum())
        keep = batch.layout != LAYOUT_IGNORE
        pred = logits.argmax(1)[keep]
        confusion += torch.bincount(
            batch.layout[keep] * NUM_LAYOUT_CLASSES + pred, minlength=NUM_LAYOUT_CLASSES**2
        ).view(NUM_LAYOUT_CLASSES, NUM_LAYOUT_CLASSES)
    model.train(was_training)
    inter = confusion.diag().double()
    union = confusion.sum(0).double() + confusion.sum(1).double() - inter
    present = union > 0
    iou = torch.where(present, inter / union.clamp_min(1), torch.nan)
    return {
        "abs_rel": rel_sum / rel_n if rel_n else float("nan"),
        "miou": float(iou[present].mean()) if present.any() else float("nan"),
        "iou": {
            LAYOUT_NAMES[c]: (None if not present[c] else round(float(iou[c]), 4))
            for c in range(NUM_LAYOUT_CLASSES)
        },
        "pixels_depth": rel_n,
        "pixels_layout": int(confusion.sum()),
        "images": len(data),
    }


def lr_at(step: int, cfg: PretrainConfig) -> float:
    """Linear warm-up, then cosine decay to 5 % over ``max_steps``."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    span = max(1, cfg.max_steps - cfg.warmup_steps)
    t = min(1.0, (step - cfg.warmup_steps) / span)
    return cfg.lr * (0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * t)))


@dataclass
class RunRecord:
    """What a finished run knows beside its model, for the provenance."""

    routes: list
    val_routes: list
    excluded: dict
    views: dict[str, int]
    history: list[dict] = field(default_factory=list)
    step_losses: list[float] = field(default_factory=list)
    steps: int = 0
    wall_train_s: float = 0.0
    wall_total_s: float = 0.0
    validation: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PretrainResult:
    weights: Path
    provenance: dict
    losses: list[float]


def _refuse_overlap(routes, exclude: tuple[str, ...]) -> dict[str, dict]:
    """The excluded datasets' fingerprints; refuses pretraining routes that share one."""
    out = {}
    for root in exclude:
        fps = excluded_fingerprints([Path(root)])
        out[str(root)] = {"routes": len(fps), "route_fingerprints": sorted(fps)}
        pairs = overlapping({r.name: r.fingerprint for r in routes}, fps)
        if pairs:
            first = routes[0]
            raise DataError(
                describe(pairs),
                "re-draw exactly those routes with the generating command plus the exclusion, "
                f"python -m datamodules.sim generate --out {first.path.parent} --preset "
                f"{first.preset} --seed {first.dataset_seed} --exclude {root} (add "
                "--dense-targets if the preset lacks them), and run again",
                first.path.parent,
            )
    return out


def _one_value(values: set):
    return next(iter(values)) if len(values) == 1 else sorted(values)


def pretrain(cfg: PretrainConfig, command_line: str | None = None) -> PretrainResult:
    """Train, validate per epoch, write the weights and their provenance; see the module."""
    t_start = time.perf_counter()
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    routes = list_pretrain_routes(Path(cfg.data))
    excluded = _refuse_overlap(routes, cfg.exclude)
    if not cfg.exclude:
        print("note: no --exclude dataset: nothing is checked for shared routes", file=sys.stderr)
    train_routes, val_routes = split_routes(routes, cfg.val_fraction, cfg.seed)
    train = build_dense_set(train_routes, cfg.image_size, cfg.frame_stride, cfg.threads)
    val = build_dense_set(val_routes, cfg.image_size, cfg.frame_stride, cfg.threads)
    t_data = time.perf_counter() - t_start
    print(
        f"pretraining data: {len(train_routes)} training routes ({len(train)} views), "
        f"{len(val_routes)} validation routes ({len(val)} views), decoded in {t_data:.1f} s",
        file=sys.stderr,
    )
    model = DensePretrainer(cfg.backbone, cfg.decoder_channels).to(
        memory_format=torch.channels_last
    )
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    batch_size = min(cfg.batch_size, len(train))
    record = RunRecord(routes, val_routes, excluded, {"train": len(train), "validation": len(val)})
    deadline = None if cfg.minutes is None else time.perf_counter() + 60.0 * cfg.minutes
    step, epoch, stop = 0, 0, False
    t_train = time.perf_counter()
    while not stop:
        epoch += 1
        order = rng.permutation(len(train))
        running = []
        for start in range(0, len(order) - batch_size + 1, batch_size):
            idx = np.sort(order[start : start + batch_size])
            batch = make_batch(train, idx, rng.random(len(idx)) < 0.5)
            for group in opt.param_groups:
                group["lr"] = lr_at(step, cfg)
            log_depth, logits = model(batch.images)
            loss, parts = dense_losses(log_depth, logits, batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            step += 1
            record.step_losses.append(parts["loss"])
            running.append(parts)
            if step % cfg.log_every == 0:
                print(f"step {step} loss {parts['loss']:.4f}", file=sys.stderr)
            if step >= cfg.max_steps or (deadline is not None and time.perf_counter() > deadline):
                stop = True
                break
        if running:
            record.validation = _validate(model, val, cfg, epoch, step, running, t_train, record)
    record.steps = step
    record.wall_train_s = time.perf_counter() - t_train
    record.wall_total_s = time.perf_counter() - t_start
    return _write(cfg, command_line, model, record)


def _validate(model, val, cfg, epoch, step, running, t_train, record: RunRecord) -> dict:
    """One validation pass at an epoch's end (or where the budget ran out), logged."""
    metrics = evaluate(model, val, max(cfg.batch_size, 64))
    row = {
        "epoch": epoch,
        "step": step,
        "train_loss": round(float(np.mean([r["loss"] for r in running])), 5),
        "train_depth_l1_log": round(float(np.mean([r["depth_l1_log"] for r in running])), 5),
        "train_layout_ce": round(float(np.mean([r["layout_ce"] for r in running])), 5),
        "val_abs_rel": round(metrics["abs_rel"], 5),
        "val_miou": round(metrics["miou"], 5),
        "seconds": round(time.perf_counter() - t_train, 1),
    }
    record.history.append(row)
    print(
        f"epoch {epoch} step {step} train loss {row['train_loss']:.4f} "
        f"val AbsRel {row['val_abs_rel']:.4f} mIoU {row['val_miou']:.4f} ({row['seconds']} s)",
        file=sys.stderr,
    )
    return metrics


def _write(
    cfg: PretrainConfig, command_line: str | None, model: DensePretrainer, record: RunRecord
) -> PretrainResult:
    """The weights (verified to load into the encoder), then their provenance beside them."""
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().clone().contiguous() for k, v in model.backbone.state_dict().items()}
    atomic_write(out, lambda tmp: _save(state, tmp, cfg.backbone))
    verify_weights(out, cfg.backbone, cfg.image_size, state)
    vers = versions()
    routes, last_val = record.routes, record.validation
    provenance = {
        "format": PROVENANCE_FORMAT,
        "backbone": cfg.backbone,
        "image_size": list(cfg.image_size),
        "weights_file": out.name,
        "state_bytes": sum(v.numel() * v.element_size() for v in state.values()),
        "file_bytes": out.stat().st_size,
        "tensors": len(state),
        "sha256": file_sha256(out),
        "command": command_line,
        "cwd": str(Path.cwd()),
        "config": {**asdict(cfg), "image_size": list(cfg.image_size), "exclude": list(cfg.exclude)},
        "pretraining_data": {
            "root": str(Path(cfg.data).resolve()),
            "dataset_seed": _one_value({r.dataset_seed for r in routes}),
            "preset": _one_value({r.preset for r in routes}),
            "routes": len(routes),
            "validation_routes": [r.name for r in record.val_routes],
            "views": record.views,
            "route_fingerprints": sorted({r.fingerprint for r in routes}),
        },
        "excluded": record.excluded,
        "targets": conventions(),
        "training": {
            "steps": record.steps,
            "wall_s": round(record.wall_train_s, 1),
            "total_wall_s": round(record.wall_total_s, 1),
        },
        "validation": {
            "abs_rel": last_val["abs_rel"],
            "abs_rel_max_m": ABS_REL_MAX_M,
            "miou": last_val["miou"],
            "iou": last_val["iou"],
            "images": last_val["images"],
        },
        "history": record.history,
        "versions": {
            "git_revision": git_revision(),
            "torch": vers.get("torch"),
            "timm": vers.get("timm"),
            "all": vers,
        },
    }
    atomic_write_text(provenance_path(out), json.dumps(provenance, indent=2) + "\n")
    return PretrainResult(out, provenance, record.step_losses)


def _save(state: dict, path: Path, backbone: str) -> None:
    from safetensors.torch import save_file

    save_file(state, str(path), metadata={"backbone": backbone})
    # safetensors creates the file owner-only; weights are shared like any other output.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def verify_weights(path: Path, backbone: str, size: tuple[int, int], state: dict) -> None:
    """The file loads into the encoder's backbone with no missing or unexpected key, and
    :class:`ImageEncoder` holds exactly these tensors after loading it."""
    from safetensors.torch import load_file

    loaded = load_file(str(path))
    result = encoder_backbone(backbone).load_state_dict(loaded, strict=False)
    encoder = ImageEncoder(
        EncoderConfig(backbone=backbone, pretrained_path=str(path), image_size=size), 32
    )
    own = encoder.backbone.state_dict()
    same = set(own) == set(state) and all(torch.equal(own[k], state[k]) for k in state)
    if result.missing_keys or result.unexpected_keys or not same:
        path.unlink(missing_ok=True)
        raise ConfigError(
            f"{path} does not load into ImageEncoder's {backbone} (missing "
            f"{result.missing_keys[:5]}, unexpected {result.unexpected_keys[:5]}); removed it"
        )


def build_parser() -> argparse.ArgumentParser:
    d = PretrainConfig(data="", out="x.safetensors")
    p = argparse.ArgumentParser(
        prog="python -m lit_modules.pretrain",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--data", required=True, help="pretraining dataset root (--preset pretrain)")
    p.add_argument(
        "--exclude",
        action="append",
        default=[],
        metavar="DATA_ROOT",
        help="a dataset that must share no route with the pretraining data (repeatable)",
    )
    p.add_argument(
        "--out", help="weights file (.safetensors; default runs/pretrain/<backbone>.safetensors)"
    )
    p.add_argument("--backbone", default=d.backbone, help=f"timm backbone (default {d.backbone})")
    p.add_argument(
        "--image-size",
        type=image_size,
        default=d.image_size,
        help="the model's input WxH (default %(default)s)",
    )
    p.add_argument("--frame-stride", type=int, default=d.frame_stride, help="every Nth frame")
    p.add_argument("--val-fraction", type=float, default=d.val_fraction)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--weight-decay", type=float, default=d.weight_decay)
    p.add_argument("--warmup-steps", type=int, default=d.warmup_steps)
    p.add_argument("--max-steps", type=int, default=d.max_steps)
    p.add_argument("--minutes", type=float, help="stop after this much training time")
    p.add_argument("--decoder-channels", type=int, default=d.decoder_channels)
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--threads", type=int, default=d.threads, help="decoding threads")
    p.add_argument("--log-every", type=int, default=d.log_every, help="steps between loss lines")
    return p


@command
def main(argv: list[str] | None = None) -> int:
    # The exact command: the interpreter's own argv when run as a program.
    command_line = shlex.join(
        sys.orig_argv if argv is None else ["python", "-m", "lit_modules.pretrain", *argv]
    )
    args = build_parser().parse_args(argv)
    cfg = PretrainConfig(
        data=str(args.data),
        out=args.out or f"runs/pretrain/{args.backbone}.safetensors",
        backbone=args.backbone,
        image_size=tuple(args.image_size),
        exclude=tuple(str(e) for e in args.exclude),
        frame_stride=args.frame_stride,
        val_fraction=args.val_fraction,
        batch_size=args.batch_size,
        lr=args.lr,
        weight_decay=args.weight_decay,
        warmup_steps=args.warmup_steps,
        max_steps=args.max_steps,
        minutes=args.minutes,
        decoder_channels=args.decoder_channels,
        seed=args.seed,
        threads=args.threads,
        log_every=args.log_every,
    )
    result = pretrain(cfg, command_line)
    v = result.provenance["validation"]
    print(
        f"wrote {result.weights} ({result.provenance['file_bytes']} bytes) and "
        f"{provenance_path(result.weights).name}: validation AbsRel {v['abs_rel']:.4f}, "
        f"mIoU {v['miou']:.4f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
