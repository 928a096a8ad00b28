"""Provenance of a training or evaluation run: revision, versions, device, precision, data."""

from __future__ import annotations

import torch

from datamodules.provenance import git_revision, versions


def device_name() -> str:
    if torch.cuda.is_available():
        return torch.cuda.get_device_name(0)
    import platform

    return f"cpu ({platform.processor() or platform.machine()}, {torch.get_num_threads()} threads)"


def dataset_fingerprint(datamodule) -> dict:
    """Which data a run saw (the DataModule's own fingerprint), or nothing."""
    fingerprint = getattr(datamodule, "fingerprint", None)
    return fingerprint() if callable(fingerprint) else {}


def provenance(trainer=None) -> dict:
    out = {"git_revision": git_revision(), "versions": versions(), "device": device_name()}
    if trainer is not None:
        out["precision"] = str(trainer.precision)
        out["global_step"] = int(trainer.global_step)
        out["data"] = dataset_fingerprint(getattr(trainer, "datamodule", None))
    return out
