"""The health of a student model's actor interface: per sample, then as named values.

:func:`slot_report` turns a student model's output and the sidecar group into per-sample
values; evaluation writes them into the records. :func:`interface_health` is the one
computation of the named values from such per-sample values: validation
(:class:`ActorInterfaceHealth`, ``val_actor/*``), each run's ``….diagnostics.json`` and the
analysis (``results.json``, from the records) all call it, so the three agree exactly:

* matched-slot centre error (median, and for actors within ``NEAR_M`` and
  ``ACTOR_RADIUS_M``);
* slot diversity: the mean pairwise distance of the slot centres against that of the
  sample's actors (a collapsed interface puts every slot in one patch);
* objectness AUROC of matched against unmatched slots;
* Recall@K / Precision@K of the model's own top K over *all* relevant actors (the
  paper's framing: a relevant actor no slot is matched to is a miss; ``recall@5_own``),
  beside the matched-only figures (``recall@5_matched``), for every K of ``KS``;
* Dyn-ADE / Dyn-FDE of the selected, matched slots' futures against a constant-velocity
  forecast of the same actors from their current state.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from torchmetrics import Metric
from torchmetrics.functional.classification import binary_auroc

from datamodules.constants import ACTOR_RADIUS_M, KS, NEAR_M, T_A, WAYPOINT_STEP_S, ActorColumn, K
from datamodules.samples import Sidecar
from lit_modules.matching import greedy_match
from lit_modules.metrics import displacement, dynamics_errors, selector_counts
from lit_modules.outputs import StudentOutput
from lit_modules.records import (
    DYN_COLUMNS,
    DYN_CV_COLUMNS,
    OWN_HITS,
    SELECTOR_COUNTS,
    SLOT_SPREADS,
)

# The per-sample values :func:`interface_health` reads (the records' columns of the same names).
PER_SAMPLE = (
    "n_relevant",
    *SELECTOR_COUNTS,
    *OWN_HITS,
    *DYN_COLUMNS,
    *DYN_CV_COLUMNS,
    *SLOT_SPREADS,
)


def mean_pairwise_distance(xy: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Per sample, the mean distance over distinct pairs of valid points (NaN below 2)."""
    d = torch.cdist(xy.float(), xy.float())
    pair = mask[:, :, None] & mask[:, None, :]
    pair = pair & ~torch.eye(xy.shape[1], dtype=torch.bool, device=xy.device)[None]
    n = pair.sum((1, 2))
    return torch.where(n > 0, (d * pair).sum((1, 2)) / n.clamp(min=1), torch.nan)


def constant_velocity_futures(actors: torch.Tensor, steps: int = T_A) -> torch.Tensor:
    """``[B, A, T_a, 2]``: every actor's position moved on at its current velocity."""
    t = torch.arange(1, steps + 1, device=actors.device, dtype=actors.dtype) * WAYPOINT_STEP_S
    return (
        actors[..., None, ActorColumn.XY]
        + actors[..., None, ActorColumn.VELOCITY] * t[None, None, :, None]
    )


def slot_report(out: StudentOutput, sidecar: Sidecar) -> dict[str, torch.Tensor]:
    """Per-sample actor-interface values of a student model's output (no gradients)."""
    slots = out["slots"]
    centre = slots["centre"].detach().float()
    actors, valid = sidecar["actors"].float(), sidecar["actor_mask"]
    matched = greedy_match(centre, actors[..., ActorColumn.XY], valid)
    ok = matched >= 0
    partner = actors.gather(1, matched.clamp(min=0)[..., None].expand(-1, -1, actors.shape[-1]))
    err = displacement(centre, partner[..., :2]).masked_fill(~ok, torch.nan)
    dist = partner[..., ActorColumn.DISTANCE].masked_fill(~ok, torch.nan)
    relevant = sidecar["relevant"] & valid
    own = out["selected"]  # the model's own hard top K over all slots
    own_actor = matched.gather(1, own)
    own_rel = relevant.gather(1, own_actor.clamp(min=0)) & (own_actor >= 0)
    report = {
        "matched": matched,
        "centre_err": err,
        "actor_dist": dist,
        "slot_spread": mean_pairwise_distance(centre, torch.ones_like(ok)),
        "actor_spread": mean_pairwise_distance(actors[..., ActorColumn.XY], valid),
        "objectness": torch.sigmoid(slots["objectness"].detach().float()),
        "n_relevant": relevant.sum(1),
    }
    for k in KS:
        report[f"own_hits@{k}"] = own_rel[:, :k].sum(1)
        hits, top, rel = selector_counts(out["scores"].detach(), matched, sidecar["relevant"], k)
        report[f"sel_hits@{k}"], report[f"sel_top@{k}"] = hits, top
        report["sel_relevant"] = rel
    futures = (out["futures"].detach(), out["selected"], matched)
    truth = (sidecar["actor_future"], sidecar["actor_future_mask"])
    dyn = dynamics_errors(*futures, *truth)
    # The same selected, matched actors, forecast at constant velocity.
    cv_all = constant_velocity_futures(actors)
    cv = cv_all.gather(1, own_actor.clamp(min=0)[..., None, None].expand(-1, -1, *cv_all.shape[2:]))
    cv_dyn = dynamics_errors(cv, out["selected"], matched, *truth)
    for name, v in zip(("dyn_ade_sum", "dyn_ade_n", "dyn_fde_sum", "dyn_fde_n"), dyn, strict=True):
        report[name] = v
    report["dyn_cv_ade_sum"], report["dyn_cv_fde_sum"] = cv_dyn[0], cv_dyn[2]
    return report


