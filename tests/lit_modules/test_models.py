"""Models, matcher, selector and losses on synthetic batches."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from lit_modules.config import ConfigError, EncoderConfig, LossWeights, ModelConfig, PlannerConfig
from lit_modules.losses import compute_losses
from lit_modules.matching import greedy_match
from lit_modules.models import build_model, privileged_inputs
from lit_modules.presets import ALL, render

SMALL_ENC = EncoderConfig(backbone="mobilenetv3_small_050", image_size=(64, 48), views=4, history=2)
SMALL_PLAN = PlannerConfig(hidden=32, layers=1, heads=2, mlp_ratio=2.0, dropout=0.0, slot_layers=1)


def cfg_for(config_id: str, **kw) -> ModelConfig:
    m = render(config_id, "cpu")["model"]["config"]
    return ModelConfig(
        config_id=config_id,
        interface=m["interface"],
        encoder=SMALL_ENC,
        planner=SMALL_PLAN,
        losses=LossWeights(**m["losses"]),
        **kw,
    )


def batch(b: int = 3, a: int = 64, seed: int = 0, teacher: bool = False) -> dict:
    g = torch.Generator().manual_seed(seed)
    n_valid = [7, 0, 3][:b] + [5] * max(0, b - 3)
    mask = torch.zeros(b, a, dtype=torch.bool)
    for i, n in enumerate(n_valid):
        mask[i, :n] = True
    actors = torch.randn(b, a, 10, generator=g) * 5
    selected = torch.full((b, 5), -1, dtype=torch.int64)
    for i, n in enumerate(n_valid):
        selected[i, : min(5, n)] = torch.arange(min(5, n))
    out = {
        "inputs": {
            "images": torch.randint(0, 255, (b, 2, 4, 3, 48, 64), dtype=torch.uint8, generator=g),
            "ego": torch.tensor([[5.0, 0.3, 0.01]] * b),
            "command": torch.tensor([4, 1, 2][:b] + [3] * max(0, b - 3)),
            "target_point": torch.tensor([[20.0, 1.0]] * b),
        },
        "targets": {
            "waypoints": torch.cumsum(torch.full((b, 6, 2), 0.5), 1) * torch.tensor([5.0, 0.2]),
            "waypoint_mask": torch.ones(b, 6, dtype=torch.bool),
        },
        "sidecar": {
            "actors": actors,
            "actor_class": torch.randint(0, 3, (b, a), generator=g),
            "actor_mask": mask,
            "image_view": torch.randint(-1, 4, (b, a), generator=g),
            "image_box": torch.rand(b, a, 4, generator=g),
            "image_depth": torch.rand(b, a, generator=g) * 30,
            "relevance": torch.rand(b, a, generator=g) * 5,
            "relevant": torch.rand(b, a, generator=g) > 0.5,
            "selected": selected,
            "actor_future": torch.randn(b, a, 6, 6, generator=g),
            "actor_future_mask": torch.rand(b, a, 6, generator=g) > 0.3,
            "lights": torch.randn(b, 8, 8, generator=g),
            "light_mask": torch.rand(b, 8, generator=g) > 0.5,
            "route": torch.cumsum(torch.full((b, 10, 2), 5.0), 1) * torch.tensor([1.0, 0.1]),
            "route_mask": torch.arange(10).expand(b, 10)
            < torch.tensor([10, 4, 0][:b] + [10] * max(0, b - 3))[:, None],
            "route_scalars": torch.tensor([[12.0, 0.0, 50.0, 1.0]] * b),
        },
    }
    out["targets"]["waypoint_mask"][1, 4:] = False
    if teacher:
        out["teacher"] = {"teacher_waypoints": out["targets"]["waypoints"] + 0.3}
    return out


def run(model, b):
    priv = privileged_inputs(model.cfg, b["sidecar"]) if not model.cfg.deployable else {}
    return model.predict(b["inputs"], **priv)


@pytest.mark.parametrize("config_id", sorted(ALL))
def test_output_shapes_for_every_configuration(config_id):
    cfg = cfg_for(config_id)
    model = build_model(cfg).eval()
    b = batch()
    out = run(model, b)
    assert out["waypoints"].shape == (3, 6, 2) and torch.isfinite(out["waypoints"]).all()
    if cfg.interface == "student":
        assert out["slots"]["centre"].shape == (3, 16, 2)
        assert out["slots"]["class"].shape == (3, 16, 3) and out["slots"]["view"].shape == (
            3,
            16,
            4,
        )
        assert out["slots"]["box"].shape == (3, 16, 4) and out["slots"]["depth"].shape == (3, 16)
        assert out["scores"].shape == (3, 16) and out["selected"].shape == (3, 5)
        assert out["futures"].shape == (3, 5, 6, 6)
    if cfg.interface != "const_vel":
        terms = compute_losses(
            out, b if not cfg.losses.uses_teacher() else batch(teacher=True), cfg.losses
        )
        assert torch.isfinite(terms["total"])
        assert set(terms) - {"total"} == cfg.losses.active()


def test_student_configurations_have_identical_parameter_counts():
    counts = {
        cid: sum(p.numel() for p in build_model(cfg_for(cid)).parameters())
        for cid, row in ALL.items()
        if row.interface == "student"
    }
    assert len(counts) == 7 and len(set(counts.values())) == 1, counts


def _brute_force(pred, actors, mask):
    n, a = pred.shape[0], actors.shape[0]
    pairs = sorted(
        (float(torch.dist(pred[i].double(), actors[j].double())), i, j)
        for i in range(n)
        for j in range(a)
        if mask[j]
    )
    out, used_s, used_a = [-1] * n, set(), set()
    for _, i, j in pairs:
        if i not in used_s and j not in used_a:
            out[i] = j
            used_s.add(i)
            used_a.add(j)
    return out


def test_matcher_against_brute_force_and_deterministic():
    g = torch.Generator().manual_seed(3)
    for trial in range(60):
        b, n, a = (
            2,
            int(torch.randint(1, 7, (1,), generator=g)),
            int(torch.randint(1, 8, (1,), generator=g)),
        )
        if trial % 3 == 0:  # integer grids make exact ties
            pred = torch.randint(0, 3, (b, n, 2), generator=g).float()
            act = torch.randint(0, 3, (b, a, 2), generator=g).float()
        else:
            pred, act = torch.randn(b, n, 2, generator=g), torch.randn(b, a, 2, generator=g)
        mask = torch.rand(b, a, generator=g) > 0.3
        got = greedy_match(pred, act, mask)
        for i in range(b):
            assert got[i].tolist() == _brute_force(pred[i], act[i], mask[i]), (trial, i)
        assert torch.equal(greedy_match(pred, act, mask), got)


def test_matcher_ties_go_to_lower_indices():
    pred = torch.tensor([[[0.0, 0.0], [0.0, 0.0]]])
    act = torch.tensor([[[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]]])
    assert greedy_match(pred, act, torch.ones(1, 3, dtype=torch.bool)).tolist() == [[0, 1]]
    assert greedy_match(pred, act, torch.zeros(1, 3, dtype=torch.bool)).tolist() == [[-1, -1]]


def test_topk_uses_the_models_own_scores_in_training_and_inference():
    """The planner sees exactly the slots of the selector's own top K: the sidecar's
    selection never reaches it, in training or in inference."""
    torch.manual_seed(0)
    model = build_model(cfg_for("ru_sidecar"))
    b = batch()
    captured = {}
    hook = model.eta.register_forward_hook(lambda m, args, out: captured.update(z_dyn=out))
    from lit_modules.module import LadderModule

    module = LadderModule(cfg_for("ru_sidecar"))
    module.model = model
    seen = []
    planner = model.planner.register_forward_hook(lambda m, a, out: seen.append(out[0].detach()))
    for mode in (True, False):
        model.train(mode)
        other = {**b, "sidecar": {**b["sidecar"], "selected": b["sidecar"]["selected"].flip(1)}}
        losses = []
        for bb in (b, other):
            torch.manual_seed(1)
            losses.append(module.training_step(bb, 0).detach())
        # Training on another sidecar selection: same planner output, same loss.
        assert torch.equal(seen[-2], seen[-1]) and torch.equal(losses[0], losses[1])
        # The η tokens are the embedded (slot, future) pairs of the top-K slots by score.
        model.eval()
        with torch.no_grad():
            enc = model.encoder(b["inputs"]["images"])
            q = model.rho(b["inputs"]["ego"], b["inputs"]["command"], b["inputs"]["target_point"])
            o = model.slot_decoder(
                model.slot_queries[None].expand(q.shape[0], -1, -1) + q[:, None], enc
            )
            top = model.selector(torch.cat([o, q[:, None].expand(-1, o.shape[1], -1)], -1)).squeeze(
                -1
            )
            top = top.topk(5, dim=1).indices
            o_k = o.gather(1, top[..., None].expand(-1, -1, o.shape[-1]))
            fut = model.dynamics(torch.cat([o_k, q[:, None].expand(-1, 5, -1)], -1))
            expected = model.eta(torch.cat([o_k, fut], -1))
            model(**b["inputs"])
        assert torch.allclose(captured["z_dyn"], expected, atol=1e-6)
    hook.remove()
    planner.remove()


def test_gradients_reach_the_encoder_through_the_selected_slots():
    model = build_model(cfg_for("wp_student")).train()
    captured = {}

    def keep(_module, _inputs, output):
        output.retain_grad()
        captured["o"] = output

    model.slot_decoder.register_forward_hook(keep)
    out = run(model, batch())
    out["waypoints"].sum().backward()
    g = captured["o"].grad.abs().sum(-1)  # [B, N]
    sel = torch.zeros_like(g, dtype=torch.bool).scatter_(1, out["selected"], True)
    assert (g[sel] > 0).all() and (g[~sel] == 0).all()
    enc_grads = [p.grad for p in model.encoder.backbone.parameters() if p.grad is not None]
    assert enc_grads and any(gr.abs().sum() > 0 for gr in enc_grads)


@pytest.mark.parametrize("config_id", ["plain_wp", "wp_student", "ego_status", "const_vel"])
def test_deployable_models_refuse_sidecar_keys(config_id):
    model = build_model(cfg_for(config_id))
    b = batch()
    with pytest.raises(TypeError):
        model(**b["inputs"], actors=b["sidecar"]["actors"])
    with pytest.raises(TypeError):
        model.predict({**b["inputs"], "actors": b["sidecar"]["actors"]})
    with pytest.raises(TypeError):
        model.predict(b["inputs"], actors=b["sidecar"]["actors"])


@pytest.mark.parametrize("config_id", ["plain_wp", "wp_student", "ru_sidecar"])
def test_a_few_steps_drive_the_waypoint_loss_down(config_id):
    torch.manual_seed(0)
    cfg = cfg_for(config_id)
    model = build_model(cfg).train()
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3)
    b = batch(b=4)
    losses = []
    for _ in range(40):
        out = run(model, b)
        terms = compute_losses(out, b, cfg.losses)
        opt.zero_grad()
        terms["total"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        losses.append(float(terms["wp"].detach()))
    assert losses[-1] < 0.3 * losses[0], losses[::8]


def test_config_errors_at_build_time():
    with pytest.raises(ConfigError, match="plain interface has no λ_obj"):
        ModelConfig(config_id="x", interface="plain", losses=LossWeights(obj=1.0))
    with pytest.raises(ConfigError, match="unknown interface"):
        ModelConfig(interface="nope")
    with pytest.raises(ConfigError, match="no waypoint loss"):
        ModelConfig(interface="student", losses=LossWeights(wp=0.0))
    with pytest.raises(ConfigError, match="timm has no backbone"):
        build_model(
            replace(cfg_for("plain_wp"), encoder=replace(SMALL_ENC, backbone="no_such_net"))
        )
    with pytest.raises(ConfigError, match="do not exist"):
        build_model(
            replace(cfg_for("plain_wp"), encoder=replace(SMALL_ENC, pretrained_path="/nowhere.pth"))
        )


def test_local_pretrained_weights_load(tmp_path):
    cfg = cfg_for("plain_wp")
    model = build_model(cfg)
    path = tmp_path / "backbone.pth"
    torch.save(model.encoder.backbone.state_dict(), path)
    other = build_model(replace(cfg, encoder=replace(SMALL_ENC, pretrained_path=str(path))))
    for (k, v), (_, w) in zip(
        model.encoder.backbone.state_dict().items(),
        other.encoder.backbone.state_dict().items(),
        strict=True,
    ):
        assert torch.equal(v, w), k


def test_oracle_uses_the_sidecar_selection():
    model = build_model(cfg_for("oracle_selected")).eval()
    b = batch()
    out1 = run(model, b)
    b2 = batch()
    # Changing an actor the sidecar did not select leaves the oracle's prediction unchanged.
    b2["sidecar"]["actors"][0, 6] += 100.0
    assert torch.allclose(out1["waypoints"], run(model, b2)["waypoints"])
    b2["sidecar"]["actors"][0, 0] += 100.0
    assert not torch.allclose(out1["waypoints"], run(model, b2)["waypoints"])


@pytest.mark.parametrize("config_id", ["sim_state", "sim_state_dyn", "sim_state_ru"])
def test_the_route_ahead_reaches_sim_state_but_not_the_road_users_only_row(config_id):
    """``sim_state`` (and its dynamics diagnostic) read the route ahead; ``sim_state_ru``,
    the paper's road-users-only definition, neither takes nor reads it."""
    model = build_model(cfg_for(config_id)).eval()
    takes = "route" in model.cfg.capabilities.privileged_keys
    assert takes == (config_id != "sim_state_ru")
    b = batch()
    out = run(model, b)["waypoints"]
    for key, change in (
        ("route", lambda x: x * torch.tensor([1.0, -3.0])),
        ("route_scalars", lambda x: x * 0.5),
    ):
        b2 = batch()
        b2["sidecar"][key] = change(b2["sidecar"][key])
        changed = ~torch.isclose(out, run(model, b2)["waypoints"]).flatten(1).all(1)
        # Sample 2 has no valid route point: its (zeroed) points do not matter.
        expected = [takes, takes, takes and key == "route_scalars"]
        assert changed.tolist() == expected, key
    if takes:
        # The route is one token that is never padded, beside the actor and light tokens.
        assert model.route_token(
            b["sidecar"]["route"], b["sidecar"]["route_mask"], b["sidecar"]["route_scalars"]
        ).shape == (3, 1, 32)


