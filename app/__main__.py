"""``python -m app --checkpoint PATH [--reports DIR] [--host 127.0.0.1] [--port 8000]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from datamodules.errors import command


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m app", description=__doc__)
    p.add_argument("--checkpoint", type=Path, required=True, help="a deployable model's checkpoint")
    p.add_argument(
        "--reports",
        type=Path,
        help="a folder built by python -m reports build, served under /reports/",
    )
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--max-body-mb", type=float, default=32.0, help="larger request bodies get 413")
    p.add_argument("--workers-threads", type=int, default=None, help="torch intra-op threads")
    args = p.parse_args(argv)
    import torch
    import uvicorn

    from app.service import create_app

    if args.workers_threads:
        torch.set_num_threads(args.workers_threads)
    app = create_app(args.checkpoint, args.reports, int(args.max_body_mb * 1024 * 1024))
    uvicorn.run(app, host=args.host, port=args.port, log_level="info")
    return 0


if __name__ == "__main__":
    sys.exit(main())
