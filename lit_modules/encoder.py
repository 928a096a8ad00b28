"""ψ_img: one timm backbone shared over views and history, feature maps turned into tokens
with view, time and 2-D position embeddings."""

from __future__ import annotations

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
        self.frozen = frozen_modules(self.backbone, cfg.frozen_stages)
        for module in self.frozen:
            for p in module.parameters(recurse=False):
                p.requires_grad_(False)

    def train(self, mode: bool = True) -> ImageEncoder:
        super().train(mode)
        for module in self.frozen:  # frozen BatchNorm keeps its statistics
            module.eval()
        return self

    def features(self, images: torch.Tensor) -> torch.Tensor:
        """Projected feature maps ``[B*H*V, d, h', w']`` of images ``[B, H, V, 3, h, w]``."""
        x = images.reshape(-1, *images.shape[3:])
        x = (x.float() - self.mean) / self.std
        return self.proj(self.backbone(x.contiguous(memory_format=torch.channels_last))[-1])

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        b, hist, v = images.shape[:3]
        if self.history_grad or hist == 1 or not torch.is_grad_enabled():
            f = self.features(images)
        else:
            with torch.no_grad():
                older = self.features(images[:, :-1])
            newest = self.features(images[:, -1:])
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
