"""``python -m reports build``: a self-contained HTML report of one experiment.

``OUT/<experiment>/index.html`` with its figures and sample sheets, ``OUT/index.html``
listing every experiment built into ``OUT``, and ``OUT/style.css``. Only relative links,
so the folder can be moved or served anywhere; the experiment folder is written to a
temporary name and renamed when complete.
"""

from __future__ import annotations

import json
import shutil
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from jinja2 import Environment, FileSystemLoader, select_autoescape

from lit_modules.presets import ALL
from reports.analysis import BASELINE, CONTROL, load_records, route_means
from reports.figures import horizon_figure, route_delta_figure, sample_figure

SUMMARY = "experiment.json"
GALLERY_SEED = 0


def _env() -> Environment:
    folder = resources.files("reports") / "templates"
    return Environment(loader=FileSystemLoader(str(folder)), autoescape=select_autoescape(["html"]))


def _names(configs) -> dict[str, str]:
    return {c: ALL[c][0] if c in ALL else c for c in configs}


def _route_deltas(sets, results) -> dict[str, np.ndarray]:
    ref = sets[(BASELINE, results["main"][0]["seeds"][0])]
    import pyarrow.compute as pc

    enc = pc.dictionary_encode(ref.route_id)
    idx = enc.indices.to_numpy(zero_copy_only=False).astype(np.int64)
    n = len(enc.dictionary)
    seeds = {r["config"]: r["seeds"] for r in results["main"]}
    out = {}
    for c in ("ru_sidecar", CONTROL, "ru_sidecar_teacher", "oracle_selected"):
        if c in seeds and c != BASELINE:
            d = [
                route_means(sets[(BASELINE, s)].fde, idx, n) - route_means(sets[(c, s)].fde, idx, n)
                for s in seeds[BASELINE]
            ]
            out[c] = np.mean(d, axis=0)
    return out


def _gallery(sets, config: str, out: Path, per_kind: int) -> list[dict]:
    """Best, worst and random samples of ``config`` (first seed), drawn as sample sheets."""
    from datamodules.lmdrive.conventions import VIEWS
    from lit_modules.export_teacher import datamodule_from_run

    seed = min(s for c, s in sets if c == config)
    rs = sets[(config, seed)]
    fde = rs.fde
    order = np.argsort(np.where(np.isfinite(fde), fde, np.inf), kind="stable")
    finite = order[np.isfinite(fde[order])]
    rng = np.random.default_rng(GALLERY_SEED)
    picks = [("best", i) for i in finite[:per_kind]] + [
        ("worst", i) for i in finite[::-1][:per_kind]
    ]
    picks += [
        ("random", i) for i in rng.choice(finite, size=min(per_kind, len(finite)), replace=False)
    ]
    run_cfg = rs.metadata.get("run_config")
    try:
        dm = datamodule_from_run(yaml.safe_load(run_cfg) if run_cfg else {})
        dm.setup("test")
        ds = dm.datasets.get("test")
        index = {ds.sample_id(i): i for i in range(len(ds))} if ds is not None else {}
    except Exception:  # the dataset may not be reachable from where the report is built
        ds, index = None, {}
    module = None
    ckpt = rs.metadata.get("checkpoint")
    if ckpt and Path(ckpt).exists():
        from lit_modules.checkpoint import load_module

        module, _ = load_module(ckpt)
    gallery = []
    sample_ids = rs.sample_id.to_pylist()
    import pyarrow.parquet as pq

    recorded = pq.read_table(rs.path, columns=["pred"]).column("pred")
    for kind, i in picks:
        sid = sample_ids[int(i)]
        pred = np.asarray(recorded[int(i)].as_py(), dtype=np.float32)
        name = f"gallery/{kind}_{int(i)}.png"
        note = ""
        views, sidecar, model_out = None, None, None
        if ds is not None and sid in index:
            sample = ds[index[sid]]
            route = ds.routes[ds.refs[index[sid]].route]
            from PIL import Image

            views = [
                np.asarray(
                    Image.open(route.image_file(v, ds.refs[index[sid]].frame)).convert("RGB")
                )
                for v in VIEWS
            ]
            target = sample["targets"]["waypoints"].numpy()
            sc = sample.get("sidecar")
            if sc is not None:
                sidecar = {k: sc[k].numpy() for k in ("actors", "actor_mask", "selected")}
            if module is not None:
                import torch

                from datamodules.samples import collate

                with torch.no_grad():
                    res = module(collate([sample]))
                pred = res["waypoints"][0].numpy()
                if "selected" in res:
                    sel = res["selected"][0]
                    model_out = {
                        "centres": res["slots"]["centre"][0, sel].numpy(),
                        "futures": res["futures"][0, :, :, :2].numpy(),
                    }
            else:
                note = "checkpoint not found: waypoints from the records"
        if views is None:
            continue
        if pred.size != target.size:
            pred = pred.reshape(-1, 2) if pred.size else target * np.nan
        sample_figure(
            views,
            pred.reshape(-1, 2),
            target.reshape(-1, 2),
            sidecar,
            model_out,
            f"{config} {kind}: {sid}",
            out / name,
        )
        gallery.append(
            {"kind": kind, "sample_id": sid, "fde": float(fde[i]), "image": name, "note": note}
        )
    return gallery


