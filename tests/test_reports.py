"""The HTML report: self-contained, relative links only, movable, an index of experiments."""

from __future__ import annotations

import re
import shutil

from reports.__main__ import main as reports_main
from reports.build import build_report

LINK = re.compile(r'(?:src|href)="([^"]+)"')


def test_report_is_self_contained_and_movable(ladder, tmp_path):
    _, out, rc = ladder
    assert rc == 0
    site = tmp_path / "site"
    page = build_report(out / "results.json", out / "records", site, gallery=1, name="small-ladder")
    assert page == site / "small-ladder" / "index.html"
    html = page.read_text()
    for needle in (
        "Main results",
        "Route-level paired analysis",
        "Actor-conditioned slices",
        "Horizon-wise L2",
        "Learned actor diagnostics",
        "Sidecar generator statistics",
        "Provenance",
        "RU-sidecar, no teacher",
        "Plain waypoint-only RGB",
        "Constant velocity",
    ):
        assert needle in html, needle
    moved = tmp_path / "moved"
    shutil.copytree(site, moved)
    shutil.rmtree(site)
    for doc in (moved / "index.html", moved / "small-ladder" / "index.html"):
        for link in LINK.findall(doc.read_text()):
            if link.startswith("data:"):
                continue
            assert not link.startswith(("/", "http", "file:")), link
            assert (doc.parent / link).resolve().exists(), (doc, link)
    assert len(list((moved / "small-ladder" / "gallery").glob("*.png"))) == 3
    # A second experiment joins the index.
    assert (
        reports_main(
            [
                "build",
                "--results",
                str(out / "results.json"),
                "--records",
                str(out / "records"),
                "--out",
                str(moved),
                "--gallery",
                "1",
            ]
        )
        == 0
    )
    index = (moved / "index.html").read_text()
    assert "small-ladder" in index and out.name in index


def test_analyze_cli_and_errors(ladder, tmp_path, capsys):
    _, out, _ = ladder
    assert (
        reports_main(
            ["analyze", "--records", str(out / "records"), "--out", str(tmp_path / "r.json")]
        )
        == 0
    )
    assert (tmp_path / "r.json").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert (
        reports_main(["analyze", "--records", str(empty), "--out", str(tmp_path / "x.json")]) == 2
    )
    assert "no record files" in capsys.readouterr().err