def test_losses_by_hand_with_a_partial_mask():
    """L_wp and L_fwd on a hand case: two samples, three horizons, one step masked."""
    from lit_modules.config import LossWeights
    from lit_modules.losses import horizon_weights

    pred = torch.tensor(
        [[[0.0, 0.0], [1.0, 0.0], [2.0, 2.0]], [[0.0, 0.0], [0.0, 0.0], [5.0, 0.0]]]
    )
    target = torch.tensor(
        [[[0.5, 0.0], [1.0, 0.0], [2.0, 0.0]], [[0.0, 0.0], [9.0, 9.0], [3.0, 0.0]]]
    )
    mask = torch.tensor([[True, True, True], [True, False, True]])
    # SmoothL1 (beta 1) per coordinate, averaged over x and y: |d| < 1 -> d²/2, else |d| - 1/2.
    per = torch.tensor([[0.125 / 2, 0.0, 1.5 / 2], [0.0, 0.0, 1.5 / 2]])
    wp = (per * mask).sum() / mask.sum()  # 5 valid steps
    w = horizon_weights(3)
    assert w.tolist() == pytest.approx([0.5, 1.0, 1.5])  # t / mean(t)
    fwd = (per * mask * w).sum() / mask.sum()
    assert float(wp) == pytest.approx((0.0625 + 0.75 + 0.75) / 5)
    assert float(fwd) == pytest.approx((0.0625 * 0.5 + 0.75 * 1.5 + 0.75 * 1.5) / 5)
    out = {"waypoints": pred}
    b = {"targets": {"waypoints": target, "waypoint_mask": mask}}
    terms = compute_losses(out, b, LossWeights(wp=1.0, fwd=0.5))
    assert float(terms["wp"]) == pytest.approx(float(wp))
    assert float(terms["fwd"]) == pytest.approx(float(fwd))
    assert float(terms["total"]) == pytest.approx(float(wp) + 0.5 * float(fwd))


