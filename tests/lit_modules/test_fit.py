"""Training through LightningCLI: the protocol's checkpoints, resume, provenance, teacher
export, checkpoint round trips and build-time errors, on a small hand-made dataset."""

from __future__ import annotations

import json
import platform
import random
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import lightning as L
import pyarrow.parquet as pq
import pytest
import torch
import yaml
from lightning.pytorch.callbacks import EarlyStopping
from lightning.pytorch.demos.boring_classes import BoringModel

from datamodules.config import DataConfig, LoaderConfig, SplitConfig
from datamodules.datamodule import LMDriveDataModule
from datamodules.errors import EXIT_TERMINATED
from lit_modules import export_teacher, fit
from lit_modules.callbacks import PlateauDecay, TrainClock
from lit_modules.checkpoint import load_module, read_checkpoint
from lit_modules.config import EncoderConfig, LossWeights, ModelConfig, PlannerConfig
from lit_modules.convergence import Convergence, ConvergenceStopping, run_convergence
from lit_modules.module import LadderModule
from lit_modules.presets import config_path
from lit_modules.provenance import cpu_model
from tests.conftest import FIT_SMALL as SMALL
from tests.support.lmdrive_fixture import labelled_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return labelled_dataset(tmp_path_factory.mktemp("fitdata"))


def _fit(config_id: str, root, run_dir, steps: int, *extra: str) -> int:
    return fit.main(
        [
            "--config",
            str(config_path(config_id, "cpu")),
            "--data.config.root",
            str(root),
            "--trainer.default_root_dir",
            str(run_dir),
            "--trainer.max_steps",
            str(steps),
            "--trainer.val_check_interval",
            "3",
            "--run.checkpoint_every_n_steps",
            "3",
            "--run.subset_val_every_n_steps",
            "2",
            *SMALL,
            *extra,
        ]
    )


def test_fit_checkpoints_provenance_and_resume(dataset, tmp_path, capsys, monkeypatch):
    run = tmp_path / "run"
    monkeypatch.setenv("RU_SIDECAR_PROGRESS_S", "0")  # a progress line at every step
    assert _fit("ru_sidecar", dataset, run, 6) == 0
    out = capsys.readouterr().out
    assert "best checkpoint" in out and "validation: ADE" in out
    # Output captured (no terminal), progress bar off: the fit still says how far it is.
    progress = [line for line in out.splitlines() if line.startswith("fit: ")]
    assert [line.split()[1] for line in progress] == [f"{s}/6" for s in range(1, 7)]
    assert progress[-1].startswith("fit: 6/6 steps (100 %)") and "ETA 0:00:00" in progress[-1]
    assert all("loss=" in line and "samples/s=" in line for line in progress)
    ck = run / "checkpoints"
    assert (
        (ck / "best.ckpt").exists()
        and (ck / "last.ckpt").exists()
        and (ck / "step-step=3.ckpt").exists()
    )
    entry = read_checkpoint(ck / "best.ckpt")["ru_sidecar"]
    assert entry["model_config"]["config_id"] == "ru_sidecar"
    run_cfg = yaml.safe_load(entry["run_config"])
    assert (
        run_cfg["data"]["config"]["root"] == str(dataset)
        and run_cfg["model"]["config"]["losses"]["dyn"] == 1.0
    )
    prov = entry["provenance"]
    assert prov["git_revision"] and "torch" in prov["versions"]
    assert torch.backends.cpu.get_cpu_capability() in prov["device"]  # the kernels' ISA
    assert prov["precision"] == "32-true" and prov["data"]["splits"]["train"]["routes"] == 9
    assert prov["data"]["generator_hash"]
    metrics = (run / "metrics.csv").read_text()
    assert "val/fde" in metrics and "val_subset/fde" in metrics and "train/dyn" in metrics
    # The actor interface's health is logged at every validation.
    for name in ("recall@5_own", "slot_diversity", "objectness_auroc", "dyn_cv_fde"):
        assert f"val_actor/{name}" in metrics
    assert prov["data"]["frame_cache"]["key"] == "64x48_v0123"
    clock = _train_seconds(run)
    assert [s for s, _ in clock] == [2, 5] and 0 < clock[0][1] < clock[1][1]
    # Resume from last.ckpt and carry on to step 9, keeping the newest two periodic ones.
    assert _fit("ru_sidecar", dataset, run, 9, "--run.keep_step_checkpoints", "2") == 0
    assert "resuming from" in capsys.readouterr().out
    assert sorted(p.name for p in ck.glob("step-*.ckpt")) == [
        "step-step=6.ckpt",
        "step-step=9.ckpt",
    ]
    assert read_checkpoint(ck / "last.ckpt")["global_step"] == 9
    # The training clock goes on from where the resumed run left it.
    resumed = _train_seconds(run)
    assert [s for s, _ in resumed] == [2, 5, 8] and resumed[1][1] < resumed[2][1]
    conv = run_convergence(ck / "best.ckpt")
    best_step = read_checkpoint(ck / "best.ckpt")["global_step"]
    assert conv.last_step == 9 and conv.best_step == best_step
    assert conv.converged == (best_step <= 0.8 * 9)


