"""The health of a student model's actor interface, per sample and as torchmetrics.

One function, :func:`slot_report`, turns a student model's output and the sidecar group
into per-sample values; evaluation writes them into the records and
:class:`ActorInterfaceHealth` aggregates the same values at every validation:

* matched-slot centre error (median, and for actors within 20 m and 50 m);
* slot diversity: the mean pairwise distance of the slot centres against that of the
  sample's actors (a collapsed interface puts every slot in one patch);
* objectness AUROC of matched against unmatched slots;
* Recall@K / Precision@K of the model's own top K over *all* relevant actors (the
  paper's framing: a relevant actor no slot is matched to is a miss), beside the
  matched-only figures of :mod:`lit_modules.metrics`;
* Dyn-ADE / Dyn-FDE of the selected, matched slots' futures against a constant-velocity
  forecast of the same actors from their current state.
"""

from __future__ import annotations

import torch
from torchmetrics import Metric
from torchmetrics.functional.classification import binary_auroc

from datamodules.constants import T_A, WAYPOINT_STEP_S
from datamodules.samples import Sidecar
from lit_modules.matching import greedy_match
from lit_modules.metrics import _l2, dynamics_errors, selector_counts
from lit_modules.outputs import StudentOutput

NEAR_M = 20.0
FAR_M = 50.0
KS = (3, 5)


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
    return actors[..., None, 0:2] + actors[..., None, 7:9] * t[None, None, :, None]


def slot_report(out: StudentOutput, sidecar: Sidecar) -> dict[str, torch.Tensor]:
    """Per-sample actor-interface values of a student model's output (no gradients)."""
    slots = out["slots"]
    centre = slots["centre"].detach().float()
    actors, valid = sidecar["actors"].float(), sidecar["actor_mask"]
    matched = greedy_match(centre, actors[..., :2], valid)
    ok = matched >= 0
    partner = actors.gather(1, matched.clamp(min=0)[..., None].expand(-1, -1, actors.shape[-1]))
    err = _l2(centre, partner[..., :2]).masked_fill(~ok, torch.nan)
    dist = partner[..., 9].masked_fill(~ok, torch.nan)
    relevant = sidecar["relevant"] & valid
    own = out["selected"]  # the model's own hard top K over all slots
    own_actor = matched.gather(1, own)
    own_rel = relevant.gather(1, own_actor.clamp(min=0)) & (own_actor >= 0)
    report = {
        "matched": matched,
        "centre_err": err,
        "actor_dist": dist,
        "slot_spread": mean_pairwise_distance(centre, torch.ones_like(ok)),
        "actor_spread": mean_pairwise_distance(actors[..., :2], valid),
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


class ActorInterfaceHealth(Metric):
    """Every quantity of :func:`slot_report`, aggregated: sums for the ratios, the matched
    centre errors and objectness scores kept whole for medians and the AUROC."""

    full_state_update = False
    SUMS = (
        "slot_spread",
        "actor_spread",
        "n_relevant",
        *[f"own_hits@{k}" for k in KS],
        *[f"sel_hits@{k}" for k in KS],
        *[f"sel_top@{k}" for k in KS],
        "sel_relevant",
        "dyn_ade_sum",
        "dyn_ade_n",
        "dyn_fde_sum",
        "dyn_fde_n",
        "dyn_cv_ade_sum",
        "dyn_cv_fde_sum",
        "samples",
    )

    def __init__(self, k: int = 5, **kwargs):
        super().__init__(**kwargs)
        self.k = k
        for name in self.SUMS:
            self.add_state(
                _state(name), torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum"
            )
        for name in ("err", "dist", "obj", "is_matched"):
            self.add_state(name, [], dist_reduce_fx="cat")

    def update(self, report: dict[str, torch.Tensor]) -> None:
        both = torch.isfinite(report["slot_spread"]) & torch.isfinite(report["actor_spread"])
        for name in self.SUMS:
            if name == "samples":
                value = torch.tensor(report["matched"].shape[0])
            elif name in ("slot_spread", "actor_spread"):
                value = report[name][both].double().sum()
            else:
                value = report[name].double().sum()
            setattr(self, _state(name), getattr(self, _state(name)) + value)
        ok = report["matched"] >= 0
        self.err.append(report["centre_err"][ok])
        self.dist.append(report["actor_dist"][ok])
        self.obj.append(report["objectness"].reshape(-1))
        self.is_matched.append(ok.reshape(-1))

    def compute(self) -> dict[str, torch.Tensor]:
        s = {name: getattr(self, _state(name)) for name in self.SUMS}
        err, dist = _cat(self.err), _cat(self.dist)
        obj, is_matched = _cat(self.obj), _cat(self.is_matched).bool()
        nan = torch.tensor(torch.nan)

        def ratio(a: str, b: str) -> torch.Tensor:
            return (s[a] / s[b]).float() if s[b] > 0 else nan

        def median(x: torch.Tensor) -> torch.Tensor:
            return x.median() if x.numel() else nan

        both = is_matched.any() and not is_matched.all()
        k = self.k
        return {
            "centre_err_median": median(err),
            "centre_err_median_20m": median(err[dist <= NEAR_M]),
            "centre_err_median_50m": median(err[dist <= FAR_M]),
            "slot_diversity": ratio("slot_spread", "actor_spread"),
            "objectness_auroc": binary_auroc(obj, is_matched.long()) if both else nan,
            f"recall@{k}_own": ratio(f"own_hits@{k}", "n_relevant"),
            f"precision@{k}_own": (s[f"own_hits@{k}"] / (k * s["samples"])).float()
            if s["samples"] > 0
            else nan,
            f"recall@{k}_matched": ratio(f"sel_hits@{k}", "sel_relevant"),
            f"precision@{k}_matched": ratio(f"sel_hits@{k}", f"sel_top@{k}"),
            "dyn_ade": ratio("dyn_ade_sum", "dyn_ade_n"),
            "dyn_fde": ratio("dyn_fde_sum", "dyn_fde_n"),
            "dyn_cv_ade": ratio("dyn_cv_ade_sum", "dyn_ade_n"),
            "dyn_cv_fde": ratio("dyn_cv_fde_sum", "dyn_fde_n"),
        }


def _state(name: str) -> str:
    return "sum_" + name.replace("@", "_at_")


def _cat(x) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x
    return torch.cat(x) if x else torch.zeros(0)