def test_teacher_terms_by_hand():
    from lit_modules.config import LossWeights

    pred = torch.zeros(1, 2, 2)
    teacher = torch.tensor([[[0.5, 0.0], [3.0, 0.0]]])
    b = {
        "targets": {"waypoints": pred.clone(), "waypoint_mask": torch.ones(1, 2, dtype=torch.bool)},
        "teacher": {"teacher_waypoints": teacher},
    }
    terms = compute_losses({"waypoints": pred}, b, LossWeights(wp=1.0, wpd=0.05, final=0.05))
    # SmoothL1 against the teacher: step 1 (0.125 + 0) / 2, step 2 (2.5 + 0) / 2.
    assert float(terms["wp"]) == pytest.approx(0.0)
    assert float(terms["wpd"]) == pytest.approx((0.0625 + 1.25) / 2)
    assert float(terms["final"]) == pytest.approx(1.25)
    assert float(terms["total"]) == pytest.approx(0.05 * (0.0625 + 1.25) / 2 + 0.05 * 1.25)


def test_teacher_alignment_loss_by_hand():
    """Every teacher term on two samples of two steps, and only the terms whose λ is on."""
    from lit_modules.config import LossWeights
    from lit_modules.losses import teacher_alignment_loss

    wp = torch.zeros(2, 2, 2)
    teacher = torch.tensor([[[0.5, 0.0], [3.0, 0.0]], [[0.0, 0.0], [0.0, -2.0]]])
    # SmoothL1 per step, averaged over x and y: sample 0 0.125 / 2 and 2.5 / 2, sample 1
    # 0 and 1.5 / 2.
    terms = teacher_alignment_loss(wp, teacher, LossWeights(wpd=0.05, final=0.05, fwdT=0.1))
    assert set(terms) == {"wpd", "final", "fwdT"}
    assert float(terms["wpd"]) == pytest.approx((0.0625 + 1.25 + 0.0 + 0.75) / 4)
    assert float(terms["final"]) == pytest.approx((1.25 + 0.75) / 2)
    # Horizon weights t / mean(t) for T = 2: 2/3 and 4/3.
    fwd_t = (0.0625 * 2 / 3 + 1.25 * 4 / 3 + 0.0 + 0.75 * 4 / 3) / 4
    assert float(terms["fwdT"]) == pytest.approx(fwd_t)
    assert set(teacher_alignment_loss(wp, teacher, LossWeights(final=0.05))) == {"final"}


