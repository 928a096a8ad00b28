"""The HTML report: self-contained, relative links only, movable, an index of experiments."""

from __future__ import annotations

import re
import shutil

import pytest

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
        'id="training-figure"',  # the runs' validation curves, read from the ladder's runs
        "Learned actor diagnostics",
        "Progress and inertia",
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


def _stamp(folder, revision: str) -> None:
    """Rewrite every records file's provenance to name ``revision``."""
    import json

    import pyarrow.parquet as pq

    for path in folder.glob("*.parquet"):
        table = pq.read_table(path)
        meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
        for key in ("train_provenance", "eval_provenance"):
            if key in meta:
                meta[key] = json.dumps({**json.loads(meta[key]), "git_revision": revision})
        pq.write_table(table.replace_schema_metadata(meta), path)


def test_the_closed_loop_is_one_commit_of_its_own_checked_by_its_drive_revision(tmp_path):
    """Checkpoints trained at one commit and driven at a later one publish with the
    drive's commit; drives from two commits, or a dirty one, are refused by name."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    from datamodules.errors import UserError
    from reports.publish import DRIVE_KEYS, check_one_clean_revision

    folder = tmp_path / "closed_loop"
    folder.mkdir()

    def write(name: str, train: str | None, drive: str) -> None:
        meta = {
            "train_provenance": json.dumps({"git_revision": train} if train else {}),
            "drive_provenance": json.dumps({"git_revision": drive}),
        }
        table = pa.table({"route": ["a"]}).replace_schema_metadata(meta)
        pq.write_table(table, folder / f"{name}.parquet")

    write("plain_wp_seed0", "abc123", "def456")
    write("const_vel", None, "def456")  # a reference: no training provenance
    assert check_one_clean_revision([folder], DRIVE_KEYS) == "def456"
    with pytest.raises(UserError, match="abc123"):  # every key: two commits
        check_one_clean_revision([folder])
    write("wp_student_seed0", "abc123", "0ff1ce")
    with pytest.raises(UserError, match="0ff1ce: closed_loop/wp_student_seed0"):
        check_one_clean_revision([folder], DRIVE_KEYS)
    write("wp_student_seed0", "abc123", "def456+dirty")
    with pytest.raises(UserError, match="def456\\+dirty"):
        check_one_clean_revision([folder], DRIVE_KEYS)


def test_publish_needs_one_clean_commit_and_reproduces_the_results(ladder, tmp_path, capsys):
    import json

    import pyarrow.parquet as pq

    from reports.analysis import analyze

    _, out, rc = ladder
    assert rc == 0
    lad = tmp_path / "ladder"
    shutil.copytree(out / "records", lad / "records")
    dst = tmp_path / "results" / "small"
    dst.mkdir(parents=True)
    (dst / "recipe.md").write_text("frozen on validation\n")
    (dst / "README.md").write_text("what this folder holds\n")
    (dst / "search").mkdir()
    (dst / "search" / "C1_plain_wp.csv").write_text("step,val_fde\n1000,2.5\n")
    probes = {"actors_20m": {"metric": "r2", "value": 0.25, "ridge": 10.0}}
    (dst / "probe.json").write_text(
        json.dumps([{"config": "ru_sidecar", "seed": 0, "probes": probes}])
    )
    _stamp(lad / "records", "abc123+dirty")
    args = ["publish", "--ladder", str(lad), "--out", str(dst), "--gallery", "0"]
    assert reports_main(args) == 2
    err = capsys.readouterr().err
    assert "not come from one clean commit" in err and "abc123+dirty" in err
    kept = ["README.md", "probe.json", "recipe.md", "search"]
    assert sorted(p.name for p in dst.iterdir()) == kept  # nothing written
    _stamp(lad / "records", "abc123")
    first = sorted(lad.glob("records/*.parquet"))[0]
    table = pq.read_table(first)
    meta = dict(table.schema.metadata)
    meta[b"eval_provenance"] = json.dumps({"git_revision": "def456"}).encode()
    pq.write_table(table.replace_schema_metadata(meta), first)
    assert reports_main(args) == 2 and "def456" in capsys.readouterr().err
    _stamp(lad / "records", "abc123")
    reference = lad / "records" / "const_vel_seed0_test.parquet"
    table = pq.read_table(reference)  # a parameter-free reference: no training provenance
    meta = {**table.schema.metadata, b"train_provenance": b"{}"}
    pq.write_table(table.replace_schema_metadata(meta), reference)
    assert reports_main(args) == 0
    assert "revision abc123" in capsys.readouterr().out
    assert (dst / "recipe.md").read_text() == "frozen on validation\n"
    assert (dst / "README.md").read_text() == "what this folder holds\n"
    assert (dst / "search" / "C1_plain_wp.csv").read_text() == "step,val_fde\n1000,2.5\n"
    assert not (dst / "curves").exists()  # this copy of the ladder has no runs
    (probed,) = json.loads((dst / "results.json").read_text())["probes"]  # read from the folder
    assert probed["config"] == "ru_sidecar" and probed["probes"]["actors_20m"]["mean"] == 0.25
    html = (dst / "report" / "small" / "index.html").read_text()
    assert 'id="probe-table"' in html
    assert f"Built from <code>{dst / 'results.json'}</code>" in html  # not the temporary copy
    assert json.loads((dst / "report" / "small" / "experiment.json").read_text())["source"] == str(
        dst / "results.json"
    )
    # Copied without loss: the same rows, and results.json recomputed from the copies
    # equals the analysis of the originals.
    for path in lad.glob("records/*.parquet"):
        assert pq.read_table(dst / "records" / path.name).equals(pq.read_table(path))
    published = json.loads((dst / "results.json").read_text())
    assert published["main"] == json.loads(json.dumps(analyze(lad / "records", "test")["main"]))


def test_only_the_unfinished_drives_per_drive_results_travel_with_the_ladder_state(tmp_path):
    """A suite whose records file is written is carried by that file; one cut off mid-way
    is carried by its per-drive results, so a copy resumes it instead of driving again."""
    from reports.publish import copy_ladder_state

    lad, dst = tmp_path / "ladder", tmp_path / "published"
    for rel in (
        "closed_loop/plain_wp_seed0/r1.json",
        "closed_loop/plain_wp_seed0/r2.json",
        "closed_loop_scripted/plain_wp_seed0/cut_in_00.json",
        "closed_loop_scripted/expert/cut_in_00.json",
    ):
        (lad / rel).parent.mkdir(parents=True, exist_ok=True)
        (lad / rel).write_text('{"driving_score": 100.0}')
    (lad / "closed_loop" / "plain_wp_seed0.parquet").write_bytes(b"records")
    (lad / "closed_loop_scripted" / "expert.parquet").write_bytes(b"records")
    assert copy_ladder_state(lad, dst) == 0  # no run markers
    carried = sorted(str(p.relative_to(dst)) for p in dst.rglob("*.json"))
    assert carried == ["closed_loop_scripted/plain_wp_seed0/cut_in_00.json"]
    assert (dst / carried[0]).read_text() == '{"driving_score": 100.0}'


def test_a_ladder_resumes_from_its_published_folder(ladder, tmp_path, capsys):
    """The published folder keeps the ladder's layout for resuming: a ladder started on a
    copy of it trains and evaluates nothing again (the test split stays evaluated once),
    and publishing from that copy on a machine without the first one's runs keeps every
    curve and published checkpoint."""
    import json
    import lzma

    import torch

    from lit_modules.checkpoint import read_checkpoint
    from lit_modules.ladder import DONE
    from lit_modules.presets import TEACHER_FILE
    from reports.checkpoints import run_best_checkpoint
    from tests.conftest import run_ladder

    root, out, rc = ladder
    assert rc == 0
    lad = tmp_path / "ladder"
    shutil.copytree(out, lad)
    _stamp(lad / "records", "abc123")
    dst = tmp_path / "results" / "small"
    publish = ["publish", "--gallery", "0", "--checkpoints", "plain_wp"]
    assert reports_main([*publish, "--ladder", str(lad), "--out", str(dst)]) == 0
    markers = sorted(p.relative_to(dst) for p in dst.glob(f"runs/*/seed*/{DONE}"))
    assert markers == sorted(p.relative_to(lad) for p in lad.glob(f"runs/*/seed*/{DONE}"))
    assert markers and (dst / TEACHER_FILE).exists()
    resumed = tmp_path / "resumed"
    shutil.copytree(dst, resumed)
    before = {p.name: p.read_bytes() for p in resumed.glob("records/*.parquet")}
    capsys.readouterr()
    assert run_ladder(root, resumed) == 0
    assert not list(resumed.glob("runs/*/seed*/fit.log"))  # nothing trained again
    assert not list(resumed.glob("runs/*/seed*/checkpoints"))
    assert {p.name: p.read_bytes() for p in resumed.glob("records/*.parquet")} == before
    for marker in resumed.glob(f"runs/*/seed*/{DONE}"):  # the first machine's paths
        done = json.loads(marker.read_text())
        marker.write_text(json.dumps({**done, "best": str(tmp_path / "gone" / "best.ckpt")}))
    again = tmp_path / "results" / "again"
    assert reports_main([*publish, "--ladder", str(resumed), "--out", str(again)]) == 0
    curves = {p.name: p.read_text() for p in (dst / "curves").glob("*.csv")}
    assert curves and {p.name: p.read_text() for p in (again / "curves").glob("*.csv")} == curves
    names = sorted(p.name for p in (dst / "checkpoints").glob("*.ckpt.xz"))
    assert names and sorted(p.name for p in (again / "checkpoints").glob("*.ckpt.xz")) == names
    for name in names:
        first, second = (read_checkpoint(d / "checkpoints" / name) for d in (dst, again))
        assert all(torch.equal(v, second["state_dict"][k]) for k, v in first["state_dict"].items())
    assert reports_main(["verify", "--results", str(again)]) == 0
    xz = resumed / "checkpoints" / names[0]  # decompressed for an older revision's probes
    plain = xz.with_suffix("")
    plain.write_bytes(lzma.decompress(xz.read_bytes()))
    xz.unlink()
    config, seed = names[0].removesuffix(".ckpt.xz").rsplit("_seed", 1)
    assert run_best_checkpoint(resumed, config, int(seed)) == plain


def test_seeds_every_row_has_while_later_seeds_run(ladder, tmp_path, capsys):
    """A ladder whose second seed is still running is analysed, published and tabled over
    the first seed: the same figures as a folder holding only that seed's records."""
    import json

    import pytest

    from reports.analysis import RecordsError, analyze

    _, out, rc = ladder
    assert rc == 0
    partial, only0 = tmp_path / "partial", tmp_path / "only0"
    shutil.copytree(out / "records", partial)
    (partial / "ru_sidecar_seed1_test.parquet").unlink()  # still training
    with pytest.raises(RecordsError, match="lacks seeds"):
        analyze(partial, "test")
    only0.mkdir()
    for path in partial.glob("*_seed0_test.parquet"):
        shutil.copy2(path, only0 / path.name)
    got, want = analyze(partial, "test", seeds=[0]), analyze(only0, "test")
    assert got["meta"]["seeds"] == [0] and want["meta"]["seeds"] is None
    assert got["main"] == want["main"] and all(r["seeds"] == [0] for r in got["main"])
    assert got["route_paired"] == want["route_paired"]
    results = tmp_path / "r.json"
    assert (
        reports_main(["analyze", "--records", str(partial), "--out", str(results), "--seeds", "0"])
        == 0
    )
    assert build_report(results, partial, tmp_path / "site", gallery=0).exists()
    capsys.readouterr()
    assert reports_main(["markdown", "--results", str(results)]) == 0
    text = capsys.readouterr().out
    plain = next(r for r in json.loads(results.read_text())["main"] if r["config"] == "plain_wp")
    row = next(line for line in text.splitlines() if "(`plain_wp`)" in line)
    assert f"| {plain['fde_mean']:.3f} |" in row and "| 1.815 |" in row  # ours, the paper's
    assert row.split("|")[2].strip() == "–"  # no run markers beside r.json: no val FDE
    from lit_modules.ladder import DONE
    from reports.markdown import best_val_fde

    val = json.loads((out / "runs" / "plain_wp" / "seed0" / DONE).read_text())["val_fde"]
    assert best_val_fde(out, "plain_wp", [0]) == val
    assert best_val_fde(out, "plain_wp", [0, 7]) is None  # a seed without its marker
    shutil.copytree(out / "runs", tmp_path / "runs")  # markers beside r.json: val FDE shown
    capsys.readouterr()
    assert reports_main(["markdown", "--results", str(results)]) == 0
    row = next(x for x in capsys.readouterr().out.splitlines() if "(`plain_wp`)" in x)
    assert row.split("|")[2].strip() == (f"{val:.3f}" if val is not None else "–")
    assert "seeds 0" in text and "| gate |" in text


