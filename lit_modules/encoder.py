"""ψ_img: one timm backbone shared over views and history, feature maps turned into tokens
with view, time and 2-D position embeddings."""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import timm
import torch
from torch import nn

from lit_modules.config import ConfigError, EncoderConfig

REPOSITORY = Path(__file__).resolve().parent.parent


def resolve_weights(path: str) -> Path:
    """A weights path as given, or relative to the repository when it is not found from
    the working directory (the presets name the shipped weights that way)."""
    file = Path(path)
    shipped = REPOSITORY / file
    return shipped if not file.is_absolute() and not file.exists() and shipped.exists() else file


def load_local_weights(model: nn.Module, path: str) -> None:
    """Pretrained weights from a local file only (never a hub download)."""
    file = resolve_weights(path)
    if not file.exists():
        raise ConfigError(
            f"pretrained weights {file} do not exist; pass a local file or leave pretrained_path empty"
        )
    if file.suffix == ".safetensors":
        from safetensors.torch import load_file

        state = load_file(str(file))
    else:
        state = torch.load(file, map_location="cpu", weights_only=True)
        state = (
            state.get("state_dict", state.get("model", state)) if isinstance(state, dict) else state
        )
    result = model.load_state_dict(state, strict=False)
    own = set(model.state_dict())
    if len(result.missing_keys) > 0.5 * len(own):
        raise ConfigError(
            f"pretrained weights {file} match under half of the backbone's parameters; wrong backbone?"
        )


def frozen_modules(backbone: nn.Module, stages: int) -> list[nn.Module]:
    """The modules holding parameters or statistics from the stem through the
    ``stages``-th feature stage, in order (timm's norm-and-activation layers hold their
    own BatchNorm parameters beside child modules)."""
    info = backbone.feature_info
    if stages <= 0:
        return []
    if stages > len(info):
        raise ConfigError(f"encoder.frozen_stages={stages}: the backbone has {len(info)} stages")
    boundary = info.module_name(stages - 1)
    out, inside_seen = [], False
    for name, module in backbone.named_modules():
        own = next(module.parameters(recurse=False), None) is not None
        if not (own or next(module.buffers(recurse=False), None) is not None):
            continue
        inside = name == boundary or name.startswith(boundary + ".")
        if inside_seen and not inside:
            break
        inside_seen |= inside
        out.append(module)
    return out


class StemSplit:
    """A timm MobileNet/EfficientNet-family feature backbone (``conv_stem``, ``bn1``,
    ``act1``, then the ``blocks`` stages) cut after its ``stages``-th feature stage: the
    frozen part, a fixed function of the pixels, and the trainable rest. Their composition
    is the backbone's own forward to its last stage."""

    def __init__(self, backbone: nn.Module, stages: int):
        boundary = backbone.feature_info.module_name(stages - 1)
        self.backbone = backbone
        self.first = 0 if boundary == "bn1" else int(boundary.split(".")[1]) + 1

    @staticmethod
    def supports(backbone: nn.Module, stages: int) -> bool:
        if stages <= 0 or getattr(backbone, "feature_hooks", True) is not None:
            return False
        if not all(hasattr(backbone, a) for a in ("conv_stem", "bn1", "act1", "blocks")):
            return False
        boundary = backbone.feature_info.module_name(stages - 1)
        return boundary == "bn1" or boundary.startswith("blocks.")

    def frozen(self, x: torch.Tensor) -> torch.Tensor:
        b = self.backbone
        x = b.act1(b.bn1(b.conv_stem(x)))
        for block in b.blocks[: self.first]:
            x = block(x)
        return x

    def rest(self, x: torch.Tensor) -> torch.Tensor:
        for block in self.backbone.blocks[self.first :]:
            x = block(x)
        return x


