"""Provenance of a training or evaluation run: revision, versions, device, precision, data."""

from __future__ import annotations

import functools
import platform
from pathlib import Path

import torch

from datamodules.provenance import git_revision, versions

CPUINFO = Path("/proc/cpuinfo")


def cpu_model(cpuinfo: Path = CPUINFO) -> str:
    """The processor's model name (Linux's ``/proc/cpuinfo``), else the architecture."""
    try:
        for line in cpuinfo.read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


@functools.cache  # every checkpoint save asks; the processor does not change
def _this_cpu() -> str:
    return cpu_model()


def device_name() -> str:
    """The accelerator, or the CPU with the instruction set its float32 kernels use: training
    on another CPU rounds differently and diverges, so the record must say which ran it."""
    if torch.cuda.is_available():
        return torch.cuda.get_device_name(0)
    isa = torch.backends.cpu.get_cpu_capability()
    return f"cpu ({_this_cpu()}, {platform.machine()}, {isa}, {torch.get_num_threads()} threads)"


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
