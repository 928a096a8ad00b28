"""The actor interface's health on a hand-made case: every value computed by hand."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from lit_modules.diagnostics import ActorInterfaceHealth, slot_report

T_A = 6


def _case():
    a = 8
    actors = torch.zeros(1, a, 10)
    rows = [((10.0, 0.0), (2.0, 0.0)), ((0.0, 30.0), (0.0, -1.0)), ((-40.0, 0.0), (0.0, 0.0))]
    for i, ((x, y), (vx, vy)) in enumerate(rows):
        actors[0, i, 0:2] = torch.tensor([x, y])
        actors[0, i, 7:9] = torch.tensor([vx, vy])
        actors[0, i, 9] = math.hypot(x, y)
    mask = torch.zeros(1, a, dtype=torch.bool)
    mask[0, :3] = True
    t = torch.arange(1, T_A + 1) * 0.5
    future = torch.zeros(1, a, T_A, 6)
    future[0, 0, :, 0] = 10.0 + 2.0 * t  # a0 moves on at 2 m/s, 1 m left of its line
    future[0, 0, :, 1] = 1.0
    fmask = torch.zeros(1, a, T_A, dtype=torch.bool)
    fmask[0, 0] = True  # only a0's future is known
    sidecar = {
        "actors": actors,
        "actor_mask": mask,
        "relevant": torch.tensor([[True, True, False] + [False] * (a - 3)]),
        "actor_future": future,
        "actor_future_mask": fmask,
    }
    centres = [
        (11.0, 0.0),
        (0.0, 27.0),
        (-10.0, 0.0),
        (100.0, 100.0),
        (101.0, 100.0),
        (102.0, 100.0),
    ]
    selected = torch.tensor([[2, 0, 3, 4, 5]])  # the model's own top 5, by score
    futures = torch.zeros(1, 5, T_A, 6)
    futures[0, 1] = future[0, 0]  # slot 0 (matched to a0) predicts a0's future exactly
    out = {
        "slots": {
            "centre": torch.tensor([centres]),
            "objectness": torch.logit(torch.tensor([[0.9, 0.8, 0.7, 0.1, 0.2, 0.75]])),
        },
        "scores": torch.tensor([[0.5, 0.1, 0.9, 0.3, 0.2, 0.0]]),
        "selected": selected,
        "futures": futures,
    }
    return out, sidecar, centres


def test_slot_report_by_hand():
    out, sidecar, centres = _case()
    r = slot_report(out, sidecar)
    assert r["matched"].tolist() == [[0, 1, 2, -1, -1, -1]]  # greedy: 1 m, then 3 m, then 30 m
    err = r["centre_err"][0]
    assert err[:3].tolist() == pytest.approx([1.0, 3.0, 30.0]) and err[3:].isnan().all()
    assert r["actor_dist"][0, :3].tolist() == pytest.approx([10.0, 30.0, 40.0])
    slot_pairs = [math.dist(p, q) for p, q in itertools.combinations(centres, 2)]
    assert float(r["slot_spread"][0]) == pytest.approx(sum(slot_pairs) / len(slot_pairs), rel=1e-5)
    assert float(r["actor_spread"][0]) == pytest.approx(
        (math.hypot(10, 30) + 50 + 50) / 3, rel=1e-5
    )
    # Own top 5 = slots 2, 0, 3, 4, 5: only slot 0's actor (a0) is relevant; two relevant actors.
    assert r["own_hits@3"].tolist() == [1] and r["own_hits@5"].tolist() == [1]
    assert r["n_relevant"].tolist() == [2]
    # Matched only: slots 2, 0, 1 ranked by score; relevant a0 and a1 are both inside the top 3.
    assert r["sel_hits@3"].tolist() == [2] and r["sel_top@3"].tolist() == [3]
    # Futures: only a0's is known; predicted exactly; constant velocity misses by 1 m each step.
    assert r["dyn_ade_n"].tolist() == [1] and r["dyn_fde_n"].tolist() == [1]
    assert float(r["dyn_ade_sum"][0]) == pytest.approx(0.0, abs=1e-6)
    assert float(r["dyn_cv_ade_sum"][0]) == pytest.approx(1.0, rel=1e-5)
    assert float(r["dyn_cv_fde_sum"][0]) == pytest.approx(1.0, rel=1e-5)


def test_health_metric_aggregates_the_report():
    out, sidecar, centres = _case()
    health = ActorInterfaceHealth(k=5)
    health.update(slot_report(out, sidecar))
    v = {k: float(x) for k, x in health.compute().items()}
    assert v["centre_err_median"] == pytest.approx(3.0)
    assert v["centre_err_median_20m"] == pytest.approx(1.0)  # only a0 is within 20 m
    assert v["centre_err_median_50m"] == pytest.approx(3.0)
    # Matched slots score 0.9, 0.8, 0.7; unmatched 0.1, 0.2, 0.75: 8 of 9 pairs ordered.
    assert v["objectness_auroc"] == pytest.approx(8 / 9, rel=1e-4)
    assert v["recall@5_own"] == pytest.approx(0.5) and v["precision@5_own"] == pytest.approx(0.2)
    assert v["recall@5_matched"] == pytest.approx(1.0)
    assert v["dyn_fde"] == pytest.approx(0.0, abs=1e-6) and v["dyn_cv_fde"] == pytest.approx(1.0)
    slot_pairs = [math.dist(p, q) for p, q in itertools.combinations(centres, 2)]
    ratio = (sum(slot_pairs) / len(slot_pairs)) / ((math.hypot(10, 30) + 100) / 3)
    assert v["slot_diversity"] == pytest.approx(ratio, rel=1e-5)
    # Sum states: two identical batches give the same ratios and medians.
    health.update(slot_report(out, sidecar))
    assert float(health.compute()["recall@5_own"]) == pytest.approx(0.5)
