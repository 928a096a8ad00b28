"""Argument types and options shared by the data command lines."""

from __future__ import annotations

import argparse

from datamodules.parallel import LOCAL_RAY


def image_size(text: str) -> tuple[int, int]:
    """``WxH`` as ``(W, H)``."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH such as 128x96, got {text!r}") from None
    return w, h


def add_engine_arguments(parser, workers_default: int = 1) -> None:
    """``--workers N`` and ``--ray [ADDRESS]`` on an argparse parser."""
    parser.add_argument(
        "--workers",
        type=int,
        default=workers_default,
        help=f"local worker processes (default {workers_default})",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const=LOCAL_RAY,
        metavar="ADDRESS",
        help="run the jobs as Ray tasks: 'auto', a cluster address, or none to start a local cluster",
    )
