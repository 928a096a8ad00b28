"""A ladder's best checkpoints as the repository publishes them: weights only, listed with
their sha256, beside the model inputs of a few test samples, so that a fresh clone serves
and drives them and checks that they reproduce the published records without the dataset.

``checkpoints/<config>_seed<s>.ckpt.xz`` keeps what :func:`lit_modules.checkpoint.load_module`
reads (the state dict, the model and run config, the provenance and hyperparameters) and
drops the optimizer state and the loops, a third of a training checkpoint; xz takes 13 %
more off float32 weights (which is what brings fifteen of them under the budget), every
reader of checkpoints opens it as it is, and ``xz -dk`` gives the plain ``torch`` file.
``checkpoints/SHA256SUMS`` is ``sha256sum -c``'s format. ``checkpoints/test_samples.npz``
holds every input group of a few samples spread over the split, as the DataModule batches
them (``group/key`` arrays and ``meta/sample_id``), read without pickle.
"""

from __future__ import annotations

import io
import json
import lzma
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from datamodules.errors import UserError
from datamodules.files import atomic_write, atomic_write_text, file_sha256
from lit_modules.checkpoint import load_module, read_checkpoint, run_seed, stored_run_config
from lit_modules.module import CHECKPOINT_KEY
from lit_modules.records import records_name

CHECKPOINTS = "checkpoints"
SUMS = "SHA256SUMS"
SAMPLES = "test_samples.npz"
SUFFIX = ".ckpt.xz"
BUDGET_BYTES = 60_000_000  # what a results folder may add to the repository in checkpoints
KEPT_KEYS = (
    "state_dict",
    CHECKPOINT_KEY,
    "hyper_parameters",
    "epoch",
    "global_step",
    "pytorch-lightning_version",
)
# A prediction again to 0.1 mm: on this machine it comes back within 3e-7 m (other batches);
# another CPU's float32 kernels (oneDNN picks them by instruction set) may move it further,
# while another checkpoint is off by metres.
TOLERANCE_M = 1e-4


def checkpoint_name(config_id: str, seed: int) -> str:
    return f"{config_id}_seed{seed}{SUFFIX}"


def find_checkpoint(recorded: str | None, records: Path, config_id: str, seed: int) -> Path | None:
    """The checkpoint that wrote a records file: where the records say, else the published
    one beside them (``<results>/checkpoints/``), else ``None``."""
    for path in (recorded, records.parent.parent / CHECKPOINTS / checkpoint_name(config_id, seed)):
        if path and Path(path).exists():
            return Path(path)
    return None


def write_weights_only(src: Path, dst: Path) -> None:
    ckpt = read_checkpoint(src)
    buf = io.BytesIO()
    torch.save({k: ckpt[k] for k in KEPT_KEYS if k in ckpt}, buf)
    atomic_write(dst, lambda tmp: tmp.write_bytes(lzma.compress(buf.getvalue(), preset=9)))


def run_best_checkpoint(ladder: Path, config_id: str, seed: int) -> Path | None:
    """A finished run's best checkpoint: where its ``DONE.json`` says, else the published
    copy that a ladder resumed from a results folder holds (``<ladder>/checkpoints/``: the
    marker names the machine that trained it; compressed, or as ``xz -dk`` leaves it);
    ``None`` when the run is not finished."""
    done = ladder / "runs" / config_id / f"seed{seed}" / "DONE.json"
    if not done.exists():
        return None
    published = ladder / CHECKPOINTS / checkpoint_name(config_id, seed)
    for path in (
        Path(json.loads(done.read_text())["best"]),
        published,
        published.with_suffix(""),
    ):
        if path.exists():
            return path
    return None


def best_checkpoints(
    ladder: Path, configs: list[str], seeds: list[int] | None = None
) -> dict[str, Path]:
    """``{published name: the run's best checkpoint}`` over every finished seed of each
    config (those of ``seeds`` only, when given); an error naming every missing run."""
    found, missing = {}, []
    for cid in configs:
        done = [
            int(p.parent.name.removeprefix("seed"))
            for p in (ladder / "runs" / cid).glob("seed*/DONE.json")
        ]
        wanted = sorted(s for s in done if seeds is None or s in seeds)
        for seed in wanted or seeds or [0]:
            best = run_best_checkpoint(ladder, cid, seed)
            if best is None:
                missing.append(f"{cid} seed {seed}")
            else:
                found[checkpoint_name(cid, seed)] = best
    if missing:
        raise UserError(
            f"no best checkpoint in {ladder} for {', '.join(missing)}",
            "let the ladder finish those runs or publish fewer configs",
        )
    return found


