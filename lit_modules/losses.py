"""Every loss term of DESIGN §7, each its own function; ``compute_losses`` weighs them by λ.

L = λ_wp L_wp + λ_obj L_obj + λ_attr L_attr + λ_sel L_sel + λ_dyn L_dyn + λ_fwd L_fwd
    + λ_wpd L_wpd + λ_final L_final + λ_fwdT L_fwdT   (L_dist without the paper's λ_lat = 0)
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

from datamodules.constants import (
    CENTRE_SCALE_M,
    DEPTH_SCALE_M,
    SIZE_SCALE_M,
    VELOCITY_SCALE_MPS,
    ActorColumn,
)
from lit_modules.blocks import gather_rows
from lit_modules.config import LossWeights
from lit_modules.matching import greedy_match
from lit_modules.outputs import StudentOutput, WaypointOutput


def _zero(ref: torch.Tensor) -> torch.Tensor:
    return ref.sum() * 0.0


def horizon_weights(t: int, device=None) -> torch.Tensor:
    """Later horizons weigh more (w_t ∝ t), normalised to mean 1."""
    w = torch.arange(1, t + 1, dtype=torch.float32, device=device)
    return w / w.mean()


def waypoint_loss(pred, target, mask, weights: torch.Tensor | None = None) -> torch.Tensor:
    """SmoothL1 in metres over valid waypoints (optionally horizon-weighted)."""
    per = F.smooth_l1_loss(pred, target, reduction="none").mean(-1)  # [B, T]
    w = mask.to(per.dtype)
    if weights is not None:
        w = w * weights[None]
    denom = mask.sum()
    return (per * w).sum() / denom if denom > 0 else _zero(pred)


def objectness_loss(slots, sidecar, matched) -> torch.Tensor:
    """L_obj: objectness BCE (matched 1, unmatched 0) + class CE + view CE + image-box L1."""
    is_matched = matched >= 0
    loss = F.binary_cross_entropy_with_logits(slots["objectness"], is_matched.float())
    if is_matched.any():
        cls = gather_rows(sidecar["actor_class"], matched)
        loss = loss + F.cross_entropy(slots["class"][is_matched], cls[is_matched])
        view = gather_rows(sidecar["image_view"], matched)
        seen = is_matched & (view >= 0)
        if seen.any():
            loss = loss + F.cross_entropy(slots["view"][seen], view[seen])
            box = gather_rows(sidecar["image_box"], matched)
            loss = loss + F.l1_loss(slots["box"][seen], box[seen])
    return loss


def _units(scaled: bool) -> dict[str, float]:
    """What one unit of each regressed quantity is: metres (the paper) or the head's scale."""
    if not scaled:
        return dict.fromkeys(("centre", "velocity", "depth", "size"), 1.0)
    return {
        "centre": CENTRE_SCALE_M,
        "velocity": VELOCITY_SCALE_MPS,
        "depth": DEPTH_SCALE_M,
        "size": SIZE_SCALE_M,
    }


def attribute_loss(slots, sidecar, matched, scaled: bool = False) -> torch.Tensor:
    """L_attr: L1 on depth and ego-frame centre, plus size, heading and velocity."""
    is_matched = matched >= 0
    if not is_matched.any():
        return _zero(slots["centre"])
    u = _units(scaled)
    a = gather_rows(sidecar["actors"], matched)[is_matched]  # x, y, sin, cos, l, w, h, vx, vy, d
    loss = (
        F.l1_loss(slots["centre"][is_matched], a[:, ActorColumn.XY]) / u["centre"]
        + F.l1_loss(slots["size"][is_matched], a[:, ActorColumn.SIZE]) / u["size"]
        + F.l1_loss(slots["heading"][is_matched], a[:, ActorColumn.HEADING])
        + F.l1_loss(slots["velocity"][is_matched], a[:, ActorColumn.VELOCITY]) / u["velocity"]
    )
    view = gather_rows(sidecar["image_view"], matched)
    seen = is_matched & (view >= 0)
    if seen.any():
        depth = gather_rows(sidecar["image_depth"], matched)
        loss = loss + F.l1_loss(slots["depth"][seen], depth[seen]) / u["depth"]
    return loss