def test_the_cpu_is_named_by_its_model_or_else_its_architecture(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 9B14\n")
    assert cpu_model(info) == "AMD EPYC 9B14"
    info.write_text("processor\t: 0\nmodel name\t:\n")
    assert cpu_model(info) == (platform.processor() or platform.machine())
    assert cpu_model(tmp_path / "absent") == (platform.processor() or platform.machine())


def test_a_cut_short_last_checkpoint_resumes_from_the_newest_readable_one(
    dataset, tmp_path, capsys
):
    """A kill or a full disk while ``last.ckpt`` (and the newest periodic checkpoint) were
    written: the rerun warns, names both, resumes from step 3 and trains on to the end,
    with each validation logged once."""
    run = tmp_path / "run"
    assert _fit("plain_wp", dataset, run, 6) == 0
    ck = run / "checkpoints"
    for name in ("last.ckpt", "step-step=6.ckpt"):
        data = (ck / name).read_bytes()
        (ck / name).write_bytes(data[: len(data) // 2])
    capsys.readouterr()
    assert _fit("plain_wp", dataset, run, 9) == 0
    captured = capsys.readouterr()
    assert "cannot read last.ckpt (" in captured.err and "step-step=6.ckpt (" in captured.err
    assert "resuming from step-step=3.ckpt (step 3) instead" in captured.err
    assert f"resuming from {ck / 'step-step=3.ckpt'}" in captured.out
    assert read_checkpoint(ck / "last.ckpt")["global_step"] == 9
    assert read_checkpoint(ck / "step-step=6.ckpt")["global_step"] == 6  # rewritten whole
    assert not list(ck.glob("*-v1.ckpt"))
    assert [s for s, _ in _train_seconds(run)] == [2, 5, 8]
    for name in ("last.ckpt", "step-step=3.ckpt"):  # nothing readable: a fresh start
        (ck / name).write_bytes(b"not a checkpoint")
    for path in ck.glob("step-step=*.ckpt"):
        path.write_bytes(b"")
    assert _fit("plain_wp", dataset, run, 3) == 0
    captured = capsys.readouterr()
    assert "can be read" in captured.err and "training from the start" in captured.err
    assert "resuming from" not in captured.out
    assert read_checkpoint(ck / "last.ckpt")["global_step"] == 3


def _metrics_without_clock(run) -> list[dict]:
    """Every metrics.csv row but the training clock (wall-clock seconds differ per run)."""
    import csv

    with (run / "metrics.csv").open() as f:
        return [{k: v for k, v in r.items() if k != TrainClock.KEY} for r in csv.DictReader(f)]


def _train_seconds(run) -> list[tuple[int, float]]:
    """(step, time/train_s) of every row of metrics.csv that has it (validations log at
    the step before the optimizer step that triggered them, as ``val/fde`` does)."""
    import csv

    with (run / "metrics.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r.get(TrainClock.KEY)]
    return [(int(r["step"]), float(r[TrainClock.KEY])) for r in rows]


def test_checkpoint_round_trip_reproduces_predictions(dataset, tmp_path):
    dm = LMDriveDataModule(
        DataConfig(
            root=str(dataset),
            splits=SplitConfig(ratio=(0.6, 0.2, 0.2)),
            image_size=(64, 48),
            history=2,
            loader=LoaderConfig(batch_size=4, num_workers=0),
        )
    )
    module = LadderModule(
        ModelConfig(
            config_id="wp_student",
            interface="student",
            losses=LossWeights(wp=1.0, fwd=0.5),
            planner=PlannerConfig(hidden=32, layers=1, heads=2),
            encoder=EncoderConfig(image_size=(64, 48), history=2),
        )
    )
    trainer = L.Trainer(
        max_steps=3,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        limit_val_batches=0,
    )
    trainer.fit(module, datamodule=dm)
    path = tmp_path / "m.ckpt"
    trainer.save_checkpoint(path)
    loaded, entry = load_module(path)
    module.eval()
    batch = next(iter(dm.val_dataloader()))
    with torch.no_grad():
        a, b = module(batch), loaded(batch)
    assert torch.equal(a["waypoints"], b["waypoints"]) and torch.equal(a["selected"], b["selected"])
    assert entry["model_config"] == module.cfg.to_dict()


def test_checkpoint_from_another_config_is_refused(dataset, tmp_path, capsys):
    run = tmp_path / "run"
    assert _fit("plain_wp", dataset, run, 3) == 0
    capsys.readouterr()
    assert _fit("wp_student", dataset, run, 6) == 2
    err = capsys.readouterr().err
    assert "'plain_wp'" in err and "differs" in err and "new run directory" in err


def test_build_time_errors(dataset, tmp_path, capsys):
    with pytest.raises(SystemExit):
        _fit("plain_wp", dataset, tmp_path / "a", 2, "--model.bogus_key", "1")
    capsys.readouterr()
    assert _fit("plain_wp", dataset, tmp_path / "b", 2, "--model.config.losses.obj", "1.0") == 2
    assert "plain interface has no λ_obj" in capsys.readouterr().err
    assert (
        _fit(
            "wp_student_teacher",
            dataset,
            tmp_path / "c",
            2,
            "--data.config.teacher.file",
            str(tmp_path / "none.parquet"),
        )
        == 2
    )
    assert "teacher export not found" in capsys.readouterr().err
    assert _fit("wp_student", dataset, tmp_path / "d", 2, "--model.config.losses.wpd", "0.05") == 2
    assert "provides no teacher targets" in capsys.readouterr().err
    assert _fit("const_vel", dataset, tmp_path / "e", 2) == 2
    capsys.readouterr()
    assert _fit("plain_wp", dataset, tmp_path / "f", 2, "--run.keep_step_checkpoints", "0") == 2
    assert "run.keep_step_checkpoints is 0: keep at least one" in capsys.readouterr().err
    assert _fit("plain_wp", dataset, tmp_path / "g", 2, "--run.lr_decay_factor", "1.0") == 2
    assert "run.lr_decay_factor is 1.0: a cut multiplies" in capsys.readouterr().err
    cosine = ("--run.lr_decays", "2", "--model.lr_schedule", "cosine")
    assert _fit("plain_wp", dataset, tmp_path / "h", 2, *cosine) == 2
    assert "set it to constant, or run.lr_decays to 0" in capsys.readouterr().err


def test_teacher_export_feeds_teacher_aligned_training(dataset, tmp_path, capsys):
    teacher_run = tmp_path / "teacher"
    assert _fit("sim_state", dataset, teacher_run, 3) == 0
    out = tmp_path / "teacher.parquet"
    assert (
        export_teacher.main(
            ["--ckpt", str(teacher_run / "checkpoints" / "last.ckpt"), "--out", str(out)]
        )
        == 0
    )
    table = pq.read_table(out).to_pydict()
    assert set(table["split"]) == {"train", "val", "test"}
    assert (
        len(set(table["sample_id"])) == len(table["sample_id"]) and len(table["waypoints"][0]) == 12
    )
    capsys.readouterr()
    assert (
        _fit(
            "wp_student_teacher",
            dataset,
            tmp_path / "student",
            3,
            "--data.config.teacher.file",
            str(out),
        )
        == 0
    )
    assert (
        _fit(
            "shuffled_teacher",
            dataset,
            tmp_path / "shuffled",
            3,
            "--data.config.teacher.file",
            str(out),
        )
        == 0
    )
    plain = tmp_path / "plain"
    assert _fit("plain_wp", dataset, plain, 3) == 0
    assert (
        export_teacher.main(
            [
                "--ckpt",
                str(plain / "checkpoints" / "last.ckpt"),
                "--out",
                str(tmp_path / "x.parquet"),
            ]
        )
        == 2
    )
    shutil.rmtree(plain)


REPO = Path(__file__).resolve().parents[2]


def _fit_process(config_id, root, run, ckpt_every, subset_every, *extra, killer=None):
    """``python -m lit_modules.fit`` in its own process: 15 steps, validation every 5, a
    periodic checkpoint every ``ckpt_every``; ``killer`` a callback of ``tests.support.kill_probe``
    with its init args."""
    cmd = [sys.executable, "-m", "lit_modules.fit", "--config", str(config_path(config_id, "cpu"))]
    cmd += ["--data.config.root", str(root), "--trainer.default_root_dir", str(run), *SMALL]
    cmd += ["--trainer.max_steps", "15", "--trainer.val_check_interval", "5"]
    cmd += ["--run.checkpoint_every_n_steps", str(ckpt_every)]
    cmd += ["--run.subset_val_every_n_steps", str(subset_every)]
    cmd += ["--data.config.sample_interval", "2"]
    if killer is not None:
        name, args = killer
        callback = {"class_path": f"tests.support.kill_probe.{name}", "init_args": args}
        cmd += ["--trainer.callbacks+", json.dumps(callback)]
    return subprocess.run([*cmd, *extra], cwd=REPO, capture_output=True, text=True, timeout=600)


def _same_weights(a: Path, b: Path, step: int, note=None) -> None:
    ca, cb = (torch.load(p, weights_only=True) for p in (a, b))
    assert ca["global_step"] == cb["global_step"] == step
    for k, v in ca["state_dict"].items():
        assert torch.equal(v, cb["state_dict"][k]), (k, note)


def test_a_fit_killed_mid_epoch_resumes_exactly(dataset, tmp_path):
    """Two fits with one seed log the same metrics; SIGKILL at a random step inside an
    epoch, resume from last.ckpt: the final weights equal those of a fit that never stopped
    (same batches, order and random streams)."""
    whole = _fit_process("ru_sidecar", dataset, tmp_path / "whole", 3, 4)
    assert whole.returncode == 0, whole.stderr[-2000:]
    # Same seed, same data: a second fit logs the same training and validation metrics.
    again = _fit_process("ru_sidecar", dataset, tmp_path / "again", 3, 4)
    assert again.returncode == 0, again.stderr[-2000:]
    logged = [_metrics_without_clock(tmp_path / r) for r in ("whole", "again")]
    assert logged[0] == logged[1] and "train/loss" in logged[0][0] and "val/fde" in logged[0][0]
    seed = random.randrange(2**32)
    print(f"kill step drawn with seed {seed}")
    kill_at = random.Random(seed).randint(4, 11)
    killed = _fit_process(
        "ru_sidecar", dataset, tmp_path / "killed", 3, 4, killer=("KillAtStep", {"step": kill_at})
    )
    assert killed.returncode == -signal.SIGKILL
    resumed = _fit_process("ru_sidecar", dataset, tmp_path / "killed", 3, 4)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "resuming from" in resumed.stdout
    assert "not resumable" not in resumed.stderr  # the loader's position was restored
    last = "checkpoints/last.ckpt"
    _same_weights(tmp_path / "whole" / last, tmp_path / "killed" / last, 15, (seed, kill_at))


@pytest.mark.parametrize("term_at, saved", [(7, 7), (10, 9)])
def test_sigterm_saves_the_step_it_stops_at_and_the_rerun_resumes_exactly(
    dataset, tmp_path, term_at, saved
):
    """SIGTERM after step 7 (between periodic checkpoints, every 3 steps): the fit exits
    143 with a message and its last.ckpt holds step 7 itself. After step 10, a validation
    step, the signal stops that validation half-way: last.ckpt stays the periodic step 9.
    Either way the rerun resumes there and ends with the weights and validation history of
    a fit that never stopped."""
    whole = _fit_process("plain_wp", dataset, tmp_path / "whole", 3, 0)
    assert whole.returncode == 0, whole.stderr[-2000:]
    run = tmp_path / "stopped"
    term = ("TermAtStep", {"step": term_at})
    stopped = _fit_process("plain_wp", dataset, run, 3, 0, killer=term)
    assert stopped.returncode == EXIT_TERMINATED, stopped.stderr[-2000:]
    said = "checkpoint saved at step 7" if term_at == saved else "stopped during a validation"
    assert f"stopped by SIGTERM; {said}" in stopped.stdout
    assert "Traceback" not in stopped.stderr
    assert fit._readable_step(run / "checkpoints" / "last.ckpt") == saved
    resumed = _fit_process("plain_wp", dataset, run, 3, 0)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert f"resuming from {run / 'checkpoints' / 'last.ckpt'}" in resumed.stdout
    last = "checkpoints/last.ckpt"
    _same_weights(tmp_path / "whole" / last, run / last, 15, term_at)
    assert _validations(run) == _validations(tmp_path / "whole")


def _validations(run) -> list[tuple[str, str]]:
    rows = (run / "metrics.csv").read_text().splitlines()
    head = rows[0].split(",")
    col, step = head.index("val/fde"), head.index("step")
    return [(r.split(",")[step], r.split(",")[col]) for r in rows[1:] if r.split(",")[col]]


def test_a_fit_killed_after_a_validation_keeps_its_best_checkpoint(dataset, tmp_path):
    """Checkpoint and validation every 5 steps, SIGKILL between two of them: the resumed fit
    has the same validation history and the same best.ckpt as a fit that never stopped
    (the checkpoint a run resumes from already holds that step's validation)."""
    whole = _fit_process("plain_wp", dataset, tmp_path / "whole", 5, 0)
    assert whole.returncode == 0, whole.stderr[-2000:]
    killer = ("KillAtStep", {"step": 7})
    assert _fit_process("plain_wp", dataset, tmp_path / "killed", 5, 0, killer=killer).returncode
    resumed = _fit_process("plain_wp", dataset, tmp_path / "killed", 5, 0)
    assert resumed.returncode == 0 and "resuming from" in resumed.stdout, resumed.stderr[-2000:]
    a, b = (tmp_path / r / "checkpoints" for r in ("whole", "killed"))
    assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())
    assert len(_validations(tmp_path / "whole")) == 3
    assert _validations(tmp_path / "killed") == _validations(tmp_path / "whole")
    best_a = torch.load(a / "best.ckpt", weights_only=True)
    _same_weights(a / "best.ckpt", b / "best.ckpt", best_a["global_step"])
    # The fit reports the same best score ("best checkpoint (val FDE … m): PATH").
    assert (
        whole.stdout.splitlines()[-1].split(": ")[0]
        == (resumed.stdout.splitlines()[-1].split(": ")[0])
    )


def test_convergence_rule():
    # Best in the last 20 % of the steps: still improving when the budget stopped it.
    assert not Convergence(best_step=9000, last_step=10000).converged
    assert Convergence(best_step=8000, last_step=10000).converged
    assert Convergence(best_step=6000, last_step=11000).to_dict() == {
        "best_step": 6000,
        "last_step": 11000,
        "converged": True,
    }


class _ScriptedFDE(BoringModel):
    """Logs ``val/fde`` from a script, one value per validation, and ignores its data."""

    def __init__(self, fde: list[float]):
        super().__init__()
        self.fde = fde
        self.validations = 0

    def on_validation_epoch_end(self) -> None:
        if not self.trainer.sanity_checking:
            self.validations += 1
        self.log("val/fde", self.fde[min(self.validations, len(self.fde)) - 1])


def _stop_step(stopping, fde: list[float], tmp_path) -> int:
    trainer = L.Trainer(
        max_steps=400,
        max_epochs=-1,
        val_check_interval=10,
        check_val_every_n_epoch=None,
        limit_val_batches=1,
        num_sanity_val_steps=0,
        callbacks=[stopping],
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=tmp_path,
    )
    trainer.fit(_ScriptedFDE(fde))
    return trainer.global_step


def test_convergence_stopping_waits_for_a_late_best_and_not_for_an_early_one(tmp_path):
    # Validations every 10 steps, patience 2. The best at step 90: plain early stopping
    # ends at 110, where the best is 0.82 of the steps; the rule waits to 120 (90 <= 96).
    late = [10.0 - k for k in range(9)] + [2.0] * 40
    plain = EarlyStopping(monitor="val/fde", mode="min", patience=2)
    waiting = ConvergenceStopping(monitor="val/fde", mode="min", patience=2)
    assert _stop_step(plain, late, tmp_path) == 110
    assert _stop_step(waiting, late, tmp_path) == 120
    assert waiting.best_step == 90 and Convergence(90, 120).converged
    assert waiting.state_dict()["best_step"] == 90
    # The best at step 30: both stop after two validations without it, at 50.
    early = [3.0, 2.0, 1.0] + [2.0] * 40
    assert _stop_step(EarlyStopping(monitor="val/fde", patience=2), early, tmp_path) == 50
    assert _stop_step(ConvergenceStopping(monitor="val/fde", patience=2), early, tmp_path) == 50


def test_convergence_stopping_resumes_where_it_stopped_waiting():
    state = ConvergenceStopping(monitor="val/fde", patience=2)
    state.best_step, state.wait_count, state.best_score = 90, 2, torch.tensor(1.0)
    resumed = ConvergenceStopping(monitor="val/fde", patience=2)
    resumed.load_state_dict(state.state_dict())
    assert (resumed.best_step, resumed.wait_count) == (90, 2)
    legacy = {k: v for k, v in state.state_dict().items() if k != "best_step"}
    resumed.load_state_dict(legacy)  # plain early stopping's checkpoint: stops as it would
    assert resumed.best_step == 0


class _FDEByStep(BoringModel):
    """Logs ``val/fde`` from a script indexed by the validation's step (every 10 steps),
    so a resumed fit reads the same script, and records the rate each step trains at."""

    lr = 0.1  # BoringModel's SGD rate, which PlateauDecay reads as the base

    def __init__(self, fde: list[float]):
        super().__init__()
        self.fde = fde
        self.lrs: dict[int, float] = {}

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=self.lr)  # BoringModel's, without a StepLR

    def on_train_batch_start(self, batch, batch_idx) -> None:
        self.lrs[self.trainer.global_step] = self.trainer.optimizers[0].param_groups[0]["lr"]

    def on_validation_epoch_end(self) -> None:
        self.log("val/fde", self.fde[self.trainer.global_step // 10 - 1])


def _plateau_fit(model, steps: int, tmp_path, ckpt_path=None) -> L.Trainer:
    trainer = L.Trainer(
        max_steps=steps,
        max_epochs=-1,
        val_check_interval=10,
        check_val_every_n_epoch=None,
        limit_val_batches=1,
        num_sanity_val_steps=0,
        callbacks=[PlateauDecay("val/fde", patience=1, factor=0.5, decays=2)],
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=tmp_path,
    )
    trainer.fit(model, ckpt_path=ckpt_path)
    return trainer


def test_plateau_decay_cuts_after_a_stall_down_to_its_floor_and_resumes_alike(tmp_path):
    # Best at the validation of step 30; those of 40 and 50 bring none (patience 1): the
    # rate halves after step 50; two more without a better FDE halve it after step 70;
    # after that it stays at the floor, 0.1 * 0.5**2. A better FDE at step 90 resets the
    # count, which the floor makes moot.
    fde = [5.0, 4.0, 3.0, 3.5, 3.2, 3.1, 3.3, 3.4, 2.0, 2.5, 2.6, 2.7]
    whole = _FDEByStep(fde)
    _plateau_fit(whole, 120, tmp_path)
    expected = {**dict.fromkeys(range(50), 0.1), **dict.fromkeys(range(50, 70), 0.05)}
    expected |= dict.fromkeys(range(70, 120), 0.025)
    assert whole.lrs == pytest.approx(expected)
    # Stopped after step 60's validation (one cut, one validation into the next stall)
    # and resumed: the rest trains at the same rates.
    first = _FDEByStep(fde)
    _plateau_fit(first, 60, tmp_path).save_checkpoint(tmp_path / "at60.ckpt")
    resumed = _FDEByStep(fde)
    _plateau_fit(resumed, 120, tmp_path, ckpt_path=tmp_path / "at60.ckpt")
    assert resumed.lrs == pytest.approx({s: expected[s] for s in range(60, 120)})
