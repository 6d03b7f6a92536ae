import math
from pathlib import Path

import pytest
import torch
from efficientnet_pytorch import EfficientNet
from model_batches import CONFIGS, load_config, make_batch

from holo import config as holo_config
from holo.config import grids, map_classes
from holo.errors import InputError
from holo.geometry import dlt
from holo.models import build_loss, build_model

ALL_CONFIGS = sorted(str(p.relative_to(CONFIGS)) for p in CONFIGS.rglob("*.yaml"))
#: A small HOLO-CA on the CPU grids, two warped iterations.
CA_SMALL = {
    "model.name": "holo_ca",
    "model.ca": {"patch": 4, "embed_dim": 32, "token_dim": 16, "layers": 1, "heads": 2, "warp": True},
    "model.estimator.iterations": 2,
}
#: Non-square, cross-resolution grids: BEV 128 x 64 px at 0.5 m/px, map 96 x 128 px at 1 m/px.
NON_SQUARE = {
    "grid.bev": {"height_m": 64.0, "width_m": 32.0, "mpp": 0.5},
    "grid.map": {"height_m": 96.0, "width_m": 128.0, "mpp": 1.0},
}


def n_outputs(cfg) -> int:
    """Estimates a forward pass returns: every iteration, or after a coarse stage its refinements (0:
    the search's estimate alone)."""
    coarse = cfg.model.get("coarse") or {}
    if coarse.get("enabled") and coarse.get("refine_iterations") is not None:
        return max(int(coarse.refine_iterations), 1)
    return int(cfg.model.estimator.iterations)


def check_outputs(cfg, out, b: int) -> None:
    bev, map_grid = grids(cfg)
    n = n_outputs(cfg)
    for key, shape in (
        ("pose_tile", (b, 3)),
        ("homography", (b, 3, 3)),
        ("corners", (b, 4, 2)),
        ("valid", (b,)),
    ):
        assert len(out[key]) == n and all(t.shape == shape for t in out[key]), key
        assert all(torch.isfinite(t).all() for t in out[key] if t.is_floating_point()), key
    c = len(map_classes(cfg))
    assert out["bev_logits"].shape == (b, c, bev.height, bev.width)
    assert out["map_logits"].shape == (b, c, map_grid.height, map_grid.width)


@pytest.mark.parametrize("name", ALL_CONFIGS)
def test_every_config_builds_and_follows_the_output_contract(name):
    cfg = load_config(name)
    model = build_model(cfg).eval()
    batch = make_batch(cfg, batch=1)
    with torch.no_grad():
        out = model(batch)
    check_outputs(cfg, out, 1)
    total, terms = build_loss(cfg)(out, batch)
    assert torch.isfinite(total) and f"pos_err_m/{n_outputs(cfg) - 1}" in terms


def test_paper_config_has_the_paper_sizes():
    cfg = load_config("holo_nuscenes.yaml")
    bev, map_grid = grids(cfg)
    assert (bev.height, bev.width, bev.mpp, map_grid.height, map_grid.width, map_grid.mpp) == (
        256,
        256,
        0.25,
        256,
        256,
        0.5,
    )
    assert list(cfg.data.image_size) == [128, 352] and cfg.model.estimator.iterations == 6
    assert (
        list(cfg.model.lift.depth) == [4.0, 27.0, 1.0] and cfg.model.image_backbone.name == "efficientnet-b0"
    )
    t = cfg.train
    assert (t.batch_size, t.lr, t.weight_decay, t.pct_start, t.grad_clip, t.steps) == (
        16,
        3.5e-4,
        5e-4,
        0.05,
        1.0,
        180000,
    )


@pytest.mark.parametrize("bev_input", ["camera", "oracle"])
@pytest.mark.parametrize("variant", ["holo", "pose", "ca"])
def test_non_square_cross_resolution_grids(bev_input, variant):
    extra = {"pose": {"model.estimator.head": "pose"}, "ca": CA_SMALL, "holo": {}}[variant]
    cfg = load_config("holo_synth_cpu.yaml", **NON_SQUARE, **extra, **{"model.bev_input": bev_input})
    model = build_model(cfg)
    out = model(make_batch(cfg, batch=2))
    check_outputs(cfg, out, 2)


@pytest.mark.parametrize(
    "name,extra",
    [
        ("holo_synth_cpu.yaml", {}),
        ("holo_synth_oracle.yaml", {"model.estimator.head": "pose", "model.estimator.iterations": 2}),
        ("holo_synth_oracle.yaml", CA_SMALL),
    ],
)
def test_every_parameter_gets_a_finite_gradient(name, extra):
    cfg = load_config(name, **extra)
    model = build_model(cfg)
    batch = make_batch(cfg, batch=2)
    total, _ = build_loss(cfg)(model(batch), batch)
    total.backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None]
    assert not missing
    assert all(torch.isfinite(p.grad).all() for p in model.parameters())