def test_a_row_worse_than_its_control_reads_higher_not_a_negative_reduction() -> None:
    from reports.markdown import vs_control

    results = {
        "main": [
            {"config": "ru_sidecar", "fde_mean": 2.2},
            {"config": "wp_student", "fde_mean": 2.0},
            {"config": "ru_no_dyn", "fde_mean": 1.5},
        ],
        "route_paired_vs_control": [
            {"config": "ru_sidecar", "baseline": "wp_student"},
            {"config": "ru_no_dyn", "baseline": "wp_student"},
        ],
    }
    worse, better = vs_control(results).splitlines()
    assert worse == (
        "- `ru_sidecar` vs `wp_student`: FDE 2.200 vs 2.000 m, 10.0 % higher (paper: 28.7 % lower)"
    )
    assert better == "- `ru_no_dyn` vs `wp_student`: FDE 1.500 vs 2.000 m, 25.0 % lower"


def test_a_closed_loop_comparison_names_its_seeds_and_both_intervals() -> None:
    from reports.markdown import closed_loop_markdown

    def row(config: str, seeds: list[int], seed_route: tuple | None) -> dict:
        lo, hi = seed_route or (None, None)
        return {
            "config": config,
            "control": "wp_student",
            "seeds": seeds,
            "mean_delta": 1.25,
            "ci_low": -2.0,
            "ci_high": 5.2,
            "ci_seed_route_low": lo,
            "ci_seed_route_high": hi,
            "wins": 21,
            "routes": 48,
        }

    pairs = [row("ru_sidecar", [0, 1, 2], (-4.44, 7.0)), row("ru_no_dyn", [0], None)]
    text = closed_loop_markdown({"closed_loop": {"table": [], "paired_vs_control": pairs}})
    assert (
        "- `ru_sidecar` vs `wp_student` (seeds 0, 1, 2): route-paired Δ driving score +1.2, "
        "95 % CI [-2.0, +5.2] over routes, [-4.4, +7.0] over seeds and routes, 21/48 route wins"
    ) in text.splitlines()
    assert (
        "- `ru_no_dyn` vs `wp_student` (seed 0): route-paired Δ driving score +1.2, "
        "95 % CI [-2.0, +5.2] over routes, 21/48 route wins"
    ) in text.splitlines()


