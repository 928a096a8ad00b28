"""``python -m reports analyze --records DIR --out results.json``,
``python -m reports build --results results.json --records DIR --out DIR`` and
``python -m reports publish --ladder DIR --out results/<name>`` and
``python -m reports markdown --results results.json``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from datamodules.errors import UserError, command
from reports.analysis import analyze, write_results

ROW_SEEDS_HELP = (
    "rows run on more seeds than --seeds, each as CONFIG=S,S,... "
    "(e.g. plain_wp=0,1,2,3,4); comparisons pair the seeds both rows share"
)


def row_seeds(items: list[str] | None) -> dict[str, list[int]] | None:
    """``CONFIG=0,1,2`` items as a mapping; a malformed item names itself."""
    if not items:
        return None
    out: dict[str, list[int]] = {}
    for item in items:
        config, _, seeds = item.partition("=")
        try:
            out[config] = [int(s) for s in seeds.split(",")]
        except ValueError:
            raise UserError(
                f"--row-seeds {item!r} is not CONFIG=SEEDS", "write it as plain_wp=0,1,2,3,4"
            ) from None
        if not config:
            raise UserError(f"--row-seeds {item!r} names no config", "write it as plain_wp=0,1,2")
    return out


@command
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m reports", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("analyze", help="compute results.json from per-sample records")
    a.add_argument("--records", type=Path, required=True)
    a.add_argument("--out", type=Path, required=True)
    a.add_argument("--split", default="test")
    a.add_argument("--seeds", type=int, nargs="+", help="analyse these seeds' records only")
    a.add_argument("--row-seeds", nargs="+", metavar="CONFIG=SEEDS", help=ROW_SEEDS_HELP)
    b = sub.add_parser("build", help="render the HTML report")
    b.add_argument("--results", type=Path, required=True)
    b.add_argument("--records", type=Path, required=True)
    b.add_argument("--out", type=Path, required=True)
    b.add_argument("--gallery", type=int, default=6, help="best, worst and random samples each")
    c = sub.add_parser("publish", help="records, results.json and report of one clean ladder")
    c.add_argument("--ladder", type=Path, required=True)
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--split", default="test")
    c.add_argument("--gallery", type=int, default=2)
    c.add_argument("--seeds", type=int, nargs="+", help="results and report of these seeds only")
    c.add_argument("--row-seeds", nargs="+", metavar="CONFIG=SEEDS", help=ROW_SEEDS_HELP)
    c.add_argument(
        "--checkpoints",
        nargs="+",
        metavar="CONFIG",
        help="also publish these configs' best checkpoints, weights only (every finished seed)",
    )
    c.add_argument(
        "--checkpoint-seeds",
        type=int,
        nargs="+",
        help="publish the checkpoints of these seeds only (default: every finished seed)",
    )
    c.add_argument("--samples", type=int, default=4, help="test samples stored with them")
    v = sub.add_parser(
        "verify",
        help="check a results folder's published checkpoints: their sha256, and that they "
        "reproduce the records on the stored test samples",
    )
    v.add_argument("--results", type=Path, required=True, help="a results folder")
    m = sub.add_parser("markdown", help="results.json as Markdown tables beside the paper's")
    m.add_argument("--results", type=Path, required=True)
    args = p.parse_args(argv)
    if args.cmd == "markdown":
        import json

        from reports.markdown import results_markdown

        print(results_markdown(json.loads(args.results.read_text()), args.results.parent))
        return 0
    if args.cmd == "analyze":
        results = analyze(args.records, args.split, args.seeds, row_seeds(args.row_seeds))
        write_results(results, args.out)
        print(f"wrote {args.out} ({len(results['main'])} configurations)")
        return 0
    if args.cmd == "verify":
        from reports.checkpoints import reproduce

        for name, err in reproduce(args.results).items():
            print(f"{name}: sha256 ok, reproduces its records (max |Δ| {err:.1e} m)")
        return 0
    if args.cmd == "publish":
        from reports.publish import publish

        done = publish(
            args.ladder,
            args.out,
            args.split,
            args.gallery,
            args.seeds,
            args.checkpoints,
            args.samples,
            row_seeds(args.row_seeds),
            args.checkpoint_seeds,
        )
        print(
            f"published {done['records']} records files ({done['configs']} configurations, "
            f"revision {done['revision']}"
            + (f", closed loop {done['drive_revision']}" if done["drive_revision"] else "")
            + f") to {done['out']}"
            + (f", with {len(done['checkpoints'])} checkpoints" if done["checkpoints"] else "")
        )
        return 0
    from reports.build import build_report

    index = build_report(args.results, args.records, args.out, gallery=args.gallery)
    print(f"wrote {index}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
