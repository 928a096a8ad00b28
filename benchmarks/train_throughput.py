"""Training throughput of the ladder's models: samples/s, where a step's time goes, model
FLOPs per sample and the achieved fraction of the machine's peak (MFU), for today's step
and the faster recipes, measured in one run.

Times full optimizer steps (forward, every active loss, backward, clipping, AdamW):

* ``synthetic``: batches of the preset's exact shapes made once in memory, so the figure is
  the model's alone;
* ``cache``: batches from ``LMDriveDataModule`` with the preset's loader settings (workers,
  pinned memory, the model-resolution frame cache) over a few generated ``mini`` routes,
  or the first routes of ``--data`` (never written to: labels and cache go to a temporary
  folder); the loader's start-up and prefetch are discarded as warm-up;
* ``jpeg``: the same loader decoding JPEGs on every step (the cache off).

A *variant* is a step recipe: ``today`` (the step as the published ladder ran it: the
preset's encoder, AdamW's per-parameter loop), ``preset`` (the preset as it stands: fused
AdamW and its encoder), and either with ``+`` modifiers: ``+backbone=<timm name>``,
``+newest-grad`` / ``+history-grad`` (the gradient through the newest history frame only,
or through all), ``+frozen=K`` (the backbone's first K feature stages fixed), ``+loop``
(per-parameter AdamW), ``+features`` / ``+images`` (batches that carry the frozen stages'
output from the frozen-feature cache, or the images), ``+compile`` (``torch.compile``,
inductor; its compile
time is reported apart). Every (config, variant) runs in its own subprocess with the same
thread count, so peak memory is per run; inside it the modes train the same model in
interleaved rounds and the median round is reported. The first variant is the baseline of
the ratios.

Each step is split into batch assembly (waiting for the loader), encoder forward, the rest
of the forward (planner and heads), losses, backward and optimizer (clipping, step). FLOPs
are counted with torch's ``FlopCounterMode`` over one full step; its convolution-backward
formula ignores ``groups`` for the weight gradient (a depthwise convolution's is counted
``channels`` times over), so a groups-aware formula replaces it. On a CPU, the peak is a
dense fp32 matmul timed in the same process with the same threads; on a GPU, the device's
dense bf16 peak from its datasheet.

    python benchmarks/train_throughput.py [--preset cpu|paper|both] [--configs plain_wp ...]
        [--variants today preset ...] [--modes synthetic cache] [--threads 1] [--steps 20]
        [--rounds 3] [--data DIR] [--routes 6]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode, conv_flop_count

from datamodules.config import CacheConfig, DataConfig, LabelConfig, SplitConfig
from lit_modules.config import EncoderConfig, LossWeights, ModelConfig, PlannerConfig
from lit_modules.losses import compute_losses
from lit_modules.models import build_model, privileged_inputs
from lit_modules.module import adamw
from lit_modules.presets import PRESETS, render

MODES = ("synthetic", "cache", "jpeg")
PHASES = ("data", "encoder", "planner_heads", "losses", "backward", "optimizer")
# The encoder of the step the published ladder ran, per preset.
TODAY_BACKBONE = {"cpu": "mobilenetv3_small_050", "paper": "convnext_tiny"}
# Dense bf16 tensor-core peaks (TFLOP/s) by device-name fragment.
BF16_PEAK_TFLOPS = {
    "H100": 989.0,
    "H200": 989.0,
    "A100": 312.0,
    "L4": 121.0,
    "A10": 125.0,
    "4090": 165.0,
}


def model_config(config_id: str, preset: str) -> tuple[ModelConfig, DataConfig]:
    r = render(config_id, preset)
    m, d = r["model"]["config"], DataConfig.from_dict(r["data"]["config"])
    enc = EncoderConfig(
        **m["encoder"], image_size=d.image_size, views=len(d.views), history=d.history
    )
    cfg = ModelConfig(
        config_id=config_id,
        interface=m["interface"],
        encoder=enc,
        planner=PlannerConfig(**m["planner"]),
        losses=LossWeights(**{**m["losses"], "wpd": 0.0, "final": 0.0}),
    )
    return cfg, d


def parse_variant(variant: str, preset: str) -> tuple[dict, list[str]]:
    """A variant's settings: ``backbone``, ``history_grad``, ``fused`` (AdamW) and
    ``compile``; ``None`` keeps the preset's."""
    base, *mods = variant.split("+")
    if base not in ("today", "preset"):
        raise SystemExit(f"unknown variant {variant!r}: start with today or preset")
    settings = {
        "backbone": None,
        "history_grad": None,
        "frozen_stages": None,
        "fused": base == "preset",
        "compile": False,
        "features": None,
    }
    if base == "today":
        settings["backbone"], settings["history_grad"] = TODAY_BACKBONE[preset], True
        settings["frozen_stages"], settings["features"] = 0, False
    for mod in mods:
        key, _, value = mod.partition("=")
        if key == "backbone" and value:
            settings["backbone"] = value
        elif key == "frozen" and value:
            settings["frozen_stages"] = int(value)
        elif key == "newest-grad":
            settings["history_grad"] = False
        elif key == "history-grad":
            settings["history_grad"] = True
        elif key in ("features", "images"):
            settings["features"] = key == "features"
        elif key == "loop":
            settings["fused"] = False
        elif key == "fused":
            settings["fused"] = True
        elif key == "compile":
            settings["compile"] = True
        else:
            raise SystemExit(f"unknown variant modifier {mod!r} in {variant!r}")
    return settings, mods