def test_published_checkpoints_are_weights_only_and_reproduce_their_records(
    ladder, tmp_path, capsys, monkeypatch
):
    """``publish --checkpoints`` writes the best checkpoints of every finished seed (also
    while ``--seeds`` restricts the results) without optimizer state, xz-compressed, their
    sha256 and a few samples' inputs; ``verify`` reruns them on those inputs and finds the
    recorded predictions, and fails, naming the file, on a changed checkpoint or records
    that another run wrote."""
    import io
    import lzma

    import pyarrow as pa
    import pyarrow.parquet as pq
    import torch

    from lit_modules.checkpoint import load_module
    from reports import checkpoints as ck

    _, out, rc = ladder
    assert rc == 0
    lad = tmp_path / "ladder"
    shutil.copytree(out, lad)
    _stamp(lad / "records", "abc123")
    dst = tmp_path / "results" / "small"
    args = ["publish", "--ladder", str(lad), "--out", str(dst), "--gallery", "0"]
    args += ["--checkpoints", "ru_sidecar", "plain_wp", "--samples", "3", "--seeds", "0"]
    monkeypatch.setattr(ck, "BUDGET_BYTES", 1000)
    assert reports_main(args) == 2
    assert "over the 0 MB a results folder may hold" in capsys.readouterr().err
    assert not dst.exists()  # nothing published
    monkeypatch.undo()
    assert reports_main(args) == 0
    assert "with 4 checkpoints" in capsys.readouterr().out
    folder = dst / "checkpoints"
    names = sorted(p.name for p in folder.glob("*.ckpt.xz"))
    assert names == [f"{c}_seed{s}.ckpt.xz" for c in ("plain_wp", "ru_sidecar") for s in (0, 1)]
    for name in names:
        plain = io.BytesIO(lzma.decompress((folder / name).read_bytes()))  # what xz -d gives
        slim = torch.load(plain, weights_only=True)
        assert set(slim) <= set(ck.KEPT_KEYS) and "optimizer_states" not in slim
        config, seed = name.removesuffix(".ckpt.xz").rsplit("_seed", 1)
        source = lad / "runs" / config / f"seed{seed}" / "checkpoints"
        assert (folder / name).stat().st_size < (source / "best.ckpt").stat().st_size
        load_module(folder / name)
    fewer = tmp_path / "results" / "fewer"  # rows run on more seeds than the budget holds
    assert reports_main([*args[:4], str(fewer), *args[5:], "--checkpoint-seeds", "1"]) == 0
    kept = sorted(p.name for p in (fewer / "checkpoints").glob("*.ckpt.xz"))
    assert kept == ["plain_wp_seed1.ckpt.xz", "ru_sidecar_seed1.ckpt.xz"]
    batch = ck.read_samples(folder / ck.SAMPLES)
    assert len(batch["meta"]["sample_id"]) == 3 and batch["inputs"]["images"].dtype == torch.uint8
    assert reports_main(["verify", "--results", str(dst)]) == 0
    printed = capsys.readouterr().out
    assert all(f"{name}: sha256 ok, reproduces its records" in printed for name in names)
    # Where the records' own checkpoint path is gone (a fresh clone), the report's gallery
    # takes the published one.
    records = dst / "records" / "plain_wp_seed0_test.parquet"
    assert ck.find_checkpoint("/gone/best.ckpt", records, "plain_wp", 0) == folder / names[0]
    assert ck.find_checkpoint(None, records, "plain_wp", 7) is None

    records = dst / "records" / "plain_wp_seed1_test.parquet"
    table = pq.read_table(records)
    shifted = [[v + 0.01 for v in p] for p in table.column("pred").to_pylist()]
    pred = pa.array(shifted, type=table.schema.field("pred").type)
    pq.write_table(table.set_column(table.schema.get_field_index("pred"), "pred", pred), records)
    assert reports_main(["verify", "--results", str(dst)]) == 2
    assert "plain_wp_seed1.ckpt.xz (1.00e-02 m)" in capsys.readouterr().err
    data = bytearray((folder / "ru_sidecar_seed0.ckpt.xz").read_bytes())
    data[-100] ^= 0xFF
    (folder / "ru_sidecar_seed0.ckpt.xz").write_bytes(bytes(data))
    assert reports_main(["verify", "--results", str(dst)]) == 2
    assert "ru_sidecar_seed0.ckpt.xz in" in capsys.readouterr().err
    import pytest

    from lit_modules.checkpoint import read_checkpoint
    from lit_modules.config import ConfigError

    cut = tmp_path / "cut.ckpt.xz"  # a published checkpoint cut short is named, not crashed on
    cut.write_bytes((folder / names[0]).read_bytes()[:5000])
    with pytest.raises(ConfigError, match=r"cut\.ckpt\.xz cannot be read"):
        read_checkpoint(cut)