@pytest.mark.parametrize("extra", [{}, CA_SMALL])
def test_bf16_autocast_keeps_the_dlt_and_poses_in_float32(extra):
    # half NON_SQUARE's resolution: bf16 convolutions take the slow reference kernel on most CPUs
    coarse = {
        "grid.bev": {**NON_SQUARE["grid.bev"], "mpp": 1.0},
        "grid.map": {**NON_SQUARE["grid.map"], "mpp": 2.0},
    }
    cfg = load_config("holo_synth_oracle.yaml", **coarse, **extra)
    model = build_model(cfg)
    batch = make_batch(cfg, batch=2)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = model(batch)
        total, _ = build_loss(cfg)(out, batch)
    assert out["bev_logits"].dtype == torch.bfloat16  # the networks did run in bf16
    bev, _ = grids(cfg)
    for h, corners, pose in zip(out["homography"], out["corners"], out["pose_tile"], strict=True):
        assert h.dtype == corners.dtype == pose.dtype == torch.float32
        ref = dlt(bev.corners_px().expand_as(corners), corners.detach()).h
        torch.testing.assert_close(
            h.detach() / h.detach()[:, 2:, 2:], ref / ref[:, 2:, 2:], atol=1e-4, rtol=1e-4
        )
    total.backward()
    assert torch.isfinite(total)


def test_backbone_weights_come_from_the_file_named_in_the_config(tmp_path: Path):
    ref = EfficientNet.from_name("efficientnet-b0")
    torch.save(ref.state_dict(), tmp_path / "b0.pth")
    cfg = load_config("holo_synth_cpu.yaml", **{"model.image_backbone.weights": str(tmp_path / "b0.pth")})
    model = build_model(cfg)
    torch.testing.assert_close(model.bev.backbone.net._conv_stem.weight, ref._conv_stem.weight)


def test_config_and_batch_errors_name_the_field():
    with pytest.raises(InputError, match=r"model\.name"):
        build_model(load_config("holo_synth_oracle.yaml", **{"model.name": "lightglue"}))
    with pytest.raises(InputError, match=r"model\.feature_dim"):
        holo_config.load_config(CONFIGS / "holo_synth_oracle.yaml", ["model.feature_dim=null"])
    with pytest.raises(InputError, match=r"grid\.bev"):
        build_model(load_config("holo_synth_oracle.yaml", **{"grid.bev.mpp": 0.3}))
    with pytest.raises(InputError, match="head"):
        build_model(load_config("holo_synth_oracle.yaml", **{"model.estimator.head": "mlp"}))
    cfg = load_config("holo_synth_oracle.yaml")
    model = build_model(cfg)
    batch = make_batch(cfg, batch=1)
    batch["map"] = batch["map"][..., :64]
    with pytest.raises(InputError, match=r"batch\['map'\]"):
        model(batch)
    cfg = load_config("holo_synth_cpu.yaml")
    batch = make_batch(cfg, batch=1)
    batch["images"] = batch["images"][..., :128]
    with pytest.raises(InputError, match=r"batch\['images'\] must be \[B, N, 3, 64, 176\]"):
        build_model(cfg)(batch)


def eval_errors(model, batch) -> tuple[float, float]:
    """Worst final-iteration position (m) and yaw (°) error of a batch, in eval mode."""
    model.eval()
    with torch.no_grad():
        pose = model(batch)["pose_tile"][-1]
    model.train()
    gt = batch["pose_gt_tile"]
    yaw = torch.remainder(pose[:, 2] - gt[:, 2] + math.pi, 2 * math.pi) - math.pi
    return float((pose[:, :2] - gt[:, :2]).norm(dim=-1).max()), math.degrees(float(yaw.abs().max()))


@pytest.mark.slow
def test_oracle_config_overfits_one_batch_in_eval_mode():
    """Training on one batch (BEV target = the map warped by H_gt) must localize that batch in eval mode
    to < 1 m and < 1°. A falling loss is not enough: the BCE terms alone satisfy it, and batch-norm
    statistics shared by BEV and map features once made eval mode 7.7 m off where train mode was 1.3 m."""
    torch.manual_seed(0)
    cfg = load_config("holo_synth_oracle.yaml")
    model, loss = build_model(cfg), build_loss(cfg)
    batch = make_batch(cfg, batch=2, exact_warp=True)
    steps = 400
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    errors = (math.inf, math.inf)
    for step in range(1, steps + 1):
        total, _ = loss(model(batch), batch)
        opt.zero_grad()
        total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), float(cfg.train.grad_clip))
        opt.step()
        sched.step()
        if step % 20 == 0:
            errors = eval_errors(model, batch)
            if errors[0] < 1.0 and errors[1] < 1.0:
                break
    assert errors[0] < 1.0 and errors[1] < 1.0, (
        f"eval-mode errors {errors[0]:.2f} m, {errors[1]:.2f}° after {step} steps"
    )