def test_scaled_sidecar_terms_are_in_head_units():
    from lit_modules.losses import attribute_loss, dynamics_loss

    slots = {
        "centre": torch.tensor([[[10.0, 0.0]]]),
        "size": torch.tensor([[[4.0, 2.0, 1.5]]]),
        "heading": torch.tensor([[[0.0, 1.0]]]),
        "velocity": torch.tensor([[[5.0, 0.0]]]),
        "depth": torch.tensor([[0.0]]),
    }
    actors = torch.zeros(1, 1, 10)
    actors[0, 0, :2] = torch.tensor([0.0, 0.0])  # centre off by (10, 0): L1 = 5 m per coordinate
    actors[0, 0, 2:4] = torch.tensor([0.0, 1.0])
    actors[0, 0, 4:7] = torch.tensor([4.0, 2.0, 1.5])
    sidecar = {"actors": actors, "image_view": torch.tensor([[-1]])}
    matched = torch.tensor([[0]])
    metres = attribute_loss(slots, sidecar, matched)
    scaled = attribute_loss(slots, sidecar, matched, scaled=True)
    # centre L1 5 m (20 m units: 0.25), velocity L1 2.5 m/s (5 m/s units: 0.5).
    assert float(metres) == pytest.approx(5.0 + 2.5)
    assert float(scaled) == pytest.approx(0.25 + 0.5)
    futures = torch.zeros(1, 1, 6, 6)
    truth = {
        "actor_future": torch.full((1, 1, 6, 6), 2.0),
        "actor_future_mask": torch.ones(1, 1, 6, dtype=torch.bool),
    }
    # x, y off by 2 m (0.1 units), sin, cos by 2, vx, vy by 2 m/s (0.4 units): mean of the six.
    assert float(dynamics_loss(futures, torch.tensor([[0]]), truth, matched)) == pytest.approx(2.0)
    scaled_dyn = dynamics_loss(futures, torch.tensor([[0]]), truth, matched, scaled=True)
    assert float(scaled_dyn) == pytest.approx((0.1 * 2 + 2.0 * 2 + 0.4 * 2) / 6)


