"""The DataModule's typed config: every validated field refuses a bad value by name, the
LightningCLI YAML round-trips it, command-line overrides reach the DataModule, and runs
stored with the flat ``data`` section still rebuild it."""

from __future__ import annotations

import pytest
import yaml

from datamodules.config import (
    CacheConfig,
    DataConfig,
    LabelConfig,
    LoaderConfig,
    SplitConfig,
    TeacherConfig,
    run_data_config,
)
from datamodules.errors import ConfigError, UserError
from lit_modules import fit
from lit_modules.presets import config_path, render

# A parameter-free row: its CLI builds no network.
ROW = str(config_path("const_vel", "cpu"))

BAD = [
    ("labels.workers", lambda: LabelConfig(workers=0)),
    ("splits.mode", lambda: SplitConfig(mode="city")),
    ("splits.ratio", lambda: SplitConfig(ratio=(0.5, -0.1, 0.6))),
    ("splits.ratio", lambda: SplitConfig(ratio=(0.5, 0.5))),
    ("splits.test_holdout", lambda: SplitConfig(mode="town", val_holdout=("town01",))),
    ("splits.val_holdout", lambda: SplitConfig(mode="town", test_holdout=("town01",))),
    (
        "splits.val_holdout",
        lambda: SplitConfig(mode="weather", val_holdout=("rain",), test_holdout=(1,)),
    ),
    (
        "splits.test_holdout",
        lambda: SplitConfig(mode="town", val_holdout=("town01",), test_holdout=("1",)),
    ),
    ("loader.batch_size", lambda: LoaderConfig(batch_size=0)),
    ("loader.eval_batch_size", lambda: LoaderConfig(eval_batch_size=0)),
    ("loader.num_workers", lambda: LoaderConfig(num_workers=-1)),
    ("teacher.mode", lambda: TeacherConfig(mode="own")),
    ("teacher.file", lambda: TeacherConfig(mode="valid")),
    ("cache.frozen_features", lambda: CacheConfig(frozen_features=True)),
    ("root", lambda: DataConfig(root="")),
    ("image_size", lambda: DataConfig(image_size=(0, 96))),
    ("image_size", lambda: DataConfig(image_size=(128,))),
    ("views", lambda: DataConfig(views=("front", "top"))),
    ("views", lambda: DataConfig(views=())),
    ("views", lambda: DataConfig(views=("front", "front"))),
    ("history", lambda: DataConfig(history=0)),
    ("sample_interval", lambda: DataConfig(sample_interval=0)),
    ("eval_sample_interval", lambda: DataConfig(eval_sample_interval=0)),
    ("subset_val_size", lambda: DataConfig(subset_val_size=0)),
]


@pytest.mark.parametrize(("name", "build"), BAD, ids=[f"{n}-{i}" for i, (n, _) in enumerate(BAD)])
def test_a_bad_value_is_refused_naming_the_field_and_the_fix(name, build):
    with pytest.raises(ConfigError) as info:
        build()
    assert isinstance(info.value, UserError | ValueError)
    message = str(info.value)
    assert "data.config." in message and name in message and "fix:" in message


def test_the_defaults_build_and_lists_are_held_as_tuples():
    c = DataConfig(image_size=[64, 48], views=["front", "rear"])
    assert c.image_size == (64, 48) and c.views == ("front", "rear")
    assert SplitConfig(ratio=[0.6, 0.2, 0.2]).ratio == (0.6, 0.2, 0.2)
    assert DataConfig().eval_interval == 1 and DataConfig().loader.eval_batch == 16
    c = DataConfig(sample_interval=3, loader=LoaderConfig(batch_size=4, eval_batch_size=9))
    assert c.eval_interval == 3 and c.loader.eval_batch == 9


def test_replaced_takes_dotted_paths_and_refuses_unknown_ones():
    c = DataConfig().replaced({"loader.batch_size": 4, "splits.seed": 3, "root": "x"})
    assert (c.loader.batch_size, c.splits.seed, c.root) == (4, 3, "x")
    assert c.loader.num_workers == LoaderConfig().num_workers
    with pytest.raises(ConfigError, match=r"loader\.batch"):
        DataConfig().replaced({"loader.batch": 4})
    with pytest.raises(ConfigError, match="no group 'frames'"):
        DataConfig().replaced({"frames.enabled": True})
    with pytest.raises(ConfigError, match=r"loader\.batch_size=0"):
        DataConfig().replaced({"loader.batch_size": 0})


