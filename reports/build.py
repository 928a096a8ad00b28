"""``python -m reports build``: a self-contained HTML report of one experiment.

``OUT/<experiment>/index.html`` with its figures and sample sheets, ``OUT/index.html``
listing every experiment built into ``OUT``, and ``OUT/style.css``. Only relative links,
so the folder can be moved or served anywhere; the experiment folder is written to a
temporary name and renamed when complete.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from jinja2 import Environment, FileSystemLoader, select_autoescape

from datamodules.files import atomic_directory, atomic_write_text
from lit_modules.drive import RESULTS as DRIVES
from lit_modules.interfaces import get_interface
from lit_modules.presets import ALL
from reports.analysis import (
    BASELINE,
    CONTROL,
    PRIMARY,
    converged_label,
    load_records,
)
from reports.closed_loop import INFRACTION_KINDS, load_drives
from reports.curves import load_curves
from reports.figures import (
    horizon_figure,
    infraction_figure,
    route_delta_figure,
    sample_figure,
    training_figure,
    trajectory_figure,
)
from reports.paper import PAPER_MAIN, PAPER_TEST_ROUTES
from reports.probes import PROBE_NAMES

SUMMARY = "experiment.json"
GATE_NAMES = {
    "vision_headroom": "Vision headroom (plain RGB vs ego-status only)",
    "privileged_headroom": "Privileged headroom (simulator state vs plain RGB)",
    "privileged_headroom_road_users": "Privileged headroom, road users only",
    "oracle_headroom": "Oracle selected actors vs plain RGB",
    "slot_diversity": "RU-sidecar slot diversity",
    "recall@5_own": "RU-sidecar Recall@5 (own top 5)",
}
GALLERY_SEED = 0
TRAJECTORY_ROUTES = 3  # closed-loop routes drawn top-down (where the drivers differ most)
SHOWN_DRIVERS = (PRIMARY, CONTROL, "expert_waypoints")


def _env() -> Environment:
    folder = resources.files("reports") / "templates"
    return Environment(loader=FileSystemLoader(str(folder)), autoescape=select_autoescape(["html"]))


def _names(configs) -> dict[str, str]:
    return {c: ALL[c].name if c in ALL else c for c in configs}


def _route_deltas(results) -> dict[str, np.ndarray]:
    """Every trained row's per-route ΔFDE against the baseline, as the analysis computed
    it (a parameter-free reference's metres-wide spread would set the figure's scale)."""
    return {
        r["config"]: np.array(list(r["route_delta"].values()), dtype=float)
        for r in results["route_paired"]
        if r["config"] not in ALL or get_interface(ALL[r["config"]].interface).trainable
    }


def _picks(fde: np.ndarray, per_kind: int) -> list[tuple[str, int]]:
    """The best, the worst and seeded random samples with a finite FDE."""
    order = np.argsort(np.where(np.isfinite(fde), fde, np.inf), kind="stable")
    finite = order[np.isfinite(fde[order])]
    rng = np.random.default_rng(GALLERY_SEED)
    picks = [("best", int(i)) for i in finite[:per_kind]]
    picks += [("worst", int(i)) for i in finite[::-1][:per_kind]]
    size = min(per_kind, len(finite))
    return picks + [("random", int(i)) for i in rng.choice(finite, size=size, replace=False)]


def _test_split(rs):
    """The test dataset of the run behind ``rs`` and its sample index, if reachable here."""
    from datamodules.datamodule import LMDriveDataModule

    run_cfg = rs.metadata.get("run_config")
    try:
        dm = LMDriveDataModule.from_run_config(yaml.safe_load(run_cfg) if run_cfg else {})
        dm.setup("test")
    except Exception:  # the dataset may not be reachable from where the report is built
        return None, {}
    ds = dm.datasets.get("test")
    return ds, ({ds.sample_id(i): i for i in range(len(ds))} if ds is not None else {})


def _predict(module, sample) -> tuple[np.ndarray, dict | None]:
    """The checkpoint's waypoints for one sample, with its selected slots and futures."""
    import torch

    from datamodules.samples import collate

    with torch.no_grad():
        res = module(collate([sample]))
    if "selected" not in res:
        return res["waypoints"][0].numpy(), None
    sel = res["selected"][0]
    return res["waypoints"][0].numpy(), {
        "centres": res["slots"]["centre"][0, sel].numpy(),
        "futures": res["futures"][0, :, :, :2].numpy(),
    }


