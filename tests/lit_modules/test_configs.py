"""The committed ladder configs equal what the ladder table renders, and all of them parse."""

from __future__ import annotations

import pytest
import yaml

from lit_modules.config import LossWeights, ModelConfig, run_model_section
from lit_modules.fit import build_cli
from lit_modules.ladder import Ladder
from lit_modules.ladder import main as ladder_main
from lit_modules.presets import ALL, LADDER, PRESETS, RECIPES, config_path, recipe_path, render


@pytest.mark.parametrize("preset", sorted(PRESETS))
@pytest.mark.parametrize("config_id", sorted(ALL))
def test_committed_config_matches_the_table(config_id, preset):
    committed = yaml.safe_load(config_path(config_id, preset).read_text())
    assert committed == render(config_id, preset), "run: python -m lit_modules.presets"
    m = committed["model"]["config"]
    ModelConfig(config_id=config_id, interface=m["interface"], losses=LossWeights(**m["losses"]))


def test_ladder_rows_follow_design_table():
    rows = {cid: (row.interface, row.lambdas, row.teacher) for cid, row in LADDER.items()}
    assert len(rows) == 11
    assert rows["plain_wp"] == ("plain", {}, "none")
    assert rows["ru_sidecar"][1] == {"obj": 1.0, "attr": 0.5, "sel": 1.0, "dyn": 1.0, "fwd": 0.5}
    assert rows["ru_no_dyn"][1]["dyn"] == 0.0 and rows["ru_no_sel"][1]["sel"] == 0.0
    assert rows["shuffled_teacher"][2] == "shuffled" and rows["ru_sidecar_teacher"][2] == "valid"
    assert rows["wp_student_teacher"][1] == {"fwd": 0.5, "wpd": 0.05, "final": 0.05}
    # Each RU-sidecar row is paired with the waypoint student of its own teacher regime.
    controls = {cid: row.control for cid, row in LADDER.items() if row.control}
    assert controls == {
        "ru_sidecar": "wp_student",
        "ru_no_dyn": "wp_student",
        "ru_no_sel": "wp_student",
        "ru_sidecar_teacher": "wp_student_teacher",
    }
    assert all(LADDER[c].teacher == LADDER[LADDER[c].control].teacher for c in controls)
    paper = render("ru_sidecar", "paper")
    assert paper["model"]["config"]["planner"] == {
        "hidden": 512,
        "layers": 8,
        "heads": 8,
        "mlp_ratio": 4.0,
        "dropout": 0.1,
        "slot_layers": 3,
    }
    data = paper["data"]["config"]
    assert data["image_size"] == [224, 224] and data["loader"]["batch_size"] == 128
    assert (
        paper["model"]["config"]["encoder"]["backbone"] == "convnext_tiny"
        and paper["trainer"]["precision"] == "bf16-mixed"
    )


def test_each_row_has_the_role_its_definition_implies():
    """Students and controls are camera rows told apart by the sidecar losses, blind rows
    are deployable without the cameras, the rest are non-deployable; one row teaches."""
    from lit_modules.interfaces import SIDECAR_TERMS, get_interface
    from lit_modules.presets import TEACHER_CONFIG, Role

    for row in ALL.values():
        interface = get_interface(row.interface)
        if row.role in (Role.STUDENT, Role.CONTROL):
            assert interface.deployable and interface.looks_at_cameras, row.id
            sidecar = any(row.lambdas.get(t, 0.0) > 0 for t in SIDECAR_TERMS)
            assert sidecar == (row.role is Role.STUDENT), row.id
        elif row.role is Role.BLIND:
            assert interface.deployable and not interface.looks_at_cameras, row.id
        else:
            assert not interface.deployable, row.id
    assert [c for c, r in ALL.items() if r.role is Role.TEACHER] == [TEACHER_CONFIG]


@pytest.mark.parametrize(
    ("config_id", "preset"),
    [
        ("ru_sidecar", "cpu"),
        ("plain_wp", "cpu"),
        ("sim_state_dyn", "cpu"),
        ("oracle_selected", "cpu"),
        ("ru_sidecar", "paper"),
    ],
)
def test_cli_builds_models_from_the_configs(config_id, preset, tmp_path):
    cli = build_cli(
        [
            "--config",
            str(config_path(config_id, preset)),
            "--trainer.default_root_dir",
            str(tmp_path),
        ]
    )
    assert cli.model.cfg.config_id == config_id
    assert cli.model.cfg.encoder.image_size == tuple(
        render(config_id, preset)["data"]["config"]["image_size"]
    )
    assert cli.model.cfg.encoder.history == render(config_id, preset)["data"]["config"]["history"]


@pytest.mark.parametrize(
    ("preset", "name"), [(p, n) for p, recipes in sorted(RECIPES.items()) for n in recipes]
)
def test_committed_recipe_matches_the_table(preset, name):
    committed = yaml.safe_load(recipe_path(name, preset).read_text())
    assert committed == RECIPES[preset][name], "run: python -m lit_modules.presets"


def test_a_recipe_overrides_its_keys_and_keeps_the_rows(tmp_path):
    """Laid over a row, the converged recipe changes only what it names: the row's own loss
    weights survive the recipe's nested ``losses.scaled``."""
    ladder = Ladder(
        ["ru_sidecar"], [0], "cpu", tmp_path / "d", tmp_path / "o", [], recipe="converged"
    )
    cmd = ladder._fit_command("ru_sidecar", 0)
    assert cmd[:4] == [
        "--config",
        str(config_path("ru_sidecar", "cpu")),
        "--config",
        str(recipe_path("converged", "cpu")),
    ]
    cli = build_cli([*cmd, "--trainer.default_root_dir", str(tmp_path / "r")])
    c = cli.config
    assert (c.trainer.max_steps, c.trainer.max_epochs, c.trainer.val_check_interval) == (
        150000,
        -1,
        1000,
    )
    assert (c.run.early_stop_patience, c.run.lr_decays, c.run.lr_decay_patience) == (10, 3, 4)
    assert c.data.config.eval_sample_interval == 2
    rendered = render("ru_sidecar", "cpu")["data"]["config"]
    assert c.data.config.sample_interval == rendered["sample_interval"]
    losses = vars(c.model.config.losses)
    assert losses == {**render("ru_sidecar", "cpu")["model"]["config"]["losses"], "scaled": True}


def test_an_unknown_recipe_is_refused_with_the_known_ones(tmp_path, capsys):
    args = ["--preset", "cpu", "--recipe", "fast", "--data", str(tmp_path), "--out", str(tmp_path)]
    with pytest.raises(SystemExit):
        ladder_main(args)
    assert "has no recipe 'fast' (it has: converged)" in capsys.readouterr().err


def test_run_model_section_reads_both_run_config_layouts():
    fields = {"config_id": "plain_wp", "interface": "plain"}
    assert run_model_section({"model": {"config": fields, "lr": 2e-4}}) == fields
    # Checkpoints written before the module took one typed config.
    assert run_model_section({"model": {**fields, "lr": 2e-4}})["interface"] == "plain"
    assert run_model_section({}) == {}
