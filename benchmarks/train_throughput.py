"""Training throughput of the ladder's models: samples/s and peak memory per preset.

Times full optimizer steps (forward, every active loss, backward, clipping, AdamW) on
synthetic batches of the preset's exact shapes, so the figure is the model's and not the
loader's. On a GPU it also counts the FLOPs of one step (torch's FlopCounterMode) and
reports the achieved fraction of the device's dense bf16 peak.

    python benchmarks/train_throughput.py [--preset cpu|paper|both] [--configs ru_sidecar plain_wp] [--steps 10]
"""

from __future__ import annotations

import argparse
import contextlib
import resource
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from lit_modules.config import EncoderConfig, LossWeights, ModelConfig, PlannerConfig
from lit_modules.losses import compute_losses
from lit_modules.models import build_model, privileged_inputs
from lit_modules.presets import PRESETS, render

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
    m, d = r["model"], r["data"]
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


def bench(
    config_id: str, preset: str, steps: int, device: torch.device, batch_size: int | None
) -> dict:
    cfg, data = model_config(config_id, preset)
    b = batch_size or data["batch_size"]
    model = build_model(cfg).to(device).train()
    opt = torch.optim.AdamW(model.parameters(), lr=2e-4, weight_decay=1e-4)
    bf16 = device.type == "cuda" and torch.cuda.is_bf16_supported() and preset == "paper"
    autocast = (
        (lambda: torch.autocast("cuda", dtype=torch.bfloat16)) if bf16 else contextlib.nullcontext
    )
    batch = synthetic_batch(cfg, b, device)
    step = step_fn(model, cfg, opt, batch, autocast)
    for _ in range(2):
        step()
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    sync()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    sync()
    dt = (time.perf_counter() - t0) / steps
    res = {
        "config": config_id,
        "preset": preset,
        "batch": b,
        "precision": "bf16-mixed" if bf16 else "32-true",
        "params_m": sum(p.numel() for p in model.parameters()) / 1e6,
        "step_s": dt,
        "samples_per_s": b / dt,
    }
    if device.type == "cuda":
        res["peak_mem_gib"] = torch.cuda.max_memory_allocated() / 2**30
        with FlopCounterMode(display=False) as counter:
            step()
        flops = counter.get_total_flops()
        res["tflops_per_step"] = flops / 1e12
        name = torch.cuda.get_device_name(0)
        peak = next((v for k, v in BF16_PEAK_TFLOPS.items() if k in name), None)
        res["achieved_tflops"] = flops / dt / 1e12
        if peak:
            res["fraction_of_bf16_peak"] = res["achieved_tflops"] / peak
    else:
        res["peak_rss_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    return res


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--preset", default="cpu", choices=["cpu", "paper", "both"])
    p.add_argument("--configs", nargs="+", default=["ru_sidecar", "plain_wp"])
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--batch-size", type=int)
    args = p.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = (
        torch.cuda.get_device_name(0)
        if device.type == "cuda"
        else f"cpu, {torch.get_num_threads()} threads"
    )
    print(f"device: {dev}")
    presets = list(PRESETS) if args.preset == "both" else [args.preset]
    for preset in presets:
        for cid in args.configs:
            r = bench(cid, preset, args.steps, device, args.batch_size)
            mem = (
                f"peak GPU memory {r['peak_mem_gib']:.2f} GiB"
                if "peak_mem_gib" in r
                else f"peak RSS {r['peak_rss_gib']:.2f} GiB"
            )
            line = (
                f"{preset:>5} {cid:<18} batch {r['batch']:>4} {r['precision']:<10} {r['params_m']:6.2f} M params  "
                f"{r['samples_per_s']:8.1f} samples/s  ({r['step_s'] * 1000:.0f} ms/step)  {mem}"
            )
            if "achieved_tflops" in r:
                line += f"  {r['achieved_tflops']:.1f} TFLOP/s"
                if "fraction_of_bf16_peak" in r:
                    line += f" = {100 * r['fraction_of_bf16_peak']:.1f} % of bf16 peak"
            print(line)


if __name__ == "__main__":
    main()
