"""torchmetrics metrics and the actor-interface values (Recall@K, Dyn-FDE) on hand-made
tensors, accumulation, and a two-process DDP run."""

from __future__ import annotations

import math
import os
import socket

import numpy as np
import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from lit_modules.diagnostics import interface_health
from lit_modules.metrics import (
    ADE,
    FDE,
    HorizonL2,
    dynamics_errors,
    horizon_names,
    selector_counts,
)


def _case():
    pred = torch.zeros(3, 3, 2)
    target = torch.tensor(
        [
            [[3.0, 4.0], [0.0, 1.0], [6.0, 8.0]],  # errors 5, 1, 10
            [[0.0, 2.0], [0.0, 0.0], [9.0, 9.0]],  # errors 2, 0, (masked)
            [[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]],  # all masked
        ]
    )
    mask = torch.tensor([[True, True, True], [True, True, False], [False, False, False]])
    return pred, target, mask


def test_ade_fde_horizon_by_hand():
    pred, target, mask = _case()
    before = (pred.clone(), target.clone(), mask.clone())
    ade, fde, hl2 = ADE(), FDE(), HorizonL2(3)
    for m in (ade, fde, hl2):
        m.update(pred, target, mask)
    # Sample ADEs: (5+1+10)/3 and (2+0)/2; the all-masked sample does not count.
    assert ade.compute().item() == pytest.approx(((16 / 3) + 1.0) / 2)
    assert fde.compute().item() == pytest.approx(10.0)  # only sample 0 has its final step
    assert hl2.compute().tolist() == pytest.approx([3.5, 0.5, 10.0])
    assert all(
        torch.equal(a, b) for a, b in zip(before, (pred, target, mask), strict=True)
    )  # inputs untouched
    assert horizon_names(6)[0] == "l2@0.5s" and horizon_names(6)[-1] == "l2@3.0s"


def test_batch_of_one_and_nothing_valid():
    pred, target, mask = _case()
    one = FDE()
    one.update(pred[:1], target[:1], mask[:1])
    assert one.compute().item() == pytest.approx(10.0)
    empty = ADE()
    empty.update(pred[2:], target[2:], mask[2:])
    assert math.isnan(empty.compute().item())
    h = HorizonL2(3)
    h.update(pred[2:], target[2:], mask[2:])
    assert all(math.isnan(v) for v in h.compute().tolist())


def _random(n, seed=0):
    g = torch.Generator().manual_seed(seed)
    pred = torch.randn(n, 6, 2, generator=g)
    target = torch.randn(n, 6, 2, generator=g)
    mask = torch.rand(n, 6, generator=g) > 0.2
    return pred, target, mask


def test_accumulation_over_batches_equals_one_batch():
    pred, target, mask = _random(50)
    for cls in (ADE, FDE, lambda: HorizonL2(6)):
        whole, parts = cls(), cls()
        whole.update(pred, target, mask)
        for lo in range(0, 50, 7):
            parts.update(pred[lo : lo + 7], target[lo : lo + 7], mask[lo : lo + 7])
        assert torch.allclose(whole.compute(), parts.compute(), equal_nan=True)


_NONE = np.zeros(1)  # a column the hand case does not need


def _selector_columns(scores, matched, relevant, ks) -> dict[str, np.ndarray]:
    cols = {}
    for k in ks:
        hits, top, rel = selector_counts(scores, matched, relevant, k)
        cols[f"sel_hits@{k}"], cols[f"sel_top@{k}"] = hits.numpy(), top.numpy()
        cols["sel_relevant"] = rel.numpy()
    return cols | dict.fromkeys(("dyn_ade_sum", "dyn_ade_n", "dyn_fde_sum", "dyn_fde_n"), _NONE)


def test_selector_recall_precision_by_hand():
    # 4 slots; slot 0->actor 2, slot 1 unmatched, slot 2->actor 0, slot 3->actor 1.
    matched = torch.tensor([[2, -1, 0, 1]])
    scores = torch.tensor([[0.1, 9.0, 0.5, 0.3]])
    relevant = torch.tensor([[True, False, True]])  # actors 0 and 2
    v = interface_health(_selector_columns(scores, matched, relevant, (1, 2, 3)), ks=(1, 2, 3))
    # Ranking of matched slots: 2 (0.5, relevant), 3 (0.3, not), 0 (0.1, relevant).
    assert v["recall@1_matched"] == pytest.approx(0.5) and v["precision@1_matched"] == 1.0
    assert v["recall@2_matched"] == pytest.approx(0.5)
    assert v["precision@2_matched"] == pytest.approx(0.5)
    assert v["recall@3_matched"] == pytest.approx(1.0)


def test_dyn_ade_fde_by_hand():
    futures = torch.zeros(1, 2, 3, 6)
    selected = torch.tensor([[0, 1]])
    matched = torch.tensor([[1, -1]])  # slot 0 -> actor 1; slot 1 unmatched
    actor_future = torch.zeros(1, 2, 3, 6)
    actor_future[0, 1, :, 0] = torch.tensor([3.0, 6.0, 9.0])
    mask = torch.tensor([[[True, True, True], [True, False, True]]])
    errors = dynamics_errors(futures, selected, matched, actor_future, mask)
    names = ("dyn_ade_sum", "dyn_ade_n", "dyn_fde_sum", "dyn_fde_n")
    cols = {n: e.numpy() for n, e in zip(names, errors, strict=True)}
    cols |= {"sel_relevant": _NONE, "sel_hits@5": _NONE, "sel_top@5": _NONE}
    v = interface_health(cols, ks=(5,))
    assert v["dyn_ade"] == pytest.approx((3.0 + 9.0) / 2)
    assert v["dyn_fde"] == pytest.approx(9.0)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_worker(rank: int, port: int, out_path: str) -> None:
    os.environ.update({"MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port)})
    dist.init_process_group("gloo", rank=rank, world_size=2)
    pred, target, mask = _random(50)
    # Uneven shards: rank 0 gets 30 samples, rank 1 gets 20.
    sl = slice(0, 30) if rank == 0 else slice(30, 50)
    metrics = {"ade": ADE(), "fde": FDE(), "h": HorizonL2(6)}
    for m in metrics.values():
        m.update(pred[sl], target[sl], mask[sl])
    values = {k: m.compute() for k, m in metrics.items()}
    if rank == 0:
        torch.save(values, out_path)
    dist.barrier()
    dist.destroy_process_group()


def test_two_process_ddp_equals_one_process(tmp_path):
    out = tmp_path / "ddp.pt"
    mp.spawn(_ddp_worker, args=(_free_port(), str(out)), nprocs=2, join=True)
    got = torch.load(out)
    pred, target, mask = _random(50)
    for key, cls in (("ade", ADE), ("fde", FDE), ("h", lambda: HorizonL2(6))):
        m = cls()
        m.update(pred, target, mask)
        assert torch.allclose(got[key], m.compute(), equal_nan=True), key
