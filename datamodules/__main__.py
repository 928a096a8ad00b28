"""``python -m datamodules build-labels ROOT``, ``python -m datamodules cache ROOT --image-size WxH``
and ``python -m datamodules inspect ROUTE_DIR --frame N``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from datamodules.cli import add_engine_arguments, image_size
from datamodules.errors import command
from datamodules.lmdrive.conventions import VIEWS
from datamodules.parallel import Engine


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m datamodules", description=__doc__)
    sub = parser.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build-labels", help="build the offline sidecar labels of every route")
    b.add_argument("root", type=Path, help="dataset root")
    add_engine_arguments(b)
    b.add_argument("--labels-dir", type=Path, help="write labels here instead of inside the routes")
    b.add_argument("--force", action="store_true", help="rebuild even up-to-date labels")
    b.add_argument("--quiet", action="store_true")
    c = sub.add_parser("cache", help="build the model-resolution frame cache of every route")
    c.add_argument("root", type=Path, help="dataset root")
    c.add_argument("--image-size", type=image_size, required=True, help="per-view WxH, e.g. 128x96")
    c.add_argument("--views", nargs="+", default=list(VIEWS), choices=VIEWS)
    c.add_argument(
        "--cache-dir", type=Path, help="write the cache here instead of inside the routes"
    )
    c.add_argument("--force", action="store_true", help="rebuild even up-to-date shards")
    c.add_argument("--quiet", action="store_true")
    add_engine_arguments(c)
    i = sub.add_parser("inspect", help="print one canonical sample of a route")
    i.add_argument("route", type=Path, help="route folder")
    i.add_argument("--frame", type=int, required=True)
    i.add_argument("--json", action="store_true", help="print the DESIGN §5 JSON shape")
    i.add_argument("--history", type=int, default=None, help="history frames (default 3)")
    return parser


@command
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd == "build-labels":
        from datamodules.sidecar.build import build_labels

        summary = build_labels(
            args.root,
            args.workers,
            args.labels_dir,
            args.force,
            progress=not args.quiet,
            ray=args.ray,
        )
        print(json.dumps(summary, indent=2))
        return 1 if summary["status"].get("failed") else 0
    if args.cmd == "cache":
        return _cache(args)
    from datamodules.inspection import inspect_sample, render_text

    sample = inspect_sample(args.route, args.frame, history=args.history)
    print(json.dumps(sample, indent=1) if args.json else render_text(sample))
    return 0


def _cache(args) -> int:
    from datamodules.frame_cache.build import build_frame_cache
    from datamodules.frame_cache.store import CacheKey

    summary = build_frame_cache(
        args.root,
        CacheKey(args.image_size, tuple(args.views)),
        Engine(args.workers, args.ray),
        args.cache_dir,
        args.force,
        progress=not args.quiet,
    )
    print(json.dumps({k: v for k, v in summary.items() if k != "bad_images"}, indent=2))
    if summary["bad_images"]:
        print(f"{len(summary['bad_images'])} undecodable images (frames left out):")
        print("\n".join(f"  {p}" for p in summary["bad_images"]))
    return 1 if summary["status"].get("failed") else 0


if __name__ == "__main__":
    sys.exit(main())
