"""The committed results reproduce: a subset of ``results/mini-cpu``'s records gives the
same rows of ``results.json`` and a report, and ``results/mini-cpu-v2``'s checkpoints give
its records' predictions again."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from lit_modules.records import records_name
from reports.analysis import analyze
from reports.build import build_report

PUBLISHED = Path(__file__).resolve().parents[2] / "results" / "mini-cpu"
SUBSET = ("plain_wp", "ego_status", "sim_state", "wp_student", "ru_sidecar")


@pytest.mark.skipif(
    not (PUBLISHED / "results.json").exists(), reason="no published mini-cpu results"
)
def test_a_subset_of_the_committed_records_rebuilds_their_rows_and_a_report(tmp_path):
    published = json.loads((PUBLISHED / "results.json").read_text())
    seeds = published["meta"]["seeds"]
    records = tmp_path / "records"
    records.mkdir()
    for config in SUBSET:
        for seed in seeds if seeds is not None else published_seeds(published, config):
            name = records_name(config, seed, "test")
            shutil.copy2(PUBLISHED / "records" / name, records / name)
    got = json.loads(json.dumps(analyze(records, "test", seeds)))

    def rows(results: dict, section: str) -> dict:
        return {(r["config"], r.get("baseline")): r for r in results[section]}

    for section in ("main", "route_paired", "route_paired_vs_control"):
        want = rows(published, section)
        for key, row in rows(got, section).items():
            # Every published figure again; fields a later analysis adds come on top.
            assert {k: row[k] for k in want[key]} == want[key], (section, key)
    assert {r["config"] for r in got["main"]} == set(SUBSET)
    assert got["headroom"]["vision_headroom"] == published["headroom"]["vision_headroom"]
    assert got["headroom"]["privileged_headroom"] == published["headroom"]["privileged_headroom"]
    results = tmp_path / "results.json"
    results.write_text(json.dumps(got))
    html = build_report(results, records, tmp_path / "site", gallery=0).read_text()
    for row in got["main"]:
        assert f"{row['fde_mean']:.3f}" in html


def published_seeds(published: dict, config: str) -> list[int]:
    return next(r["seeds"] for r in published["main"] if r["config"] == config)


CONVERGED = PUBLISHED.parent / "mini-cpu-v2"


@pytest.mark.skipif(
    not (CONVERGED / "checkpoints" / "SHA256SUMS").exists(),
    reason="no published mini-cpu-v2 checkpoints",
)
def test_the_published_checkpoints_reproduce_their_committed_records():
    from reports.checkpoints import TOLERANCE_M, reproduce

    errors = reproduce(CONVERGED)
    assert errors and max(errors.values()) <= TOLERANCE_M


README = PUBLISHED.parents[1] / "README.md"


@pytest.mark.skipif(
    not (CONVERGED / "results.json").exists(), reason="no published mini-cpu-v2 results"
)
def test_the_readme_headline_tables_are_those_of_the_committed_results():
    """Every table line of the README's headline is one ``reports markdown`` prints for
    the committed results, so the front door cannot drift from them as rows land (the
    line naming the seeds changes while a later row has fewer, so it is not compared)."""
    from reports.markdown import results_markdown

    text = README.read_text()
    headline = text[text.index("## Headline result") :].split("\n## ", 1)[0]
    shown = [line for line in headline.splitlines() if line.startswith(("|", "- `"))]
    printed = set(
        results_markdown(
            json.loads((CONVERGED / "results.json").read_text()), CONVERGED
        ).splitlines()
    )
    assert len(shown) > 10
    assert [line for line in shown if line not in printed] == []
