"""The analysis at the paper's scale: 467,728 test samples on 1,494 routes for
11 configurations x 3 seeds (33 record files), timed and with peak memory.

Synthetic records (the evaluate schema, realistic values) are written first; the
analysis then runs in a fresh process so its time and peak RSS are its own.

    python benchmarks/analysis_scale.py [--samples 467728] [--routes 1494] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from datamodules.constants import T
from lit_modules.presets import LADDER
from lit_modules.records import record_schema, records_name


def write_records(out: Path, samples: int, routes: int, seeds=(0, 1, 2)) -> None:
    rng = np.random.default_rng(0)
    route = np.sort(rng.integers(0, routes, samples))
    frame = np.arange(samples) % 1000
    sample_id = pa.array([f"routes_{r:05d}/{f:04d}" for r, f in zip(route, frame, strict=True)])
    route_id = pa.array([f"routes_{r:05d}" for r in route])
    n_actors = rng.poisson(5, samples).astype(np.int32)
    vru = rng.random(samples) < 0.4
    high = rng.random(samples) < 0.3
    difficulty = rng.gamma(2.0, 0.9, samples)
    flat = pa.array(np.zeros(samples * 2 * T, dtype=np.float32))
    lists = pa.FixedSizeListArray.from_arrays(flat, 2 * T)
    schema = record_schema()
    for i, cid in enumerate(LADDER):
        for seed in seeds:
            fde = (
                (difficulty * (1.0 - 0.03 * i) + rng.normal(0, 0.1, samples))
                .clip(0.01)
                .astype(np.float32)
            )
            cols = {
                "sample_id": sample_id,
                "route_id": route_id,
                "town": pa.array(["town01"] * samples),
                "weather": pa.array(np.zeros(samples, np.int32)),
                "frame": pa.array(frame.astype(np.int32)),
                "config": pa.array([cid] * samples),
                "seed": pa.array(np.full(samples, seed, np.int32)),
                "split": pa.array(["test"] * samples),
                "ade": pa.array(fde * 0.45),
                "fde": pa.array(fde),
                **{f"l2_h{h + 1}": pa.array(fde * (h + 1) / T) for h in range(T)},
                "n_valid_actors": pa.array(n_actors),
                "vru_present": pa.array(vru),
                "high_relevance_present": pa.array(high),
                "n_relevant": pa.array(np.minimum(n_actors, 3)),
                "n_sidecar_selected": pa.array(np.minimum(n_actors, 5)),
                "n_sidecar_selected_relevant": pa.array(np.minimum(n_actors, 2)),
                "pred": lists,
                "target": lists,
            }
            student = LADDER[cid].interface == "student"
            for name in (
                "sel_relevant",
                "sel_hits@3",
                "sel_top@3",
                "sel_hits@5",
                "sel_top@5",
                "dyn_ade_n",
                "dyn_fde_n",
            ):
                cols[name] = (
                    pa.array(np.minimum(n_actors, 3)) if student else pa.nulls(samples, pa.int32())
                )
            for name in ("dyn_ade_sum", "dyn_fde_sum"):
                cols[name] = pa.array(fde) if student else pa.nulls(samples, pa.float32())
            for f in schema:  # columns this benchmark does not model stay null
                cols.setdefault(f.name, pa.nulls(samples, f.type))
            pq.write_table(pa.table(cols, schema=schema), out / records_name(cid, seed, "test"))


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--samples", type=int, default=467_728)
    p.add_argument("--routes", type=int, default=1_494)
    p.add_argument("--keep", type=Path)
    p.add_argument("--run-analysis", type=Path, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.run_analysis:
        from reports.analysis import analyze, write_results

        t0 = time.perf_counter()
        res = analyze(args.run_analysis)
        write_results(res, args.run_analysis / "results.json")
        dt = time.perf_counter() - t0
        print(
            json.dumps(
                {
                    "seconds": dt,
                    "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
                }
            )
        )
        return
    out = args.keep or Path(tempfile.mkdtemp(prefix="analysis-bench-"))
    out.mkdir(parents=True, exist_ok=True)
    try:
        t0 = time.perf_counter()
        write_records(out, args.samples, args.routes)
        print(
            f"wrote 33 record files ({args.samples} samples, {args.routes} routes each) in {time.perf_counter() - t0:.1f} s"
        )
        proc = subprocess.run(
            [sys.executable, __file__, "--run-analysis", str(out)],
            capture_output=True,
            text=True,
            check=True,
        )
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        print(
            f"analysis: {r['seconds']:.1f} s, peak RSS {r['peak_rss_gib']:.2f} GiB (target <= 60 s)"
        )
    finally:
        if args.keep is None:
            shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    main()