def _gallery(sets, config: str, out: Path, per_kind: int) -> list[dict]:
    """Best, worst and random samples of ``config`` (first seed), drawn as sample sheets
    from the route's original images."""
    import pyarrow.parquet as pq
    from PIL import Image

    from datamodules.lmdrive.conventions import VIEWS
    from reports.checkpoints import find_checkpoint

    seed = min(s for c, s in sets if c == config)
    rs = sets[(config, seed)]
    ds, index = _test_split(rs)
    ckpt = find_checkpoint(rs.metadata.get("checkpoint"), Path(rs.path), config, seed)
    module = None
    if ckpt is not None:
        from lit_modules.checkpoint import load_module

        module, _ = load_module(ckpt)
    sample_ids = rs.sample_id.to_pylist()
    recorded = pq.read_table(rs.path, columns=["pred"]).column("pred")
    gallery = []
    for kind, i in _picks(rs.fde, per_kind):
        sid = sample_ids[i]
        if ds is None or sid not in index:
            continue
        sample, ref = ds[index[sid]], ds.refs[index[sid]]
        route = ds.routes[ref.route]
        views = [
            np.asarray(Image.open(route.image_file(v, ref.frame)).convert("RGB")) for v in VIEWS
        ]
        target = sample["targets"]["waypoints"].numpy()
        sc = sample.get("sidecar")
        sidecar = {k: sc[k].numpy() for k in ("actors", "actor_mask", "selected")} if sc else None
        note, model_out = "", None
        if module is not None:
            pred, model_out = _predict(module, sample)
        else:
            pred = np.asarray(recorded[i].as_py(), dtype=np.float32)
            note = "checkpoint not found: waypoints from the records"
        if pred.size != target.size:
            pred = pred.reshape(-1, 2) if pred.size else target * np.nan
        name = f"gallery/{kind}_{i}.png"
        title = f"{config} {kind}: {sid}"
        sample_figure(
            views, pred.reshape(-1, 2), target.reshape(-1, 2), sidecar, model_out, title, out / name
        )
        gallery.append(
            {"kind": kind, "sample_id": sid, "fde": float(rs.fde[i]), "image": name, "note": note}
        )
    return gallery


def build_report(
    results_path: Path,
    records_dir: Path,
    out: Path,
    gallery: int = 2,
    name: str | None = None,
    source: Path | None = None,
) -> Path:
    """The report of ``results_path`` into ``out/name``; ``source`` is the results file the
    report names as its origin when it is built from a copy (``publish`` builds in a
    temporary folder that is renamed into place)."""
    results_path, records_dir, out = Path(results_path), Path(records_dir), Path(out)
    source = Path(source) if source else results_path
    results = json.loads(results_path.read_text())
    name = name or results_path.parent.name or "experiment"
    out.mkdir(parents=True, exist_ok=True)
    configs = [r["config"] for r in results["main"]]
    names = _names(configs)
    meta = results["meta"]
    sets = load_records(records_dir, meta["split"], meta.get("seeds"), meta.get("row_seeds"))
    gallery_config = PRIMARY if PRIMARY in configs else configs[0]
    with atomic_directory(out / name) as tmp:
        (tmp / "figures").mkdir()
        horizon_figure(results["horizon_l2"], names, tmp / "figures" / "horizon_l2.png")
        route_delta_figure(_route_deltas(results), names, tmp / "figures" / "route_delta.png")
        curves = load_curves(records_dir.parent)
        if curves:
            training_figure(curves, names, tmp / "figures" / "training.png")
        items = _gallery(sets, gallery_config, tmp, gallery)
        media = _closed_loop_media(results, records_dir.parent / DRIVES, tmp, names)
        html = (
            _env()
            .get_template("experiment.html")
            .render(
                title=f"{name} — RU-sidecar",
                root="../",
                crumb=name,
                name=name,
                names=names,
                gallery=items,
                gallery_config=names.get(gallery_config, gallery_config),
                source=str(source),
                closed_loop_media=media,
                training_figure="figures/training.png" if curves else None,
                **_tables(results, names, configs),
            )
        )
        (tmp / "index.html").write_text(html)
        (tmp / SUMMARY).write_text(json.dumps(_summary(results, names, name, source), indent=1))
    write_index(out)
    return out / name / "index.html"


def _closed_loop_media(results: dict, folder: Path, tmp: Path, names: dict) -> dict:
    """The closed-loop figures: infractions per 100 km, and for the routes where the shown
    drivers' scores differ most, top-down paths and (with ``--record-video``) front-view
    videos, copied into the report."""
    if not results.get("closed_loop"):
        return {}
    infraction_figure(
        results["closed_loop"]["table"],
        names,
        INFRACTION_KINDS,
        tmp / "figures" / "infractions.png",
    )
    media = {"infractions": "figures/infractions.png", "trajectories": [], "videos": []}
    if not folder.is_dir():
        return media
    first: dict[str, tuple[str, dict]] = {}
    for (config, seed), routes in sorted(load_drives(folder).items(), key=lambda kv: str(kv[0])):
        first.setdefault(config, (config if seed is None else f"{config}_seed{seed}", routes))
    shown = [c for c in SHOWN_DRIVERS if c in first] or sorted(first)[:2]
    common = sorted(set.intersection(*(set(first[c][1]) for c in shown))) if shown else []

    def spread(route: str) -> float:
        scores = [first[c][1][route]["driving_score"] for c in shown]
        return max(scores) - min(scores)

    for i, route in enumerate(sorted(common, key=spread, reverse=True)[:TRAJECTORY_ROUTES]):
        rows = {c: first[c][1][route] for c in shown}
        src = f"figures/trajectory_{i}.png"
        expert = next(iter(rows.values())).get("expert_path") or []
        trajectory_figure(route, expert, rows, names, tmp / src)
        media["trajectories"].append({"route": route, "src": src})
        for c, row in rows.items():
            video = folder / first[c][0] / row["video"] if row.get("video") else None
            if video is not None and video.exists():
                dst = f"videos/{first[c][0]}_{route}.webp"
                (tmp / "videos").mkdir(exist_ok=True)
                (tmp / dst).write_bytes(video.read_bytes())
                media["videos"].append({"driver": names.get(c, c), "route": route, "src": dst})
    return media


