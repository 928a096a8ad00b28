"""Closed-loop steps per second: render the four views + model forward + SUMO step.

Generates the ``tiny`` preset into a temporary folder (or uses ``--data``), then drives its
first route three ways in this one process: the constant-velocity reference (SUMO and the
controller only, no rendering), and the checkpoint with rendering. Prints steps/s of each
and the model's share per step; the issue's target is >= 10 steps/s per core with the
``cpu`` preset (128x96 model input).

    python benchmarks/drive_throughput.py --checkpoint runs/cpu/ru_sidecar/seed0/checkpoints/best.ckpt
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from lit_modules.drive.episode import DriveLimits
from lit_modules.drive.policies import ConstantVelocityPolicy, ModelPolicy
from lit_modules.drive.routes import drive, expert_episode, route_setting

DEFAULT = Path("runs/cpu/ru_sidecar/seed0/checkpoints/best.ckpt")


class Timed:
    """A policy wrapper that times the policy's own work (input building and forward)."""

    def __init__(self, policy):
        self.policy, self.seconds, self.calls = policy, 0.0, 0
        self.name, self.needs_images = policy.name, policy.needs_images

    def reset(self) -> None:
        self.policy.reset()

    def observe(self, obs) -> None:
        self.policy.observe(obs)

    def waypoints(self, obs):
        t0 = time.perf_counter()
        out = self.policy.waypoints(obs)
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        return out


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--checkpoint", type=Path, default=DEFAULT)
    p.add_argument("--data", type=Path, help="a generated dataset (default: tiny, generated)")
    p.add_argument("--seconds", type=float, default=20.0, help="time limit of each drive")
    args = p.parse_args()
    if not args.checkpoint.exists():
        sys.exit(f"error: {args.checkpoint} not found; train one first (python -m lit_modules.fit)")
    root = args.data
    if root is None:
        from datamodules.sim.generate import generate
        from datamodules.sim.presets import get_preset

        root = Path(tempfile.mkdtemp(prefix="drive-bench-"))
        generate(root, get_preset("tiny"), seed=0, workers=1, progress=False)
    route = sorted(root.glob("routes_*"))[0]
    setting = route_setting(route, render=True)
    expert = expert_episode(setting)
    limits = DriveLimits(args.seconds, 5)
    t0 = time.perf_counter()
    base = drive(setting, expert, ConstantVelocityPolicy(), limits)
    base_s = time.perf_counter() - t0
    model = Timed(ModelPolicy(args.checkpoint, setting.resolution))
    t0 = time.perf_counter()
    run = drive(setting, expert, model, limits)
    run_s = time.perf_counter() - t0
    print(f"route {route.name} at {setting.resolution[0]}x{setting.resolution[1]} per view")
    print(f"SUMO + controller only (const_vel): {base.steps / base_s:7.1f} steps/s")
    print(
        f"render 4 views + {model.name} forward + SUMO: {run.steps / run_s:7.1f} steps/s "
        f"({1000 * run_s / run.steps:.1f} ms/step, of which the model "
        f"{1000 * model.seconds / max(model.calls, 1):.1f} ms)"
    )


if __name__ == "__main__":
    main()