def selector_loss(scores, sidecar, matched, rank_weight: float = 0.0) -> torch.Tensor:
    """L_sel: BCE of ŝ against ``relevant`` on matched slots, plus an optional pairwise
    ranking term that orders matched slots by the sidecar score c_i."""
    is_matched = matched >= 0
    if not is_matched.any():
        return _zero(scores)
    rel = gather_rows(sidecar["relevant"], matched)
    loss = F.binary_cross_entropy_with_logits(scores[is_matched], rel[is_matched].float())
    if rank_weight > 0:
        c = gather_rows(sidecar["relevance"], matched)
        diff_s = scores[:, :, None] - scores[:, None, :]
        higher = (c[:, :, None] > c[:, None, :]) & is_matched[:, :, None] & is_matched[:, None, :]
        if higher.any():
            loss = loss + rank_weight * F.softplus(-diff_s[higher]).mean()
    return loss


def dynamics_loss(futures, selected, sidecar, matched, scaled: bool = False) -> torch.Tensor:
    """L_dyn: L1 on the valid futures (x, y, sin, cos, vx, vy) of selected slots that are
    matched to an actor."""
    actor = matched.gather(1, selected)  # [B, K] actor index of each selected slot
    ok = actor >= 0
    if not ok.any():
        return _zero(futures)
    target = gather_rows(sidecar["actor_future"], actor)  # [B, K, T_a, 6]
    mask = gather_rows(sidecar["actor_future_mask"], actor) & ok[..., None]  # [B, K, T_a]
    if not mask.any():
        return _zero(futures)
    u = _units(scaled)
    unit = futures.new_tensor([u["centre"]] * 2 + [1.0, 1.0] + [u["velocity"]] * 2)
    return F.l1_loss(futures[mask] / unit, target[mask] / unit)


def teacher_alignment_loss(
    wp: torch.Tensor, teacher: torch.Tensor, w: LossWeights
) -> dict[str, torch.Tensor]:
    """L_dist's waypoint terms (DESIGN §7, teacher alignment), unweighted, each only where its
    λ is on: the student's waypoints ``wp [B, T, 2]`` against the simulator-state teacher's
    ``teacher [B, T, 2]`` at every step (L_wpd), at the final step (L_final) and
    horizon-weighted (L_fwdT). The teacher predicts every step, so no step is masked."""
    full = torch.ones(teacher.shape[:2], dtype=torch.bool, device=teacher.device)
    terms: dict[str, torch.Tensor] = {}
    if w.wpd > 0:
        terms["wpd"] = waypoint_loss(wp, teacher, full)
    if w.final > 0:
        terms["final"] = waypoint_loss(wp[:, -1:], teacher[:, -1:], full[:, -1:])
    if w.fwdT > 0:
        terms["fwdT"] = waypoint_loss(wp, teacher, full, horizon_weights(wp.shape[1], wp.device))
    return terms


def compute_losses(
    out: WaypointOutput | StudentOutput, batch: dict, w: LossWeights
) -> dict[str, torch.Tensor]:
    """The weighted total and each active term (unweighted), for one batch."""
    wp, tgt = out["waypoints"], batch["targets"]
    terms: dict[str, torch.Tensor] = {}
    if w.wp > 0:
        terms["wp"] = waypoint_loss(wp, tgt["waypoints"], tgt["waypoint_mask"])
    if w.fwd > 0:
        terms["fwd"] = waypoint_loss(
            wp, tgt["waypoints"], tgt["waypoint_mask"], horizon_weights(wp.shape[1], wp.device)
        )
    if {"obj", "attr", "sel", "dyn"} & w.active():
        sc = batch["sidecar"]
        matched = greedy_match(
            out["slots"]["centre"].detach(), sc["actors"][..., ActorColumn.XY], sc["actor_mask"]
        )
        if w.obj > 0:
            terms["obj"] = objectness_loss(out["slots"], sc, matched)
        if w.attr > 0:
            terms["attr"] = attribute_loss(out["slots"], sc, matched, w.scaled)
        if w.sel > 0:
            terms["sel"] = selector_loss(out["scores"], sc, matched, w.sel_rank)
        if w.dyn > 0:
            terms["dyn"] = dynamics_loss(out["futures"], out["selected"], sc, matched, w.scaled)
    if w.uses_teacher():
        terms |= teacher_alignment_loss(wp, batch["teacher"]["teacher_waypoints"], w)
    total = sum(getattr(w, k) * v for k, v in terms.items())
    terms["total"] = total
    return terms
