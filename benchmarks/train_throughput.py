"""Training throughput of the ladder's models: samples/s and peak memory per preset, on
synthetic batches and with the real loader, and their ratio.

Times full optimizer steps (forward, every active loss, backward, clipping, AdamW):

* ``synthetic``: batches of the preset's exact shapes made once in memory, so the figure is
  the model's alone;
* ``cache``: batches from ``LMDriveDataModule`` with the preset's loader settings (workers,
  pinned memory, the model-resolution frame cache) over a few generated ``mini`` routes,
  or the first routes of ``--data`` (never written to: labels and cache go to a temporary
  folder); the loader's start-up and prefetch are discarded as warm-up;
* ``jpeg``: the same loader decoding JPEGs on every step (the cache off).

Every config runs in its own subprocess, so peak memory is per configuration; inside it
the modes train the same model in interleaved rounds (synthetic, cache, synthetic, cache,
...) and the median round is reported, so the ratio is not at the mercy of a shared
machine's drift between processes. On a GPU it also counts the FLOPs of one step (torch's
FlopCounterMode) and reports the achieved fraction of the device's dense bf16 peak; for
the loader modes, the share of step time spent waiting for data.

    python benchmarks/train_throughput.py [--preset cpu|paper|both] [--configs ru_sidecar plain_wp]
        [--modes synthetic cache] [--steps 20] [--rounds 3] [--data DIR] [--routes 6]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import resource
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

from lit_modules.config import EncoderConfig, LossWeights, ModelConfig, PlannerConfig
from lit_modules.losses import compute_losses
from lit_modules.models import build_model, privileged_inputs
from lit_modules.presets import PRESETS, render

MODES = ("synthetic", "cache", "jpeg")
# Dense bf16 tensor-core peaks (TFLOP/s) by device-name fragment.
BF16_PEAK_TFLOPS = {
    "H100": 989.0,
    "H200": 989.0,
    "A100": 312.0,
    "L4": 121.0,
    "A10": 125.0,
    "4090": 165.0,
}


def model_config(config_id: str, preset: str) -> tuple[ModelConfig, dict]:
    r = render(config_id, preset)
    m, d = r["model"]["config"], r["data"]
    enc = EncoderConfig(
        backbone=m["encoder"]["backbone"],
        image_size=tuple(d["image_size"]),
        views=len(d["views"]),
        history=d["history"],
    )
    cfg = ModelConfig(
        config_id=config_id,
        interface=m["interface"],
        encoder=enc,
        planner=PlannerConfig(**m["planner"]),
        losses=LossWeights(**{**m["losses"], "wpd": 0.0, "final": 0.0}),
    )
    return cfg, d


def synthetic_batch(cfg: ModelConfig, b: int, device) -> dict:
    w, h = cfg.encoder.image_size
    a = 64
    g = torch.Generator().manual_seed(0)
    mask = torch.zeros(b, a, dtype=torch.bool)
    mask[:, :20] = True
    batch = {
        "inputs": {
            "images": torch.randint(
                0,
                255,
                (b, cfg.encoder.history, cfg.encoder.views, 3, h, w),
                dtype=torch.uint8,
                generator=g,
            ),
            "ego": torch.rand(b, 3, generator=g) * 5,
            "command": torch.randint(1, 7, (b,), generator=g),
            "target_point": torch.rand(b, 2, generator=g) * 20,
        },
        "targets": {
            "waypoints": torch.rand(b, 6, 2, generator=g) * 10,
            "waypoint_mask": torch.ones(b, 6, dtype=torch.bool),
        },
        "sidecar": {
            "actors": torch.randn(b, a, 10, generator=g) * 5,
            "actor_class": torch.randint(0, 3, (b, a), generator=g),
            "actor_mask": mask,
            "image_view": torch.randint(-1, 4, (b, a), generator=g),
            "image_box": torch.rand(b, a, 4, generator=g),
            "image_depth": torch.rand(b, a, generator=g) * 30,
            "relevance": torch.rand(b, a, generator=g) * 4,
            "relevant": torch.rand(b, a, generator=g) > 0.6,
            "selected": torch.arange(5).expand(b, 5).clone(),
            "actor_future": torch.randn(b, a, 6, 6, generator=g),
            "actor_future_mask": torch.ones(b, a, 6, dtype=torch.bool),
            "lights": torch.randn(b, 8, 8, generator=g),
            "light_mask": torch.ones(b, 8, dtype=torch.bool),
            "route": torch.cumsum(torch.full((b, 10, 2), 5.0), 1) * torch.tensor([1.0, 0.05]),
            "route_mask": torch.ones(b, 10, dtype=torch.bool),
            "route_scalars": torch.tensor([[20.0, 0.0, 50.0, 1.0]]).expand(b, 4).clone(),
        },
    }
    return {g_: {k: v.to(device) for k, v in grp.items()} for g_, grp in batch.items()}


def step_fn(model, cfg, opt, batch, autocast):
    def step():
        with autocast():
            priv = privileged_inputs(cfg, batch["sidecar"]) if not cfg.deployable else {}
            out = model.predict(batch["inputs"], **priv)
            loss = compute_losses(out, batch, cfg.losses)["total"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()

    return step


def _to(batch: dict, device) -> dict:
    return {
        g: (d if g == "meta" else {k: v.to(device, non_blocking=True) for k, v in d.items()})
        for g, d in batch.items()
    }


def real_batches(data: dict, mode: str, bench: dict, batch_size: int, device):
    """Batches of the preset's DataModule (``cache`` or ``jpeg``) on the benchmark data,
    moved to ``device`` as Lightning does; yields ``(batch, seconds waited for it)``."""
    from datamodules.datamodule import LMDriveDataModule

    keys = ("image_size", "views", "history", "num_workers", "pin_memory", "sample_interval")
    dm = LMDriveDataModule(
        root=bench["root"],
        labels_dir=bench["labels_dir"],
        cache=mode == "cache",
        cache_dir=bench["cache_dir"],
        batch_size=batch_size,
        split_ratio=(1.0, 0.0, 0.0),
        **{k: data[k] for k in keys},
    )
    dm.setup("fit")
    while True:
        it = iter(dm.train_dataloader())
        while True:
            t0 = time.perf_counter()
            try:
                batch = _to(next(it), device)
            except StopIteration:
                break
            if device.type == "cuda":
                torch.cuda.synchronize()
            yield batch, time.perf_counter() - t0


def batch_sources(
    cfg: ModelConfig, data: dict, modes, bench_root, b: int, device, warm_up
) -> dict[str, Iterator]:
    """One batch iterator per mode, each warmed up (the loader's start-up and whatever its
    workers prefetched meanwhile are not timed)."""
    sources = {}
    for mode in modes:
        if mode == "synthetic":
            fixed = synthetic_batch(cfg, b, device)
            sources[mode] = iter(lambda fixed=fixed: (fixed, 0.0), None)
        else:
            sources[mode] = real_batches(data, mode, bench_root, b, device)
        for _ in range(2 + (data["num_workers"] * 2 if mode != "synthetic" else 0)):
            warm_up(next(sources[mode])[0])
    return sources


def timed_rounds(sources: dict, step, steps: int, rounds: int, device) -> dict[str, list]:
    """(seconds per step, seconds waited for data) of every round of every mode, the modes
    interleaved round by round."""
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    timings: dict[str, list[tuple[float, float]]] = {m: [] for m in sources}
    for _ in range(rounds):
        for mode, source in sources.items():
            sync()
            waited = 0.0
            t0 = time.perf_counter()
            for _ in range(steps):
                batch, wait = next(source)
                waited += wait
                step(batch)
            sync()
            timings[mode].append(((time.perf_counter() - t0) / steps, waited))
    return timings


def mode_result(common: dict, mode: str, timings: list, b: int, steps: int, workers: int) -> dict:
    """The median round of one mode, with its achieved FLOP rate on a GPU."""
    dt, waited = sorted(timings)[len(timings) // 2]
    res = {
        **common,
        "mode": mode,
        "num_workers": workers if mode != "synthetic" else 0,
        "step_s": dt,
        "samples_per_s": b / dt,
        "rounds_samples_per_s": [round(b / t, 1) for t, _ in timings],
        "data_wait_fraction": waited / (dt * steps),
    }
    if "tflops_per_step" in common:
        res["achieved_tflops"] = res["tflops_per_step"] / dt
        name = torch.cuda.get_device_name(0)
        peak = next((v for k, v in BF16_PEAK_TFLOPS.items() if k in name), None)
        if peak:
            res["fraction_of_bf16_peak"] = res["achieved_tflops"] / peak
    return res


def bench(
    config_id: str,
    preset: str,
    steps: int,
    device: torch.device,
    batch_size: int | None,
    modes: tuple[str, ...] = ("synthetic",),
    bench_root: dict | None = None,
    num_workers: int | None = None,
    rounds: int = 3,
) -> list[dict]:
    """Every mode on one model, timed in ``rounds`` interleaved rounds of ``steps`` steps
    (A B A B ...), so slow drifts of a shared machine hit every mode alike; the median
    round is reported."""
    cfg, data = model_config(config_id, preset)
    if num_workers is not None:
        data = {**data, "num_workers": num_workers}
    b = batch_size or data["batch_size"]
    model = build_model(cfg).to(device).train()
    opt = torch.optim.AdamW(model.parameters(), lr=2e-4, weight_decay=1e-4)
    bf16 = device.type == "cuda" and torch.cuda.is_bf16_supported() and preset == "paper"
    autocast = (
        (lambda: torch.autocast("cuda", dtype=torch.bfloat16)) if bf16 else contextlib.nullcontext
    )

    def step(batch: dict) -> None:
        step_fn(model, cfg, opt, batch, autocast)()

    sources = batch_sources(cfg, data, modes, bench_root, b, device, step)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    timings = timed_rounds(sources, step, steps, rounds, device)
    common = {
        "config": config_id,
        "preset": preset,
        "batch": b,
        "threads": torch.get_num_threads(),
        "precision": "bf16-mixed" if bf16 else "32-true",
        "params_m": sum(p.numel() for p in model.parameters()) / 1e6,
        "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
    }
    if device.type == "cuda":
        common["peak_mem_gib"] = torch.cuda.max_memory_allocated() / 2**30
        with FlopCounterMode(display=False) as counter:
            step(next(sources[modes[-1]])[0])
        common["tflops_per_step"] = counter.get_total_flops() / 1e12
    return [
        mode_result(common, mode, timings[mode], b, steps, data["num_workers"]) for mode in modes
    ]


def run_isolated(args, preset: str, cid: str, bench_root: dict | None) -> list[dict]:
    """One config, all its modes, in a fresh interpreter: its own peak memory."""
    cmd = [sys.executable, __file__, "--one", json.dumps([preset, cid, args.modes, bench_root])]
    cmd += ["--steps", str(args.steps), "--rounds", str(args.rounds)]
    if args.num_workers is not None:
        cmd += ["--num-workers", str(args.num_workers)]
    if args.batch_size:
        cmd += ["--batch-size", str(args.batch_size)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{preset} {cid} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def line(r: dict) -> str:
    mem = (
        f"peak GPU memory {r['peak_mem_gib']:.2f} GiB"
        if "peak_mem_gib" in r
        else f"peak RSS {r['peak_rss_gib']:.2f} GiB"
    )
    text = (
        f"{r['preset']:>5} {r['config']:<14} {r['mode']:<9} workers {r['num_workers']} batch {r['batch']:>4} "
        f"{r['precision']:<10} {r['params_m']:6.2f} M  {r['samples_per_s']:8.1f} samples/s  "
        f"({r['step_s'] * 1000:.0f} ms/step, {100 * r['data_wait_fraction']:.1f} % waiting for data; "
        f"rounds {r['rounds_samples_per_s']})  {mem}"
    )
    if "achieved_tflops" in r:
        text += f"  {r['achieved_tflops']:.1f} TFLOP/s"
        if "fraction_of_bf16_peak" in r:
            text += f" = {100 * r['fraction_of_bf16_peak']:.1f} % of bf16 peak"
    return text


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--preset", default="cpu", choices=["cpu", "paper", "both"])
    p.add_argument("--configs", nargs="+", default=["ru_sidecar", "plain_wp"])
    p.add_argument("--modes", nargs="+", default=["synthetic", "cache"], choices=MODES)
    p.add_argument("--steps", type=int, default=20, help="steps per timed round")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds per mode")
    p.add_argument("--batch-size", type=int)
    p.add_argument("--data", type=Path, help="an existing dataset root (read only)")
    p.add_argument("--routes", type=int, default=6, help="routes for the loader modes")
    p.add_argument("--num-workers", type=int, help="loader workers (default: the preset's)")
    p.add_argument("--one", help=argparse.SUPPRESS)
    args = p.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if args.one:
        preset, cid, modes, bench_root = json.loads(args.one)
        r = bench(
            cid,
            preset,
            args.steps,
            device,
            args.batch_size,
            tuple(modes),
            bench_root,
            args.num_workers,
            args.rounds,
        )
        print(json.dumps(r))
        return
    dev = (
        torch.cuda.get_device_name(0)
        if device.type == "cuda"
        else f"cpu, {torch.get_num_threads()} threads"
    )
    print(f"device: {dev}")
    presets = list(PRESETS) if args.preset == "both" else [args.preset]
    real = [m for m in args.modes if m != "synthetic"]
    for preset in presets:
        with contextlib.ExitStack() as stack:
            bench_root = None
            if real:
                from bench_data import bench_data

                from datamodules.frame_cache.store import CacheKey

                _, data = model_config(args.configs[0], preset)
                key = CacheKey(tuple(data["image_size"]), tuple(data["views"]))
                bd = stack.enter_context(bench_data(args.data, args.routes, 2, key))
                bench_root = {
                    "root": str(bd.root),
                    "labels_dir": str(bd.labels_dir),
                    "cache_dir": str(bd.cache_dir),
                }
            for cid in args.configs:
                results = {r["mode"]: r for r in run_isolated(args, preset, cid, bench_root)}
                for r in results.values():
                    print(line(r), flush=True)
                if "synthetic" in results:
                    for m in real:
                        ratio = results[m]["samples_per_s"] / results["synthetic"]["samples_per_s"]
                        print(f"      {cid}: {m} loader / synthetic = {ratio:.2f}", flush=True)


if __name__ == "__main__":
    main()
