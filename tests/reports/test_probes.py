"""The probe table: each probe's mean and spread over a row's probed seeds, by hand."""

from __future__ import annotations

import json

import pytest

from reports.markdown import probe_markdown
from reports.probes import PROBE_NAMES, load_probes, probe_table


def _entry(config, seed, actors, lead) -> dict:
    return {
        "config": config,
        "seed": seed,
        "probes": {
            "actors_20m": {"metric": "r2", "value": actors, "ridge": 10.0},
            "lead_present": {"metric": "auroc", "value": lead, "ridge": 100.0},
        },
    }


def test_probes_are_averaged_per_row_in_the_ladders_order(tmp_path):
    entries = [
        _entry("ru_sidecar", 1, 0.5, 0.70),
        _entry("ru_sidecar", 0, 0.3, 0.80),
        _entry("wp_student", 0, 0.1, 0.60),
    ]
    wp, ru = probe_table(entries)  # the ladder lists the control first
    assert (wp["config"], ru["config"]) == ("wp_student", "ru_sidecar")
    assert ru["seeds"] == [0, 1] and ru["checkpoints"] == 2
    assert ru["probes"]["actors_20m"] == pytest.approx(
        {"metric": "r2", "mean": 0.4, "std": 2**0.5 * 0.1}
    )
    assert ru["probes"]["lead_present"]["mean"] == pytest.approx(0.75)
    assert wp["probes"]["actors_20m"]["std"] is None  # one seed: no spread
    table = probe_markdown({"probes": [wp, ru]})
    assert (
        "| RU-sidecar, no teacher (`ru_sidecar`) | 2 | 0.400 ± 0.141 | – | – | 0.750 ± 0.071 | – |"
        in table
    )
    assert table.splitlines()[0].count("|") == len(PROBE_NAMES) + 3
    assert load_probes(tmp_path) == []  # no probe.json: no table
    (tmp_path / "probe.json").write_text(json.dumps(entries))
    assert load_probes(tmp_path) == [wp, ru]