class ImageEncoder(nn.Module):
    """Images ``[B, H, V, 3, h, w]`` uint8 to tokens ``[B, H*V*h'*w', d]``."""

    def __init__(self, cfg: EncoderConfig, dim: int):
        super().__init__()
        try:
            self.backbone = timm.create_model(
                cfg.backbone, pretrained=False, features_only=True, out_indices=(-1,)
            )
        except RuntimeError as exc:
            raise ConfigError(f"timm has no backbone {cfg.backbone!r}: {exc}") from None
        if cfg.pretrained_path:
            load_local_weights(self.backbone, cfg.pretrained_path)
        data = self.backbone.pretrained_cfg
        self.register_buffer(
            "mean", torch.tensor(data.get("mean", (0.485, 0.456, 0.406))).view(1, 3, 1, 1) * 255
        )
        self.register_buffer(
            "std", torch.tensor(data.get("std", (0.229, 0.224, 0.225))).view(1, 3, 1, 1) * 255
        )
        channels = self.backbone.feature_info.channels()[-1]
        w, h = cfg.image_size
        # The feature-map size, from a dry run in eval mode (train mode would move BatchNorm stats).
        self.backbone.eval()
        with torch.no_grad():
            fh, fw = self.backbone(torch.zeros(1, 3, h, w))[-1].shape[-2:]
        self.backbone.train()
        self.grid = (fh, fw)
        self.proj = nn.Conv2d(channels, dim, 1)
        self.view_emb = nn.Parameter(torch.randn(cfg.views, dim) * 0.02)
        self.time_emb = nn.Parameter(torch.randn(cfg.history, dim) * 0.02)
        self.row_emb = nn.Parameter(torch.randn(fh, dim) * 0.02)
        self.col_emb = nn.Parameter(torch.randn(fw, dim) * 0.02)
        self.views, self.history = cfg.views, cfg.history
        self.history_grad = cfg.history_grad
        self.backbone_name, self.frozen_stages = cfg.backbone, cfg.frozen_stages
        self.frozen = frozen_modules(self.backbone, cfg.frozen_stages)
        for module in self.frozen:
            for p in module.parameters(recurse=False):
                p.requires_grad_(False)
        supported = StemSplit.supports(self.backbone, cfg.frozen_stages)
        self.split = StemSplit(self.backbone, cfg.frozen_stages) if supported else None
        self._precomputed: torch.Tensor | None = None

    def train(self, mode: bool = True) -> ImageEncoder:
        super().train(mode)
        for module in self.frozen:  # frozen BatchNorm keeps its statistics
            module.eval()
        return self

    def _pixels(self, images: torch.Tensor) -> torch.Tensor:
        x = images.reshape(-1, *images.shape[-3:])
        x = (x.float() - self.mean) / self.std
        return x.contiguous(memory_format=torch.channels_last)

    @torch.no_grad()
    def frozen_features(self, images: torch.Tensor) -> torch.Tensor:
        """The frozen stages' output ``[N, C, h', w']`` for images ``[..., 3, h, w]``: what
        the frozen-feature cache stores per view (the frozen modules are always in eval)."""
        if self.split is None:
            raise ConfigError(
                "frozen features need encoder.frozen_stages > 0 on a timm MobileNet or "
                "EfficientNet-family backbone (conv_stem, bn1, blocks)"
            )
        return self.split.frozen(self._pixels(images))

    def feature_set_name(self) -> str:
        """The identity of the frozen stages (backbone, stages, a hash of every frozen
        tensor): the name of the frozen-feature cache they produce."""
        digest = hashlib.sha256()
        for module in self.frozen:
            for t in [*module.parameters(recurse=False), *module.buffers(recurse=False)]:
                digest.update(t.detach().cpu().contiguous().numpy().tobytes())
        return f"{self.backbone_name}_s{self.frozen_stages}_{digest.hexdigest()[:16]}"

    @contextmanager
    def precomputed(self, features: torch.Tensor) -> Iterator[None]:
        """Within the block, the frozen stages' output is taken from ``features``
        ``[B, H, V, C, h', w']`` (the frozen-feature cache) instead of computed from the
        images: the same tokens, without the frozen stages' forward."""
        self._precomputed = features
        try:
            yield
        finally:
            self._precomputed = None

    def features(self, images: torch.Tensor, frozen: torch.Tensor | None = None) -> torch.Tensor:
        """Projected feature maps ``[B*H*V, d, h', w']`` of images ``[B, H, V, 3, h, w]``,
        or of their frozen stages' output ``frozen [B, H, V, C, h', w']``."""
        if self.split is None:
            return self.proj(self.backbone(self._pixels(images))[-1])
        if frozen is None:
            with torch.no_grad():
                z = self.split.frozen(self._pixels(images))
        else:
            z = frozen.reshape(-1, *frozen.shape[3:]).contiguous(memory_format=torch.channels_last)
        return self.proj(self.split.rest(z))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        b, hist, v = images.shape[:3]
        pre = self._precomputed
        if pre is not None and pre.shape[:3] != images.shape[:3]:
            raise ValueError(
                f"precomputed features {tuple(pre.shape)} for images {tuple(images.shape)}"
            )
        if self.history_grad or hist == 1 or not torch.is_grad_enabled():
            f = self.features(images, pre)
        else:
            with torch.no_grad():
                older = self.features(images[:, :-1], None if pre is None else pre[:, :-1])
            newest = self.features(images[:, -1:], None if pre is None else pre[:, -1:])
            f = torch.cat(
                [
                    older.view(b, hist - 1, v, *older.shape[1:]),
                    newest.view(b, 1, v, *newest.shape[1:]),
                ],
                dim=1,
            ).flatten(0, 2)
        fh, fw = f.shape[-2:]
        f = f.flatten(2).transpose(1, 2)  # [BHV, fh*fw, d]
        pos = (self.row_emb[:fh, None] + self.col_emb[None, :fw]).reshape(fh * fw, -1)
        f = f.reshape(b, hist, v, fh * fw, -1)
        f = f + pos + self.view_emb[None, None, :, None] + self.time_emb[None, :, None, None]
        return f.reshape(b, hist * v * fh * fw, -1)
