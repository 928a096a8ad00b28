"""Provenance of a training or evaluation run: revision, versions, device, precision, data."""

from __future__ import annotations

import hashlib

import torch

from datamodules.constants import generator_hash
from datamodules.provenance import git_revision, versions


def device_name() -> str:
    if torch.cuda.is_available():
        return torch.cuda.get_device_name(0)
    import platform

    return f"cpu ({platform.processor() or platform.machine()}, {torch.get_num_threads()} threads)"


def dataset_fingerprint(datamodule) -> dict:
    """Which data a run saw: its root, splits (route names hashed), label generator hash."""
    if datamodule is None or not getattr(datamodule, "datasets", None):
        return {}
    splits = {}
    for name, ds in datamodule.datasets.items():
        names = sorted(r.info.name for r in ds.routes)
        splits[name] = {
            "routes": len(names),
            "samples": len(ds),
            "routes_sha1": hashlib.sha1("\n".join(names).encode()).hexdigest()[:16],
        }
    return {"root": str(datamodule.root), "generator_hash": generator_hash(), "splits": splits}


def provenance(trainer=None) -> dict:
    out = {"git_revision": git_revision(), "versions": versions(), "device": device_name()}
    if trainer is not None:
        out["precision"] = str(trainer.precision)
        out["global_step"] = int(trainer.global_step)
        out["data"] = dataset_fingerprint(getattr(trainer, "datamodule", None))
    return out