def sample_batch(checkpoint: Path, split: str, n: int) -> dict:
    """``n`` samples spread evenly over ``split`` of the checkpoint's own data, images
    included, batched as evaluation batches them."""
    from datamodules.datamodule import LMDriveDataModule
    from datamodules.samples import collate

    entry = read_checkpoint(checkpoint)[CHECKPOINT_KEY]
    cfg = stored_run_config(entry.get("run_config"))
    dm = LMDriveDataModule.from_run_config(cfg, {"images": True})
    dm.setup("test")
    ds = dm.datasets[split]
    picks = np.linspace(0, len(ds) - 1, num=min(n, len(ds))).round().astype(int)
    return collate([ds[int(i)] for i in sorted(set(picks))])


def write_samples(batch: dict, dst: Path) -> None:
    arrays = {
        f"{group}/{key}": value.numpy()
        for group, d in batch.items()
        if group != "meta"
        for key, value in d.items()
    }
    arrays["meta/sample_id"] = np.array(batch["meta"]["sample_id"], dtype=str)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)

    atomic_write(dst, write)


def read_samples(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        batch: dict = {"meta": {"sample_id": [str(s) for s in z["meta/sample_id"]]}}
        for name in z.files:
            group, key = name.split("/", 1)
            if group != "meta":
                batch.setdefault(group, {})[key] = torch.from_numpy(z[name])
    return batch


def publish_checkpoints(
    ladder: Path,
    dst: Path,
    configs: list[str],
    split: str,
    n_samples: int,
    seeds: list[int] | None = None,
) -> list[str]:
    """Weights-only best checkpoints of every finished seed of ``configs`` (of ``seeds``
    only, when given: rows run on more seeds than fit the budget), their sums and the
    sample inputs under ``dst``; the published names. Nothing is written over the size
    budget."""
    sources = best_checkpoints(ladder, configs, seeds)
    dst.mkdir(parents=True, exist_ok=True)
    for name, src in sources.items():
        write_weights_only(src, dst / name)
    total = sum((dst / name).stat().st_size for name in sources)
    if total > BUDGET_BYTES:
        for name in sources:
            (dst / name).unlink()
        raise UserError(
            f"{len(sources)} weights-only checkpoints take {total / 1e6:.1f} MB, over the "
            f"{BUDGET_BYTES / 1e6:.0f} MB a results folder may hold",
            "publish the checkpoints of fewer configs (--checkpoints) or seeds "
            "(--checkpoint-seeds)",
        )
    write_samples(sample_batch(next(iter(sources.values())), split, n_samples), dst / SAMPLES)
    names = [*sources, SAMPLES]
    sums = "".join(f"{file_sha256(dst / name)}  {name}\n" for name in names)
    atomic_write_text(dst / SUMS, sums)
    return list(sources)


def check_sums(folder: Path) -> list[str]:
    """The files ``SHA256SUMS`` lists, each checked; an error naming any that differ."""
    sums = folder / SUMS
    if not sums.exists():
        raise UserError(f"{sums} does not exist", "publish with --checkpoints")
    bad, names = [], []
    for line in sums.read_text().splitlines():
        digest, name = line.split(maxsplit=1)
        path = folder / name.strip()
        names.append(name.strip())
        if not path.exists() or file_sha256(path) != digest:
            bad.append(name.strip())
    if bad:
        raise UserError(
            f"{', '.join(bad)} in {folder} do not match {SUMS} (missing or changed)",
            "restore them from the repository (git checkout -- <folder>)",
        )
    return names


@torch.no_grad()
def reproduce(results: Path, split: str = "test") -> dict[str, float]:
    """Every published checkpoint of the results folder ``results`` run on the published
    sample inputs: ``{checkpoint: largest |prediction − recorded prediction| in m}``; an
    error naming any checkpoint beyond :data:`TOLERANCE_M`."""
    folder = results / CHECKPOINTS
    names = [n for n in check_sums(folder) if n.endswith(SUFFIX)]
    batch = read_samples(folder / SAMPLES)
    ids = batch["meta"]["sample_id"]
    out, bad = {}, []
    for name in names:
        module, entry = load_module(folder / name)
        pred = module(batch)["waypoints"].float().numpy()
        cfg, seed = entry["model_config"], run_seed(entry.get("run_config"))
        table = pq.read_table(results / "records" / records_name(cfg["config_id"], seed, split))
        recorded = dict(
            zip(
                table.column("sample_id").to_pylist(), table.column("pred").to_pylist(), strict=True
            )
        )
        missing = [i for i in ids if i not in recorded]
        if missing:
            raise UserError(
                f"{name}'s records hold no rows for samples {missing[:3]}",
                f"publish the records and checkpoints of one ladder ({results})",
            )
        want = np.array([recorded[i] for i in ids], dtype=np.float64).reshape(pred.shape)
        out[name] = float(np.abs(pred - want).max())
        if out[name] > TOLERANCE_M:
            bad.append(f"{name} ({out[name]:.2e} m)")
    if bad:
        raise UserError(
            f"checkpoints do not reproduce their records: {', '.join(bad)}",
            "the checkpoints and records come from different runs: republish the ladder",
        )
    return out