def _tables(results: dict, names: dict, configs: list[str]) -> dict:
    """The template's tables, from ``results.json``."""
    provenance = {
        run: {
            "git_revision": p.get("git_revision", "–"),
            "device": p.get("device", "–"),
            "precision": p.get("precision", "–"),
            "versions": ", ".join(f"{k} {v}" for k, v in p.get("versions", {}).items()),
            "data": _data_summary(p.get("data", {})),
        }
        for run, p in results["meta"].get("provenance", {}).items()
    }
    paired = [
        (f"Against {names.get(BASELINE, BASELINE)}", results["route_paired"], "route-paired-table"),
        (
            "RU-sidecar rows against their matched control (the waypoint student of the same "
            "teacher regime)",
            results["route_paired_vs_control"],
            "route-paired-control-table",
        ),
        (
            "Targeted ablations against the full RU-sidecar recipe (Δ < 0: what the removed "
            "loss was worth)",
            results.get("route_paired_vs_full", []),
            "route-paired-ablation-table",
        ),
    ]
    return {
        "meta": results["meta"],
        "main": results["main"],
        "converged": converged_label,
        "paper": PAPER_MAIN,
        "paper_routes": PAPER_TEST_ROUTES,
        "paired": paired,
        "slices": results["slices"],
        "slice_configs": [c for c in (BASELINE, CONTROL, PRIMARY) if c in configs],
        "slice_configs_all": configs,
        "interactions": results.get("interactions", []),
        "actor_counts": results.get("actor_count_slices", []),
        "gates": results.get("gates", {}),
        "headroom": results.get("headroom", {}),
        "gate_names": GATE_NAMES,
        "diagnostics": results["actor_diagnostics"],
        "progress": results.get("progress", []),
        "pdm": results.get("pdm", []),
        "probes": results.get("probes", []),
        "probe_names": PROBE_NAMES,
        "generator": results["generator"],
        "closed_loop": results.get("closed_loop"),
        "infraction_kinds": INFRACTION_KINDS,
        "splits": results["splits"],
        "provenance": provenance,
        "configs": {k: v for k, v in results["meta"].get("run_configs", {}).items() if v},
        "deployable": [
            c
            for c in configs
            if c in ALL
            and get_interface(ALL[c].interface).deployable
            and get_interface(ALL[c].interface).trainable
        ],
    }


def _summary(results: dict, names: dict, name: str, source: Path) -> dict:
    """The experiment's line in the index: size and best deployable configuration."""
    deployable = [
        r
        for r in results["main"]
        if r["config"] in ALL and get_interface(ALL[r["config"]].interface).deployable
    ]
    best = min(deployable, key=lambda r: r["fde_mean"]) if deployable else None
    split = results["splits"][results["meta"]["split"]]
    return {
        "name": name,
        "configs": len(results["main"]),
        "routes": split["routes"],
        "samples": split["samples"],
        "best": f"{names[best['config']]}: {best['fde_mean']:.3f}" if best else "–",
        "source": str(source),
    }


def _data_summary(data: dict) -> str:
    splits = data.get("splits") or {}
    parts = [
        f"{k}: {v.get('routes')} routes / {v.get('samples')} samples" for k, v in splits.items()
    ]
    return (
        f"{data.get('root', '–')} ({'; '.join(parts)}; labels {data.get('generator_hash', '–')})"
        if data
        else "–"
    )


def write_index(out: Path) -> Path:
    experiments = []
    for d in sorted(p for p in out.iterdir() if p.is_dir() and (p / SUMMARY).exists()):
        experiments.append(json.loads((d / SUMMARY).read_text()))
    atomic_write_text(
        out / "style.css", (resources.files("reports") / "templates" / "style.css").read_text()
    )
    html = (
        _env()
        .get_template("index.html")
        .render(title="RU-sidecar reports", root="", crumb=None, experiments=experiments)
    )
    atomic_write_text(out / "index.html", html)
    return out / "index.html"
