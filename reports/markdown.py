"""``python -m reports markdown --results results.json``: the published results as Markdown
tables for the README — ours beside the paper's cited figures, the route-paired
comparisons with their CIs and wins, and the benchmark's gates."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lit_modules.ladder import DONE
from lit_modules.presets import ALL, BASELINE
from reports.analysis import converged_label
from reports.paper import PAPER_MAIN, PAPER_PAIRED, PAPER_TEST_ROUTES, PAPER_VS_CONTROL
from reports.probes import PROBE_NAMES

DASH = "–"


def _num(v: float | None, f: str = "{:.3f}") -> str:
    return DASH if v is None else f.format(v)


def _pct(v: float | None) -> str:
    return DASH if v is None else f"{100 * v:.1f} %"


def _change(reduction: float) -> str:
    """A relative FDE reduction in words, so a loss reads as "higher", not "-x % lower"."""
    return f"{_pct(abs(reduction))} {'lower' if reduction >= 0 else 'higher'}"


def _pm(mean: float, std: float | None, f: str = "{:.3f}") -> str:
    return f.format(mean) + (f" ± {f.format(std)}" if std is not None else "")


def best_val_fde(folder: Path | None, config: str, seeds: list[int]) -> float | None:
    """Mean over ``seeds`` of each run's best validation FDE (its ``DONE.json`` in a ladder
    or published folder: the value its checkpoint was selected by)."""
    if folder is None:
        return None
    vals = []
    for seed in seeds:
        path = folder / "runs" / config / f"seed{seed}" / DONE
        v = json.loads(path.read_text()).get("val_fde") if path.exists() else None
        if v is None:
            return None
        vals.append(v)
    return float(np.mean(vals)) if vals else None


def main_table(results: dict, folder: Path | None = None) -> str:
    lines = [
        "| configuration | val FDE (m) | converged | ADE (m) | FDE (m) | rel. FDE red. "
        "| paper FDE (m) | paper rel. red. |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results["main"]:
        p = PAPER_MAIN.get(r["config"])
        val = best_val_fde(folder, r["config"], r["seeds"])
        lines.append(
            f"| {r['name']} (`{r['config']}`) | {_num(val)} | {converged_label(r)} "
            f"| {_pm(r['ade_mean'], r['ade_std'])} "
            f"| {_pm(r['fde_mean'], r['fde_std'])} | {_pct(r['rel_fde_reduction'])} "
            f"| {_num(p.fde if p else None)} | {_pct(p.rel_fde_reduction if p else None)} |"
        )
    return "\n".join(lines)


def paired_table(results: dict) -> str:
    lines = [
        "| configuration | against | mean ΔFDE (m) | median | 95 % CI, routes "
        "| 95 % CI, seeds × routes | detectable at 80 % power | wins / routes "
        "| paper mean ΔFDE | paper CI | paper wins |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    rows = [
        *results["route_paired"],
        *results["route_paired_vs_control"],
        *results.get("route_paired_vs_full", []),
    ]
    for r in rows:
        p = PAPER_PAIRED.get(r["config"]) if r["baseline"] == BASELINE else None
        name = ALL[r["config"]].name if r["config"] in ALL else r["config"]
        lines.append(
            f"| {name} | `{r['baseline']}` | {r['mean_delta']:+.3f} | {r['median_delta']:+.3f} "
            f"| [{r['ci_low']:+.3f}, {r['ci_high']:+.3f}] | {_seed_route_ci(r)} | {_power(r)} "
            f"| {r['wins']}/{r['routes']} "
            f"| {_num(p.mean if p else None, '{:+.3f}')} "
            f"| {f'[{p.ci_low:+.3f}, {p.ci_high:+.3f}]' if p else DASH} "
            f"| {f'{p.wins}/{PAPER_TEST_ROUTES}' if p else DASH} |"
        )
    return "\n".join(lines)


def _seed_route_ci(r: dict) -> str:
    lo, hi = r.get("ci_seed_route_low"), r.get("ci_seed_route_high")
    return DASH if lo is None else f"[{lo:+.3f}, {hi:+.3f}]"


def _power(r: dict) -> str:
    """The smallest FDE reduction the design detects, and the seeds a 10 % one needs."""
    mde = r.get("mde_80")
    if mde is None:
        return DASH
    seeds = r.get("seeds_for_10pct")
    if seeds is not None:
        need = f"10 %: {seeds} seed{'s' if seeds > 1 else ''}"
    elif r["variance"]["seed_sd"] is None:
        need = "one seed: no seed variance"
    else:
        need = "10 %: not on these routes"
    return f"{mde:.3f} m ({100 * r['mde_80_rel']:.1f} %; {need})"


def vs_control(results: dict) -> str:
    """Each RU-sidecar row's FDE reduction against its matched control, beside the paper's."""
    fde = {r["config"]: r["fde_mean"] for r in results["main"]}
    out = []
    for r in results["route_paired_vs_control"]:
        c, ctrl = r["config"], r["baseline"]
        red = (fde[ctrl] - fde[c]) / fde[ctrl]
        paper = PAPER_VS_CONTROL.get(c)
        out.append(
            f"- `{c}` vs `{ctrl}`: FDE {fde[c]:.3f} vs {fde[ctrl]:.3f} m, {_change(red)}"
            + (f" (paper: {_change(paper)})" if paper is not None else "")
        )
    return "\n".join(out)


def gates_table(results: dict) -> str:
    lines = ["| gate | threshold | value | holds |", "|---|---|---|---|"]
    for name, g in results.get("gates", {}).items():
        holds = DASH if g["holds"] is None else ("yes" if g["holds"] else "**no**")
        value = g["value"]
        shown = _num(value) if name == "recall@5_own" else _pct(value)
        threshold = _num(g["threshold"]) if name == "recall@5_own" else _pct(g["threshold"])
        lines.append(f"| {name} | ≥ {threshold} | {shown} | {holds} |")
    return "\n".join(lines)


def pdm_markdown(results: dict) -> str:
    """The PDM-style score per row, when the records were scored."""
    if not results.get("pdm"):
        return ""
    lines = [
        "| configuration | PDMS | EPDMS | NC | DAC | TTC | EP | expert PDMS |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results["pdm"]:
        lines.append(
            f"| `{r['config']}` | {_pm(r['pdms'], r['pdms_std'])} "
            f"| {_pm(r['epdms'], r['epdms_std'])} | {_num(r['nc'])} | {_num(r['dac'])} "
            f"| {_num(r['ttc'])} | {_num(r['ep'])} | {_num(r['expert_pdms'])} |"
        )
    return "\n".join(lines)


def _name(config: str) -> str:
    return f"{ALL[config].name} (`{config}`)" if config in ALL else f"`{config}`"


def _rho(entry: dict | None) -> str:
    return DASH if not entry or entry.get("rho") is None else f"{entry['rho']:+.2f}"


def _seeds_clause(r: dict) -> str:
    seeds = r.get("seeds")
    if not seeds:
        return ""
    return f" (seed {seeds[0]})" if len(seeds) == 1 else f" (seeds {', '.join(map(str, seeds))})"


def _seed_route_clause(r: dict) -> str:
    lo, hi = r.get("ci_seed_route_low"), r.get("ci_seed_route_high")
    return "" if lo is None else f", [{lo:+.1f}, {hi:+.1f}] over seeds and routes"


def closed_loop_markdown(results: dict) -> str:
    """The closed-loop tables: whole routes per driver, the route-paired Δ driving score
    against the matched control, the scripted suite's success per type (Wilson 95 % CI,
    pooled over seeds), and how the open-loop figures rank the driven models."""
    cl = results["closed_loop"]
    lines = [
        "| driver | seeds | routes | driving score | route completion (%) | completed "
        "| success | outside lanes (% of route) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in cl["table"]:
        lines.append(
            f"| {_name(r['config'])} | {r['seeds']} | {r['routes']} "
            f"| {_pm(r['driving_score'], r['driving_score_std'], '{:.1f}')} "
            f"| {_pm(r['route_completion'], r['route_completion_std'], '{:.1f}')} "
            f"| {_pct(r['completed'])} | {_pct(r['success'])} | {r['outside_lanes_pct']:.1f} |"
        )
    out = ["\n".join(lines)]
    paired = [
        f"- `{r['config']}` vs `{r['control']}`{_seeds_clause(r)}: route-paired Δ driving "
        f"score {r['mean_delta']:+.1f}, 95 % CI [{r['ci_low']:+.1f}, {r['ci_high']:+.1f}] "
        f"over routes{_seed_route_clause(r)}, {r['wins']}/{r['routes']} route wins"
        for r in cl["paired_vs_control"]
    ]
    if paired:
        out.append("\n".join(paired))
    kinds = cl.get("scripted_kinds") or []
    if cl.get("scripted"):
        head = "| driver | seeds | scenarios | success | " + " | ".join(kinds) + " |"
        rows = [head, "|---|---|---|---|" + "---|" * len(kinds)]
        for r in cl["scripted"]:
            cells = []
            for k in kinds:
                a = r["per_ability"].get(k)
                cells.append(
                    f"{100 * a['success']:.0f} % [{100 * a['ci_low']:.0f}, {100 * a['ci_high']:.0f}]"
                    if a
                    else DASH
                )
            rows.append(
                f"| {_name(r['config'])} | {r['seeds']} | {r['scenarios']} "
                f"| {_pm(100 * r['success'], _scaled(r['success_std']), '{:.1f}')} % "
                f"| {' | '.join(cells)} |"
            )
        out.append("\n".join(rows))
    fde, pdm = cl.get("fde_model_spearman"), cl.get("pdm_model_spearman")
    if fde and fde.get("runs"):
        out.append(
            f"Across the {fde['runs']} driven runs, Spearman's ρ of a run's mean driving score "
            f"with its open-loop test FDE: {_rho(fde)}; with its EPDMS: {_rho(pdm)} "
            f"({pdm['runs'] if pdm else 0} scored runs)."
        )
    return "\n\n".join(out)


def probe_markdown(results: dict) -> str:
    """The linear probes per row, mean ± std over the probed seeds."""
    head = "| configuration | checkpoints | " + " | ".join(PROBE_NAMES.values()) + " |"
    lines = [head, "|---|---|" + "---|" * len(PROBE_NAMES)]
    for r in results["probes"]:
        cells = [
            _pm(r["probes"][k]["mean"], r["probes"][k]["std"]) if k in r["probes"] else DASH
            for k in PROBE_NAMES
        ]
        lines.append(f"| {_name(r['config'])} | {r['checkpoints']} | {' | '.join(cells)} |")
    return "\n".join(lines)


def _scaled(std: float | None) -> float | None:
    return None if std is None else 100 * std


def seeds_line(main: list[dict]) -> str:
    """The seeds most rows have, and the rows with others (run on more seeds)."""
    groups: dict[tuple[int, ...], list[str]] = {}
    for r in main:
        groups.setdefault(tuple(r["seeds"]), []).append(r["config"])
    common = max(groups, key=lambda k: len(groups[k]))
    others = [
        f"{', '.join(f'`{c}`' for c in configs)}: {', '.join(map(str, k))}"
        for k, configs in groups.items()
        if k != common
    ]
    return f"seeds {', '.join(map(str, common))}" + (f" ({'; '.join(others)})" if others else "")


def results_markdown(results: dict, folder: Path | None = None) -> str:
    """The README's tables; ``folder`` (the ladder or published folder) adds validation FDE."""
    split = results["splits"][results["meta"]["split"]]
    head = (
        f"{results['meta']['split']} split: {split['routes']} routes, {split['samples']} samples; "
        f"{seeds_line(results['main'])}"
    )
    sections = [
        head,
        main_table(results, folder),
        paired_table(results),
        vs_control(results),  # empty until an RU-sidecar row and its control have records
        gates_table(results),
        *([pdm_markdown(results)] if results.get("pdm") else []),
        *([probe_markdown(results)] if results.get("probes") else []),
        *([closed_loop_markdown(results)] if results.get("closed_loop") else []),
    ]
    return "\n\n".join(s for s in sections if s)