def synthetic_batch(cfg: ModelConfig, b: int, device) -> dict:
    w, h = cfg.encoder.image_size
    a = 64
    g = torch.Generator().manual_seed(0)
    mask = torch.zeros(b, a, dtype=torch.bool)
    mask[:, :20] = True
    images = torch.randint(
        0, 255, (b, cfg.encoder.history, cfg.encoder.views, 3, h, w), dtype=torch.uint8, generator=g
    )
    batch = {
        "inputs": {
            # The loader's layout: channels-last per image.
            "images": images.permute(0, 1, 2, 4, 5, 3).contiguous().permute(0, 1, 2, 5, 3, 4),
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


class PhaseClock:
    """Seconds per phase of a step; the encoder's forward is timed by hooks on it."""

    def __init__(self, device: torch.device, encoder: torch.nn.Module | None):
        self.sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
        self.seconds: dict[str, float] = defaultdict(float)
        self._t0 = 0.0
        if encoder is not None:
            encoder.register_forward_pre_hook(self._encoder_start)
            encoder.register_forward_hook(self._encoder_end)

    def _encoder_start(self, *_):
        self.sync()
        self._t0 = time.perf_counter()

    def _encoder_end(self, *_):
        self.sync()
        self.seconds["encoder"] += time.perf_counter() - self._t0

    @contextlib.contextmanager
    def phase(self, name: str):
        self.sync()
        t0 = time.perf_counter()
        yield
        self.sync()
        self.seconds[name] += time.perf_counter() - t0

    def take(self) -> dict[str, float]:
        out = dict(self.seconds)
        self.seconds.clear()
        return out


def make_step(model, forward, cfg, opt, clock: PhaseClock, autocast):
    """One optimizer step as the LightningModule and Trainer run it, timed by phase."""

    def step(batch: dict) -> None:
        with autocast():
            with clock.phase("forward"):
                priv = privileged_inputs(cfg, batch["sidecar"]) if not cfg.deployable else {}
                if "frozen" in batch:
                    with model.encoder.precomputed(batch["frozen"]["features"]):
                        out = forward(batch["inputs"], priv)
                else:
                    out = forward(batch["inputs"], priv)
            with clock.phase("losses"):
                loss = compute_losses(out, batch, cfg.losses)["total"]
        with clock.phase("backward"):
            opt.zero_grad(set_to_none=True)
            loss.backward()
        with clock.phase("optimizer"):
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()

    return step


def grouped_conv_backward_flop(
    grad_out_shape, x_shape, w_shape, _bias, _stride, _padding, _dilation, transposed,
    _output_padding, _groups, output_mask, out_shape, **kwargs
) -> int:  # fmt: skip
    """Convolution backward: the input and the weight gradient each cost what the forward
    does (``w_shape`` already divides the input channels by the groups)."""
    forward = conv_flop_count(x_shape, w_shape, grad_out_shape, transposed)
    return forward * (int(output_mask[0]) + int(output_mask[1]))


def step_flops(step, batch) -> int:
    with FlopCounterMode(
        display=False,
        custom_mapping={torch.ops.aten.convolution_backward: grouped_conv_backward_flop},
    ) as counter:
        step(batch)
    return counter.get_total_flops()


def matmul_peak_flops(device: torch.device, n: int = 1024, seconds: float = 1.5) -> float:
    """Dense fp32 matmul FLOP/s with the current threads: the CPU's practical peak."""
    a = torch.randn(n, n, device=device)
    b = torch.randn(n, n, device=device)
    a @ b
    reps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        a @ b
        reps += 1
    return 2 * n**3 * reps / (time.perf_counter() - t0)


def _to(batch: dict, device) -> dict:
    return {
        g: (d if g == "meta" else {k: v.to(device, non_blocking=True) for k, v in d.items()})
        for g, d in batch.items()
    }


def real_batches(data: DataConfig, mode: str, bench: dict, batch_size: int, device, encoder=None):
    """Batches of the preset's DataModule (``cache`` or ``jpeg``) on the benchmark data,
    moved to ``device`` as Lightning does; yields ``(batch, seconds waited for it)``."""
    from datamodules.datamodule import LMDriveDataModule
    from lit_modules.frozen_features import build_frozen_features

    config = DataConfig(
        root=bench["root"],
        labels=LabelConfig(dir=bench["labels_dir"]),
        splits=SplitConfig(ratio=(1.0, 0.0, 0.0)),
        image_size=data.image_size,
        views=data.views,
        history=data.history,
        sample_interval=data.sample_interval,
        loader=replace(data.loader, batch_size=batch_size, eval_batch_size=None),
        cache=CacheConfig(
            enabled=mode == "cache",
            dir=bench["cache_dir"],
            frozen_features=encoder is not None and mode == "cache",
        ),
    )
    dm = LMDriveDataModule(config)
    dm.setup("fit")
    if config.cache.frozen_features:
        dm.use_frozen_features(build_frozen_features(dm, encoder)["name"])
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


def with_frozen_features(batch: dict, encoder) -> dict:
    """The batch as the frozen-feature cache serves it: the frozen stages' output of its
    images in a ``frozen`` group, and black images of the same shape."""
    images = batch["inputs"]["images"]
    f = encoder.frozen_features(images)
    frozen = {"features": f.reshape(*images.shape[:3], *f.shape[1:])}
    blank = torch.zeros((), dtype=images.dtype, device=images.device).expand(images.shape)
    return {**batch, "inputs": {**batch["inputs"], "images": blank}, "frozen": frozen}


def batch_sources(
    cfg: ModelConfig, data: DataConfig, modes, bench_root, b: int, device, warm_up, encoder=None
) -> dict[str, Iterator]:
    """One batch iterator per mode, each warmed up (the loader's start-up and whatever its
    workers prefetched meanwhile are not timed); with ``encoder``, batches carry its frozen
    stages' output (the loader modes build the cache for the benchmark data first)."""
    sources = {}
    for mode in modes:
        if mode == "synthetic":
            fixed = synthetic_batch(cfg, b, device)
            if encoder is not None:
                fixed = with_frozen_features(fixed, encoder)
            sources[mode] = iter(lambda fixed=fixed: (fixed, 0.0), None)
        else:
            sources[mode] = real_batches(data, mode, bench_root, b, device, encoder)
        for _ in range(2 + (data.loader.num_workers * 2 if mode != "synthetic" else 0)):
            warm_up(next(sources[mode])[0])
    return sources


def timed_rounds(sources: dict, step, clock: PhaseClock, steps: int, rounds: int) -> dict:
    """Per mode, every round's (seconds per step, seconds per phase per step), the modes
    interleaved round by round."""
    timings: dict[str, list[tuple[float, dict]]] = {m: [] for m in sources}
    for _ in range(rounds):
        for mode, source in sources.items():
            clock.take()
            with clock.phase("step"):
                for _ in range(steps):
                    with clock.phase("data"):
                        batch, _wait = next(source)
                    step(batch)
            phases = {k: v / steps for k, v in clock.take().items()}
            timings[mode].append((phases.pop("step"), phases))
    return timings


def split_phases(p: dict) -> dict[str, float]:
    """The step's phases, the forward split into encoder and the rest."""
    enc = p.get("encoder", 0.0)
    return {
        "data": p.get("data", 0.0),
        "encoder": enc,
        "planner_heads": p.get("forward", 0.0) - enc,
        "losses": p.get("losses", 0.0),
        "backward": p.get("backward", 0.0),
        "optimizer": p.get("optimizer", 0.0),
    }


def mode_result(common: dict, mode: str, timings: list, b: int, workers: int) -> dict:
    """The median round of one mode, with its FLOP rate against the peak."""
    dt, phases = sorted(timings, key=lambda r: r[0])[len(timings) // 2]
    res = {
        **common,
        "mode": mode,
        "num_workers": workers if mode != "synthetic" else 0,
        "step_s": dt,
        "samples_per_s": b / dt,
        "rounds_samples_per_s": [round(b / t, 1) for t, _ in timings],
        "phases_s": split_phases(phases),
        "data_wait_fraction": phases.get("data", 0.0) / dt,
    }
    if "flops_per_step" in common:
        res["achieved_gflops"] = common["flops_per_step"] / dt / 1e9
        if common.get("peak_gflops"):
            res["mfu"] = res["achieved_gflops"] / common["peak_gflops"]
    return res


def bench(
    config_id: str,
    preset: str,
    variant: str,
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
    settings, _ = parse_variant(variant, preset)
    keys = ("backbone", "history_grad", "frozen_stages")
    encoder = {k: settings[k] for k in keys if settings[k] is not None}
    # Weights do not change the speed: every variant starts from the same random init.
    cfg = replace(cfg, encoder=replace(cfg.encoder, pretrained_path=None, **encoder))
    if num_workers is not None:
        data = replace(data, loader=replace(data.loader, num_workers=num_workers))
    b = batch_size or data.loader.batch_size
    torch.manual_seed(0)
    model = build_model(cfg).to(device).train()
    opt = adamw(model.parameters(), 2e-4, 1e-4, fused=settings["fused"])
    bf16 = device.type == "cuda" and torch.cuda.is_bf16_supported() and preset == "paper"
    autocast = (
        (lambda: torch.autocast("cuda", dtype=torch.bfloat16)) if bf16 else contextlib.nullcontext
    )
    clock = PhaseClock(device, getattr(model, "encoder", None))
    compiled = torch.compile(model) if settings["compile"] else model

    def forward(inputs, priv):
        return compiled(**inputs, **priv) if settings["compile"] else model.predict(inputs, **priv)

    step = make_step(model, forward, cfg, opt, clock, autocast)
    encoder = getattr(model, "encoder", None)
    split = encoder is not None and encoder.split is not None
    features = (
        settings["features"] if settings["features"] is not None else data.cache.frozen_features
    )
    t0 = time.perf_counter()
    sources = batch_sources(
        cfg, data, modes, bench_root, b, device, step, encoder if features and split else None
    )
    warm_up_s = time.perf_counter() - t0
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    timings = timed_rounds(sources, step, clock, steps, rounds)
    flops = step_flops(step, next(sources[modes[0]])[0])
    common = {
        "config": config_id,
        "preset": preset,
        "variant": variant,
        "backbone": cfg.encoder.backbone if cfg.capabilities.looks_at_cameras else "-",
        "fused_adamw": settings["fused"],
        "frozen_features": bool(features and split),
        "warm_up_s": warm_up_s,
        "batch": b,
        "threads": torch.get_num_threads(),
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", ""),
        "precision": "bf16-mixed" if bf16 else "32-true",
        "params_m": sum(p.numel() for p in model.parameters()) / 1e6,
        "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
        "flops_per_step": flops,
        "gflops_per_sample": flops / b / 1e9,
    }
    if device.type == "cuda":
        common["peak_mem_gib"] = torch.cuda.max_memory_allocated() / 2**30
        name = torch.cuda.get_device_name(0)
        peak = next((v for k, v in BF16_PEAK_TFLOPS.items() if k in name), None)
        common["peak_gflops"] = peak * 1e3 if peak and bf16 else None
    else:
        common["peak_gflops"] = matmul_peak_flops(device) / 1e9
    clock.take()
    return [mode_result(common, mode, timings[mode], b, data.loader.num_workers) for mode in modes]


def run_isolated(args, preset: str, cid: str, variant: str, bench_root: dict | None) -> list[dict]:
    """One (config, variant), all its modes, in a fresh interpreter: its own peak memory."""
    cmd = [sys.executable, __file__, "--one", json.dumps([preset, cid, variant, args.modes, bench_root])]  # fmt: skip
    cmd += ["--steps", str(args.steps), "--rounds", str(args.rounds)]
    if args.num_workers is not None:
        cmd += ["--num-workers", str(args.num_workers)]
    if args.batch_size:
        cmd += ["--batch-size", str(args.batch_size)]
    env = dict(os.environ)
    if args.threads:
        env["OMP_NUM_THREADS"] = str(args.threads)
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise SystemExit(f"{preset} {cid} {variant} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def line(r: dict) -> str:
    mem = (
        f"peak GPU memory {r['peak_mem_gib']:.2f} GiB"
        if "peak_mem_gib" in r
        else f"peak RSS {r['peak_rss_gib']:.2f} GiB"
    )
    text = (
        f"{r['preset']:>5} {r['config']:<12} {r['variant']:<32} {r['mode']:<9} "
        f"{r['params_m']:5.2f} M {r['samples_per_s']:7.1f} samples/s "
        f"({r['step_s'] * 1000:.0f} ms/step; rounds {r['rounds_samples_per_s']}) "
        f"{r['gflops_per_sample']:.3f} GFLOP/sample {r['achieved_gflops']:.1f} GFLOP/s"
    )
    if r.get("mfu") is not None:
        text += f" = {100 * r['mfu']:.1f} % of {r['peak_gflops']:.0f}"
    return f"{text}  {mem}"


def phase_table(rows: list[dict]) -> str:
    head = (
        "| config | variant | samples/s | ratio | "
        + " | ".join(PHASES)
        + " | GFLOP/sample | GFLOP/s | MFU |"
    )
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    base = {}
    for r in rows:
        base.setdefault((r["config"], r["mode"]), r["samples_per_s"])
        ph = r["phases_s"]
        share = " | ".join(f"{100 * ph[p] / r['step_s']:.0f} %" for p in PHASES)
        mfu = f"{100 * r['mfu']:.1f} %" if r.get("mfu") is not None else "–"
        out.append(
            f"| {r['config']} | {r['variant']} | {r['samples_per_s']:.1f} | "
            f"{r['samples_per_s'] / base[(r['config'], r['mode'])]:.2f} | {share} | "
            f"{r['gflops_per_sample']:.3f} | {r['achieved_gflops']:.1f} | {mfu} |"
        )
    return "\n".join(out)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--preset", default="cpu", choices=["cpu", "paper", "both"])
    p.add_argument("--configs", nargs="+", default=["plain_wp", "wp_student", "ru_sidecar"])
    p.add_argument("--variants", nargs="+", default=["today", "preset"])
    p.add_argument("--modes", nargs="+", default=["synthetic"], choices=MODES)
    p.add_argument("--threads", type=int, help="OMP_NUM_THREADS of every run (default: inherited)")
    p.add_argument("--steps", type=int, default=20, help="steps per timed round")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds per mode")
    p.add_argument("--batch-size", type=int)
    p.add_argument("--data", type=Path, help="an existing dataset root (read only)")
    p.add_argument("--routes", type=int, default=6, help="routes for the loader modes")
    p.add_argument("--num-workers", type=int, help="loader workers (default: the preset's)")
    p.add_argument("--json", type=Path, help="also write every result here")
    p.add_argument("--one", help=argparse.SUPPRESS)
    args = p.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if args.one:
        preset, cid, variant, modes, bench_root = json.loads(args.one)
        r = bench(
            cid,
            preset,
            variant,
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
    threads = args.threads or int(os.environ.get("OMP_NUM_THREADS", 0)) or os.cpu_count()
    dev = torch.cuda.get_device_name(0) if device.type == "cuda" else f"cpu, {threads} threads"
    print(f"device: {dev}", flush=True)
    presets = list(PRESETS) if args.preset == "both" else [args.preset]
    real = [m for m in args.modes if m != "synthetic"]
    rows: list[dict] = []
    for preset in presets:
        with contextlib.ExitStack() as stack:
            bench_root = None
            if real:
                from bench_data import bench_data

                from datamodules.frame_cache.store import CacheKey

                _, data = model_config(args.configs[0], preset)
                key = CacheKey(data.image_size, data.views)
                bd = stack.enter_context(bench_data(args.data, args.routes, 2, key))
                bench_root = {
                    "root": str(bd.root),
                    "labels_dir": str(bd.labels_dir),
                    "cache_dir": str(bd.cache_dir),
                }
            # Variants interleaved per config, so drifts hit the baseline and the rest alike.
            for cid in args.configs:
                for variant in args.variants:
                    results = run_isolated(args, preset, cid, variant, bench_root)
                    for r in results:
                        print(line(r), flush=True)
                    rows.extend(results)
    for mode in args.modes:
        print(f"\n{mode} batches, {dev}:\n" + phase_table([r for r in rows if r["mode"] == mode]))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
