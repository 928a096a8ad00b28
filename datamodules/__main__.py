"""``python -m datamodules build-labels ROOT`` and ``python -m datamodules inspect ROUTE_DIR --frame N``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from datamodules.errors import DataError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m datamodules", description=__doc__)
    sub = parser.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build-labels", help="build the offline sidecar labels of every route")
    b.add_argument("root", type=Path, help="dataset root")
    b.add_argument("--workers", type=int, default=1)
    b.add_argument("--labels-dir", type=Path, help="write labels here instead of inside the routes")
    b.add_argument("--force", action="store_true", help="rebuild even up-to-date labels")
    b.add_argument("--quiet", action="store_true")
    i = sub.add_parser("inspect", help="print one canonical sample of a route")
    i.add_argument("route", type=Path, help="route folder")
    i.add_argument("--frame", type=int, required=True)
    i.add_argument("--json", action="store_true", help="print the DESIGN §5 JSON shape")
    i.add_argument("--history", type=int, default=None, help="history frames (default 3)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.cmd == "build-labels":
            from datamodules.sidecar.build import build_labels

            summary = build_labels(
                args.root, args.workers, args.labels_dir, args.force, progress=not args.quiet
            )
            print(json.dumps(summary, indent=2))
            return 1 if summary["status"].get("failed") else 0
        from datamodules.inspect import inspect_sample, render_text

        sample = inspect_sample(args.route, args.frame, history=args.history)
        print(json.dumps(sample, indent=1) if args.json else render_text(sample))
        return 0
    except DataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
