"""``python -m datamodules.sim generate ...``: make LMDrive-layout routes with the embedded simulator."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from datamodules.cli import add_engine_arguments, image_size
from datamodules.errors import command
from datamodules.sim.presets import PRESETS, get_preset
from datamodules.sim.towns import TOWNS


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m datamodules.sim", description=__doc__)
    sub = parser.add_subparsers(dest="cmd", required=True)
    gen = sub.add_parser("generate", help="simulate and write routes in the LMDrive layout")
    gen.add_argument("--out", type=Path, required=True, help="dataset root to write")
    gen.add_argument(
        "--preset", default="quick", help=f"one of {', '.join(PRESETS)} (default quick)"
    )
    gen.add_argument("--routes", type=int, help="number of routes (default: the preset's)")
    gen.add_argument(
        "--seed", type=int, help="dataset seed (default: the preset's, 0 but for pretrain's 1000)"
    )
    add_engine_arguments(gen)
    gen.add_argument(
        "--towns",
        nargs="+",
        help=f"town presets: {', '.join(f'{t.name}/{t.town_id}' for t in TOWNS)}",
    )
    gen.add_argument("--weathers", nargs="+", type=int, help="weather ids (default: the preset's)")
    gen.add_argument("--resolution", type=image_size, help="per-view WxH (default: the preset's)")
    gen.add_argument("--no-masks", action="store_true", help="skip the per-view instance-id masks")
    gen.add_argument(
        "--dense-targets",
        action="store_true",
        help="also write depth_full/ and layout_full/ (static-scene depth and road layout)",
    )
    gen.add_argument(
        "--exclude",
        type=Path,
        action="append",
        default=[],
        metavar="DATA_ROOT",
        help="re-draw any route that this dataset also holds (repeatable; e.g. data/mini)",
    )
    gen.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


@command
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from datamodules.sim.generate import generate

    try:
        preset = get_preset(args.preset).with_overrides(
            routes=args.routes,
            towns=tuple(args.towns) if args.towns else None,
            weathers=tuple(args.weathers) if args.weathers else None,
            resolution=args.resolution,
            masks=False if args.no_masks else None,
            dense_targets=True if args.dense_targets else None,
        )
        seed = preset.default_seed if args.seed is None else args.seed
        summary = generate(
            args.out,
            preset,
            seed,
            args.workers,
            progress=not args.quiet,
            ray=args.ray,
            exclude=tuple(args.exclude),
        )
    except KeyboardInterrupt:
        print("interrupted: complete routes were kept, partial ones removed", file=sys.stderr)
        return 130
    print(json.dumps(summary, indent=2))
    print(f"wrote {summary['routes_kept']} routes ({summary['frames']} frames) to {args.out}")
    return 0 if summary["routes_kept"] > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