def test_history_without_gradient_encodes_the_same_tokens_and_trains_on_the_newest_frame():
    from lit_modules.encoder import ImageEncoder

    torch.manual_seed(0)
    full = ImageEncoder(EncoderConfig(image_size=(64, 48), history=3), 16)
    newest_only = ImageEncoder(
        EncoderConfig(image_size=(64, 48), history=3, history_grad=False), 16
    )
    newest_only.load_state_dict(full.state_dict())
    images = torch.randint(0, 255, (2, 3, 4, 3, 48, 64), dtype=torch.uint8)
    full.eval(), newest_only.eval()  # same BatchNorm statistics for both passes
    # Equal up to rounding: the two paths batch the frames differently, and one thread's
    # convolution kernels round differently by batch size (1.5e-8 here, tokens ~0.16).
    torch.testing.assert_close(full(images), newest_only(images), rtol=1e-6, atol=1e-7)
    # The older frames' tokens carry no gradient to the backbone; the newest frame's do.
    newest_only.train()
    tokens = newest_only(images).view(2, 3, -1, 16)
    tokens[:, :2].sum().backward(retain_graph=True)
    stem = newest_only.backbone.conv_stem.weight
    assert stem.grad is None or not stem.grad.any()
    tokens[:, 2].sum().backward()
    assert stem.grad.abs().sum() > 0