@dataclass(frozen=True)
class SlotValues:
    """Slot-level values, concatenated over samples: each matched slot's centre error and
    its actor's distance, and every slot's objectness and whether it is matched."""

    centre_err: np.ndarray
    actor_dist: np.ndarray
    objectness: np.ndarray
    matched: np.ndarray


def _ratio(col: Mapping[str, np.ndarray], num: str, den: str) -> float:
    d = np.nansum(col[den].astype(float))
    return float(np.nansum(col[num].astype(float)) / d) if d > 0 else float("nan")


def _median(x: np.ndarray) -> float:
    return float(np.median(x)) if len(x) else float("nan")


def _auroc(objectness: np.ndarray, matched: np.ndarray) -> float:
    """Matched against unmatched slots, by their objectness (NaN without both kinds)."""
    if not len(matched) or matched.all() or not matched.any():
        return float("nan")
    scores = torch.from_numpy(objectness.astype(np.float32))
    return float(binary_auroc(scores, torch.from_numpy(matched.astype(np.int64))))


def interface_health(
    col: Mapping[str, np.ndarray], slots: SlotValues | None = None, ks: tuple[int, ...] = KS
) -> dict[str, float]:
    """The named actor-interface values from per-sample values ``col`` (the ``PER_SAMPLE``
    names, one entry per sample): Recall@K / Precision@K in both framings, Dyn-ADE / Dyn-FDE
    and, with ``slots``, the constant-velocity forecast, slot diversity, centre-error medians
    and objectness AUROC. Records without the own-top-K columns pass no ``slots``."""
    out = {f"recall@{k}_matched": _ratio(col, f"sel_hits@{k}", "sel_relevant") for k in ks}
    out |= {f"precision@{k}_matched": _ratio(col, f"sel_hits@{k}", f"sel_top@{k}") for k in ks}
    out["dyn_ade"] = _ratio(col, "dyn_ade_sum", "dyn_ade_n")
    out["dyn_fde"] = _ratio(col, "dyn_fde_sum", "dyn_fde_n")
    if slots is None:
        return out
    n = len(col["n_relevant"])
    for k in ks:
        out[f"recall@{k}_own"] = _ratio(col, f"own_hits@{k}", "n_relevant")
        hits = np.nansum(col[f"own_hits@{k}"].astype(float))
        out[f"precision@{k}_own"] = float(hits / (k * n)) if n else float("nan")
    out["dyn_cv_ade"] = _ratio(col, "dyn_cv_ade_sum", "dyn_ade_n")
    out["dyn_cv_fde"] = _ratio(col, "dyn_cv_fde_sum", "dyn_fde_n")
    slot, actor = col["slot_spread"].astype(float), col["actor_spread"].astype(float)
    both = np.isfinite(slot) & np.isfinite(actor)
    spread = actor[both].sum()
    out["slot_diversity"] = float(slot[both].sum() / spread) if spread > 0 else float("nan")
    err, dist = slots.centre_err.astype(float), slots.actor_dist.astype(float)
    out["centre_err_median"] = _median(err)
    out[f"centre_err_median_{NEAR_M:.0f}m"] = _median(err[dist <= NEAR_M])
    out[f"centre_err_median_{ACTOR_RADIUS_M:.0f}m"] = _median(err[dist <= ACTOR_RADIUS_M])
    out["objectness_auroc"] = _auroc(slots.objectness, slots.matched.astype(bool))
    return out


class ActorInterfaceHealth(Metric):
    """:func:`interface_health` over every validation or evaluation batch: the per-sample
    values of :func:`slot_report` are kept whole (concatenated, also under DDP), so the
    result is the analysis's own computation on the same values."""

    full_state_update = False
    SLOT_STATES = ("err", "dist", "obj", "is_matched")

    def __init__(self, k: int = K, **kwargs):
        """``k``: the model's own top K; the values are reported for every K of ``KS`` up to it."""
        super().__init__(**kwargs)
        self.ks = tuple(x for x in KS if x <= k)
        for name in (*PER_SAMPLE, *self.SLOT_STATES):
            self.add_state(_state(name), [], dist_reduce_fx="cat")

    def _append(self, name: str, value: torch.Tensor) -> None:
        getattr(self, _state(name)).append(value.detach().reshape(-1))

    def update(self, report: dict[str, torch.Tensor]) -> None:
        for name in PER_SAMPLE:
            self._append(name, report[name])
        ok = report["matched"] >= 0
        self._append("err", report["centre_err"][ok])
        self._append("dist", report["actor_dist"][ok])
        self._append("obj", report["objectness"])
        self._append("is_matched", ok)

    def compute(self) -> dict[str, torch.Tensor]:
        values = {name: _cat(getattr(self, _state(name))).cpu().numpy() for name in PER_SAMPLE}
        err, dist, obj, is_matched = (
            _cat(getattr(self, _state(name))).cpu().numpy() for name in self.SLOT_STATES
        )
        health = interface_health(values, SlotValues(err, dist, obj, is_matched), self.ks)
        return {k: torch.tensor(v, dtype=torch.float64) for k, v in health.items()}


def _state(name: str) -> str:
    return "cat_" + name.replace("@", "_at_")


def _cat(x) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x
    return torch.cat(x) if x else torch.zeros(0)