def test_iterations_start_from_the_coarse_estimate():
    """With ``init_pose`` the first iteration refines that estimate, not the prior: a head that predicts
    no displacement returns it unchanged."""
    cfg = load_config("holo_synth_oracle.yaml")
    model = build_model(cfg).eval()
    last = model.estimator.head.decoder.net[-1]
    torch.nn.init.zeros_(last.weight)
    torch.nn.init.zeros_(last.bias)
    batch = make_batch(cfg, batch=2)
    init = torch.tensor([[5.0, -3.0, 0.2], [-10.0, 7.0, -0.4]])
    with torch.no_grad():
        phi_bev, _ = model.bev(batch)
        phi_map, _ = model.map_encoder(batch["map"])
        out = model.estimator(phi_bev, phi_map, init_pose=init)
        prior = model.estimator(phi_bev, phi_map)
    for pose in out["pose_tile"]:
        torch.testing.assert_close(pose, init, atol=1e-4, rtol=0)
    torch.testing.assert_close(prior["pose_tile"][-1], torch.zeros(2, 3), atol=1e-4, rtol=0)


def test_coarse_to_fine_finds_the_pose_before_the_iterations():
    """Oracle BEV = the map warped by the true pose: the coarse stage alone is within 1.5 m and 1.5°."""
    cfg = load_config("holo_synth_oracle.yaml", **{"model.coarse.enabled": True})
    model = build_model(cfg).eval()
    assert model.coarse is not None
    batch = make_batch(cfg, batch=2, exact_warp=True)
    with torch.no_grad():
        out = model(batch)
    err = (out["coarse_pose_tile"][:, :2] - batch["pose_gt_tile"][:, :2]).norm(dim=-1)
    yaw = (out["coarse_pose_tile"][:, 2] - batch["pose_gt_tile"][:, 2]).abs()
    assert (err < 1.5).all() and (yaw < math.radians(1.5)).all(), (err, yaw)
    assert len(out["pose_tile"]) == int(cfg.model.estimator.iterations)


def test_coarse_stage_with_no_refinement_returns_the_search_estimate():
    cfg = load_config(
        "holo_synth_oracle.yaml", **{"model.coarse.enabled": True, "model.coarse.refine_iterations": 0}
    )
    model = build_model(cfg).eval()
    batch = make_batch(cfg, batch=2, exact_warp=True)
    with torch.no_grad():
        out = model(batch)
    assert len(out["pose_tile"]) == 1
    torch.testing.assert_close(out["pose_tile"][0], out["coarse_pose_tile"])
    cfg2 = load_config(
        "holo_synth_oracle.yaml", **{"model.coarse.enabled": True, "model.coarse.refine_iterations": 2}
    )
    with torch.no_grad():
        assert len(build_model(cfg2).eval()(batch)["pose_tile"]) == 2
    with pytest.raises(InputError, match="refine_iterations"):
        build_model(
            load_config(
                "holo_synth_oracle.yaml",
                **{"model.coarse.enabled": True, "model.coarse.refine_iterations": 9},
            )
        )


def test_a_refinement_weighing_the_search_heavily_keeps_its_estimate():
    """HOLO's iterations after the search with the search's LLR added to their candidate logits: an
    untrained readout alone drifts off the search's estimate, with the search weighed heavily it stays
    within the finest candidate step of it; a weight needs the search readout."""
    base = {
        "model.coarse.enabled": True,
        "model.coarse.refine_iterations": 2,
        "model.estimator.readout": "search",
    }
    cfg = load_config("holo_synth_oracle.yaml", **base)
    batch = make_batch(cfg, batch=2, exact_warp=True)
    torch.manual_seed(0)
    alone = build_model(cfg).eval()
    weighed = build_model(
        load_config("holo_synth_oracle.yaml", **base, **{"model.coarse.refine_search_weight": 100.0})
    )
    weighed.load_state_dict(alone.state_dict())
    weighed.eval()
    with torch.no_grad():
        out_alone, out_weighed = alone(batch), weighed(batch)
    torch.testing.assert_close(out_alone["coarse_pose_tile"], out_weighed["coarse_pose_tile"])
    coarse = out_weighed["coarse_pose_tile"]
    drift_alone = (out_alone["pose_tile"][-1][:, :2] - coarse[:, :2]).norm(dim=-1)
    drift_weighed = (out_weighed["pose_tile"][-1][:, :2] - coarse[:, :2]).norm(dim=-1)
    assert (drift_weighed < 0.6).all() and (drift_alone > drift_weighed).all(), (drift_alone, drift_weighed)
    with pytest.raises(InputError, match="refine_search_weight"):
        build_model(
            load_config(
                "holo_synth_oracle.yaml",
                **{**base, "model.estimator.readout": "regression"},
                **{"model.coarse.refine_search_weight": 1.0},
            )
        )
