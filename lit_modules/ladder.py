"""``python -m lit_modules.ladder --configs all --seeds 0 1 2 --preset cpu --data ROOT --out DIR``:
the control ladder over seeds, with the paper's protocol.

Order: the simulator-state teacher (seed 0) first, then its export, then every other
configuration and seed (teacher-aligned and shuffled-teacher rows last); each run's best
checkpoint (by validation FDE) evaluates the test split exactly once; then the analysis
writes ``DIR/results.json``. Runs are subprocesses of ``python -m lit_modules.fit`` under
``DIR/runs/<config>/seed<s>``: a finished run is skipped, a run killed half-way resumes
from its ``last.ckpt``. Arguments after ``--`` go to every ``fit`` call.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from lit_modules.evaluate import records_name
from lit_modules.presets import ALL, LADDER, TEACHER_CONFIG, TEACHER_FILE, config_path

REFERENCES = ("ego_status", "const_vel")
DONE = "DONE.json"


def resolve_configs(names: list[str]) -> list[str]:
    if names == ["all"]:
        return [*LADDER, *REFERENCES]
    unknown = [n for n in names if n not in ALL]
    if unknown:
        raise SystemExit(f"error: unknown configs {unknown}; choose from {', '.join(ALL)} or 'all'")
    return names


def needs_teacher(cid: str) -> bool:
    return ALL[cid][3] != "none"


class Ladder:
    def __init__(self, configs, seeds, preset, data, out, fit_args, generate=None):
        self.configs, self.seeds, self.preset = configs, seeds, preset
        self.data, self.out, self.fit_args, self.generate = (
            Path(data),
            Path(out),
            fit_args,
            generate,
        )
        self.records = self.out / "records"
        self.teacher_file = self.out / TEACHER_FILE
        self.status: dict[tuple[str, int], str] = {}

    # --- one run ---------------------------------------------------------------------------

    def run_dir(self, cid: str, seed: int) -> Path:
        return self.out / "runs" / cid / f"seed{seed}"

    def _fit(self, cid: str, seed: int) -> dict | None:
        run = self.run_dir(cid, seed)
        done = run / DONE
        if done.exists():
            return json.loads(done.read_text())
        self.status[(cid, seed)] = (
            "resuming" if (run / "checkpoints" / "last.ckpt").exists() else "training"
        )
        self.print_table()
        cmd = [
            sys.executable,
            "-m",
            "lit_modules.fit",
            *self._fit_command(cid, seed),
            "--trainer.enable_progress_bar",
            "false",
        ]
        run.mkdir(parents=True, exist_ok=True)
        with open(run / "fit.log", "a") as log:
            rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT).returncode
        best = run / "checkpoints" / "best.ckpt"
        if rc != 0 or not best.exists():
            self.status[(cid, seed)] = f"failed (see {run / 'fit.log'})"
            return None
        info = {"best": str(best), "val_fde": _best_val_fde(run)}
        done.write_text(json.dumps(info))
        return info

    def _evaluate(self, cid: str, seed: int, ckpt: str | None) -> float | None:
        target = self.records / records_name(cid, seed, "test")
        if not target.exists():
            self.status[(cid, seed)] = "evaluating"
            self.print_table()
            cmd = [
                sys.executable,
                "-m",
                "lit_modules.evaluate",
                "--split",
                "test",
                "--out",
                str(self.records),
            ]
            if ckpt:
                cmd += ["--ckpt", ckpt]
            else:
                cmd += ["--config", str(self._reference_config(cid, seed))]
            rc = subprocess.run(cmd, capture_output=True, text=True)
            if rc.returncode != 0:
                self.status[(cid, seed)] = f"evaluation failed: {rc.stderr.strip()[-300:]}"
                return None
        import pyarrow.parquet as pq

        fde = pq.read_table(target, columns=["fde"]).column("fde").to_numpy()
        return float(fde[fde == fde].mean())

    def _fit_command(self, cid: str, seed: int) -> list[str]:
        cmd = [
            "--config",
            str(config_path(cid, self.preset)),
            "--data.root",
            str(self.data),
            "--trainer.default_root_dir",
            str(self.run_dir(cid, seed)),
            "--seed_everything",
            str(seed),
            "--data.seed",
            str(seed),
        ]
        if self.generate:
            cmd += ["--data.generate_preset", self.generate]
        if needs_teacher(cid):
            cmd += ["--data.teacher_file", str(self.teacher_file)]
        return [*cmd, *self.fit_args]

    def _reference_config(self, cid: str, seed: int) -> Path:
        """The parameter-free reference's config resolved exactly as its ``fit`` call would
        be (same data, sample rule and overrides), so its records pair with the others'."""
        from lit_modules.fit import build_cli

        cli = build_cli(self._fit_command(cid, seed))
        path = self.run_dir(cid, seed) / "resolved.yaml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(cli.parser.dump(cli.config, format="yaml", skip_none=False))
        return path

    def _export(self, teacher: dict) -> bool:
        if self.teacher_file.exists():
            return True
        rc = subprocess.run(
            [
                sys.executable,
                "-m",
                "lit_modules.export_teacher",
                "--ckpt",
                teacher["best"],
                "--out",
                str(self.teacher_file),
            ],
            capture_output=True,
            text=True,
        )
        return rc.returncode == 0

    # --- the ladder ------------------------------------------------------------------------

    def run(self) -> int:
        t0 = time.time()
        for c in self.configs:
            for s in self.seeds:
                self.status[(c, s)] = "pending"
        teacher_ok = True
        if any(needs_teacher(c) for c in self.configs):
            teacher = self._fit(TEACHER_CONFIG, self.seeds[0])
            teacher_ok = teacher is not None and self._export(teacher)
            if teacher_ok:
                self.status[(TEACHER_CONFIG, self.seeds[0])] = "done (teacher, exported)"
            if not teacher_ok:
                print(
                    f"teacher training or export failed (see {self.run_dir(TEACHER_CONFIG, self.seeds[0]) / 'fit.log'})"
                )
        order = [c for c in self.configs if not needs_teacher(c)] + [
            c for c in self.configs if needs_teacher(c)
        ]
        for cid in order:
            for seed in self.seeds:
                if needs_teacher(cid) and not teacher_ok:
                    self.status[(cid, seed)] = "skipped (no teacher)"
                    continue
                ckpt = None
                if cid != "const_vel":
                    info = self._fit(cid, seed)
                    if info is None:
                        continue
                    ckpt = info["best"]
                test_fde = self._evaluate(cid, seed, ckpt)
                if test_fde is not None:
                    val = (
                        json.loads((self.run_dir(cid, seed) / DONE).read_text())["val_fde"]
                        if ckpt
                        else None
                    )
                    self.status[(cid, seed)] = (
                        f"done val {val:.3f} test {test_fde:.3f}"
                        if val is not None
                        else f"done test {test_fde:.3f}"
                    )
                self.print_table()
        failed = [k for k, v in self.status.items() if not v.startswith("done")]
        try:
            from reports.analysis import analyze, write_results

            write_results(analyze(self.records), self.out / "results.json")
            print(f"analysis written to {self.out / 'results.json'}")
        except Exception as exc:  # the analysis names what is wrong with the records
            print(f"analysis not written: {exc}")
            failed.append(("analysis", -1))
        print(f"ladder finished in {(time.time() - t0) / 60:.1f} min; {len(failed)} problems")
        return 1 if failed else 0

    def print_table(self) -> None:
        width = max(len(c) for c in self.configs) + 2
        lines = [f"{'config':<{width}}" + "".join(f"seed {s:<28}" for s in self.seeds)]
        for c in self.configs:
            lines.append(
                f"{c:<{width}}" + "".join(f"{self.status.get((c, s), ''):<33}" for s in self.seeds)
            )
        print("\n".join(lines), flush=True)


def _best_val_fde(run: Path) -> float | None:
    import csv

    path = run / "metrics.csv"
    if not path.exists():
        return None
    vals = [float(r["val/fde"]) for r in csv.DictReader(path.open()) if r.get("val/fde")]
    return min(vals) if vals else None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    fit_args = argv[argv.index("--") + 1 :] if "--" in argv else []
    argv = argv[: argv.index("--")] if "--" in argv else argv
    p = argparse.ArgumentParser(prog="python -m lit_modules.ladder", description=__doc__)
    p.add_argument("--configs", nargs="+", default=["all"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--preset", default="cpu", choices=["cpu", "paper"])
    p.add_argument("--data", required=True, help="dataset root")
    p.add_argument("--out", required=True, help="ladder directory (runs, records, results.json)")
    p.add_argument(
        "--generate", help="embedded preset to generate at --data when it holds no dataset"
    )
    args = p.parse_args(argv)
    ladder = Ladder(
        resolve_configs(args.configs),
        args.seeds,
        args.preset,
        args.data,
        args.out,
        fit_args,
        args.generate,
    )
    return ladder.run()


if __name__ == "__main__":
    sys.exit(main())