def test_run_data_config_reads_both_run_config_layouts():
    nested = render("ru_sidecar_teacher", "cpu")
    config = run_data_config(nested)
    assert config == DataConfig.from_dict(nested["data"]["config"])
    assert config.teacher == TeacherConfig("valid", "runs/cpu/sim_state/teacher.parquet")
    # Runs stored before the DataModule took one config: flat arguments under ``data``.
    flat = {
        "root": "data/mini",
        "batch_size": 8,
        "num_workers": 0,
        "split_ratio": [0.6, 0.2, 0.2],
        "val_holdout": None,
        "build_labels": True,
        "teacher": "valid",
        "teacher_file": "t.parquet",
        "cache": True,
        "frozen_features": True,
        "image_size": [64, 48],
    }
    assert run_data_config({"data": flat}) == DataConfig(
        root="data/mini",
        labels=LabelConfig(build=True),
        splits=SplitConfig(ratio=(0.6, 0.2, 0.2)),
        image_size=(64, 48),
        loader=LoaderConfig(batch_size=8, num_workers=0),
        teacher=TeacherConfig("valid", "t.parquet"),
        cache=CacheConfig(enabled=True, frozen_features=True),
    )
    assert run_data_config({}) == DataConfig()
    with pytest.raises(ConfigError, match=r"\['loader.batch'\]"):
        run_data_config({"data": {"config": {"loader": {"batch": 8}}}})


def test_print_config_round_trips_through_the_yaml(tmp_path, capsys):
    overrides = [
        "--data.config.loader.batch_size",
        "5",
        "--data.config.splits.mode",
        "town",
        "--data.config.splits.val_holdout",
        "[town02]",
        "--data.config.splits.test_holdout",
        "[town05]",
        "--data.config.cache.dir",
        str(tmp_path / "cache"),
        "--trainer.default_root_dir",
        str(tmp_path / "run"),
    ]
    with pytest.raises(SystemExit):
        fit.build_cli(["--config", ROW, *overrides, "--print_config"])
    printed = capsys.readouterr().out
    path = tmp_path / "printed.yaml"
    path.write_text(printed)
    cli = fit.build_cli(["--config", str(path)])
    expected = run_data_config(yaml.safe_load(printed))
    assert cli.datamodule.config == expected.replaced({"images": False})
    assert expected.splits == SplitConfig(
        "town", expected.splits.ratio, 0, ("town02",), ("town05",)
    )
    assert expected.loader.batch_size == 5 and expected.cache.dir == str(tmp_path / "cache")
    with pytest.raises(SystemExit):
        fit.build_cli(["--config", str(path), "--print_config"])
    assert yaml.safe_load(capsys.readouterr().out) == yaml.safe_load(printed)


def test_command_line_overrides_reach_the_datamodule_and_the_links(tmp_path):
    cli = fit.build_cli(
        [
            "--config",
            ROW,
            "--data.config.root",
            str(tmp_path / "data"),
            "--data.config.loader.batch_size",
            "3",
            "--data.config.teacher.file",
            str(tmp_path / "t.parquet"),
            "--data.config.image_size",
            "[64, 48]",
            "--data.config.history",
            "3",
            "--data.config.views",
            "[front, rear]",
            "--trainer.default_root_dir",
            str(tmp_path / "run"),
        ]
    )
    dm = cli.datamodule
    c = dm.config
    assert c.root == str(tmp_path / "data") and dm.root == tmp_path / "data"
    assert c.loader.batch_size == 3 and c.teacher.file == str(tmp_path / "t.parquet")
    assert c.image_size == (64, 48) and c.views == ("front", "rear") and c.history == 3
    # The row's own settings stay, and the interface decides whether images are read.
    rendered = render("const_vel", "cpu")["data"]["config"]
    assert c.sample_interval == rendered["sample_interval"] and c.cache.enabled
    assert c.images is False
    enc = cli.model.cfg.encoder
    assert (enc.image_size, enc.history, enc.views) == ((64, 48), 3, 2)


def test_a_bad_value_on_the_command_line_is_one_error_naming_it(tmp_path, capsys):
    args = ["--config", ROW, "--trainer.default_root_dir", str(tmp_path)]
    assert fit.main([*args, "--data.config.loader.num_workers", "-2"]) == 2
    err = capsys.readouterr().err
    assert "error: data.config.loader.num_workers=-2 is below 0" in err and "fix:" in err