def test_frozen_stages_get_no_gradient_and_keep_their_batchnorm_statistics():
    from lit_modules.encoder import ImageEncoder

    torch.manual_seed(0)
    enc = ImageEncoder(EncoderConfig(image_size=(64, 48), history=2, frozen_stages=2), 16)
    stem, later = enc.backbone.conv_stem.weight, enc.backbone.blocks[-1][0]
    frozen_bn = enc.backbone.bn1
    before = frozen_bn.running_mean.clone()
    enc.train()
    assert not frozen_bn.training and enc.backbone.blocks[-1].training
    images = torch.randint(0, 255, (2, 2, 4, 3, 48, 64), dtype=torch.uint8)
    enc(images).sum().backward()
    assert stem.grad is None and not stem.requires_grad
    assert all(p.grad is not None for p in later.parameters())
    assert torch.equal(frozen_bn.running_mean, before)
    # The boundary is timm's second feature stage (blocks.0 of MobileNetV3): its parameters
    # are frozen, those of the next block are not.
    assert not any(p.requires_grad for p in enc.backbone.blocks[0].parameters())
    assert all(p.requires_grad for p in enc.backbone.blocks[1].parameters())
    with pytest.raises(ConfigError, match="frozen_stages"):
        ImageEncoder(EncoderConfig(image_size=(64, 48), frozen_stages=9), 16)
