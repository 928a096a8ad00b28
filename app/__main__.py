"""``python -m app --checkpoint A.ckpt [--checkpoint B.ckpt | --checkpoint LADDER_DIR] [--reports DIR]
[--host 127.0.0.1] [--port 8000] [--max-batch 8] [--max-wait-ms 5] [--torch-threads 1]
[--max-body-mb 32] [--max-pixels 8294400]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.inputs import DEFAULT_MAX_PIXELS
from app.memory import cap_malloc_arenas
from datamodules.errors import command


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m app", description=__doc__)
    p.add_argument(
        "--checkpoint",
        type=Path,
        action="append",
        required=True,
        help="a deployable model's checkpoint, or a ladder folder (its runs' best.ckpt); repeatable",
    )
    p.add_argument(
        "--reports",
        type=Path,
        help="a folder built by python -m reports build, served under /reports/",
    )
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--max-body-mb", type=float, default=32.0, help="larger request bodies get 413")
    p.add_argument(
        "--max-pixels",
        type=int,
        default=DEFAULT_MAX_PIXELS,
        help="per image, read from its header before decoding; larger images get 422 "
        f"(default {DEFAULT_MAX_PIXELS:,}: 3840x2160)",
    )
    p.add_argument(
        "--torch-threads", type=int, default=1, help="intra-op threads of each model's worker"
    )
    p.add_argument("--max-batch", type=int, default=8, help="requests per batched forward")
    p.add_argument(
        "--max-wait-ms",
        type=float,
        default=5.0,
        help="how long a forward waits for requests still being decoded",
    )
    p.add_argument(
        "--max-queue",
        type=int,
        default=64,
        help="requests admitted per model (being decoded or queued); more get 503",
    )
    p.add_argument(
        "--request-timeout-s",
        type=float,
        default=30.0,
        help="a request not answered within this many seconds gets 503",
    )
    p.add_argument(
        "--cors-origin",
        action="append",
        default=[],
        metavar="URL",
        help="a browser origin allowed to call the API cross-site (repeatable; default none: "
        "cross-origin requests get 403)",
    )
    args = p.parse_args(argv)
    cap_malloc_arenas()
    import uvicorn

    from app.inference import Batching
    from app.service import create_app

    app = create_app(
        args.checkpoint,
        args.reports,
        int(args.max_body_mb * 1024 * 1024),
        Batching(
            args.max_batch,
            args.max_wait_ms,
            args.torch_threads,
            args.max_queue,
            args.request_timeout_s,
        ),
        args.max_pixels,
        tuple(args.cors_origin),
    )
    uvicorn.run(app, host=args.host, port=args.port, log_level="info")
    return 0


if __name__ == "__main__":
    sys.exit(main())