def build_report(
    results_path: Path, records_dir: Path, out: Path, gallery: int = 2, name: str | None = None
) -> Path:
    results_path, records_dir, out = Path(results_path), Path(records_dir), Path(out)
    results = json.loads(results_path.read_text())
    name = name or results_path.parent.name or "experiment"
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".{name}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "figures").mkdir(parents=True)
    configs = [r["config"] for r in results["main"]]
    names = _names(configs)
    sets = load_records(records_dir, results["meta"]["split"])
    horizon_figure(results["horizon_l2"], names, tmp / "figures" / "horizon_l2.png")
    route_delta_figure(_route_deltas(sets, results), names, tmp / "figures" / "route_delta.png")
    gallery_config = "ru_sidecar" if "ru_sidecar" in configs else configs[0]
    items = _gallery(sets, gallery_config, tmp, gallery)
    provenance = {}
    for run, p in results["meta"].get("provenance", {}).items():
        provenance[run] = {
            "git_revision": p.get("git_revision", "–"),
            "device": p.get("device", "–"),
            "precision": p.get("precision", "–"),
            "versions": ", ".join(f"{k} {v}" for k, v in p.get("versions", {}).items()),
            "data": _data_summary(p.get("data", {})),
        }
    paired = [
        (f"Against {names.get(BASELINE, BASELINE)}", results["route_paired"], "route-paired-table"),
        (
            f"RU-sidecar against the matched control ({names.get(CONTROL, CONTROL)})",
            results["route_paired_vs_control"],
            "route-paired-control-table",
        ),
    ]
    html = (
        _env()
        .get_template("experiment.html")
        .render(
            title=f"{name} — RU-sidecar",
            root="../",
            crumb=name,
            name=name,
            meta=results["meta"],
            main=results["main"],
            paired=paired,
            slices=results["slices"],
            slice_configs=[c for c in (BASELINE, CONTROL, "ru_sidecar") if c in configs],
            diagnostics=results["actor_diagnostics"],
            generator=results["generator"],
            splits=results["splits"],
            names=names,
            gallery=items,
            gallery_config=names.get(gallery_config, gallery_config),
            provenance=provenance,
            configs={k: v for k, v in results["meta"].get("run_configs", {}).items() if v},
            source=str(results_path),
        )
    )
    (tmp / "index.html").write_text(html)
    deployable = [r for r in results["main"] if not ALL.get(r["config"], ("", ""))[0].endswith("†")]
    best = min(deployable, key=lambda r: r["fde_mean"]) if deployable else None
    summary = {
        "name": name,
        "configs": len(configs),
        "routes": results["splits"][results["meta"]["split"]]["routes"],
        "samples": results["splits"][results["meta"]["split"]]["samples"],
        "best": f"{names[best['config']]}: {best['fde_mean']:.3f}" if best else "–",
        "source": str(results_path),
    }
    (tmp / SUMMARY).write_text(json.dumps(summary, indent=1))
    final = out / name
    if final.exists():
        shutil.rmtree(final)
    tmp.rename(final)
    write_index(out)
    return final / "index.html"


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
    (out / "style.css").write_text(
        (resources.files("reports") / "templates" / "style.css").read_text()
    )
    html = (
        _env()
        .get_template("index.html")
        .render(title="RU-sidecar reports", root="", crumb=None, experiments=experiments)
    )
    (out / "index.html").write_text(html)
    return out / "index.html"
