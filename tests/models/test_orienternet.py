"""The OrienterNet-style learned matcher: output contract, its pose volume, the NLL, overfitting a batch."""

import math

import pytest
import torch
from model_batches import load_config, make_batch

from holo.config import grids
from holo.models import build_loss, build_model
from holo.models.orienternet import peak_probability
from holo.models.pose_volume import PoseVolume, volume_nll

#: A small search range keeps the volume (and these tests) cheap.
SMALL = {"data.noise_m": 10.0, "data.noise_deg": 10.0}


def _config(**overrides):
    from omegaconf import OmegaConf

    cfg = load_config("orienternet_synth_oracle.yaml")
    OmegaConf.set_struct(cfg, False)
    for k, v in {**SMALL, **overrides}.items():
        OmegaConf.update(cfg, k, v)
    return cfg


def test_outputs_log_volume_and_nll():
    cfg = _config()
    model = build_model(cfg).eval()
    batch = make_batch(cfg, batch=2)
    with torch.no_grad():
        out = model(batch)
    lv = out["log_volume"]
    assert lv.shape == (2, *model.volume.volume_shape)
    torch.testing.assert_close(lv.exp().flatten(1).sum(1), torch.ones(2))  # a distribution per sample
    assert len(out["pose_tile"]) == 1 and out["pose_tile"][0].shape == (2, 3)
    assert ((0 <= out["confidence"]) & (out["confidence"] <= 1)).all()
    total, terms = build_loss(cfg)(out, batch)
    torch.testing.assert_close(terms["pose"], 100.0 * out["nll"])
    assert torch.isfinite(total)


def test_cell_of_is_the_candidate_refine_returns():
    """A volume peaked at one candidate: ``refine`` reads that pose, ``cell_of`` maps it back to the cell
    (also across the ±pi wrap of yaw), and the NLL of that cell is -log p."""
    cfg = _config()
    bev, map_grid = grids(cfg)
    vol = PoseVolume(bev, map_grid, 10.0, 10.0, yaw_step_deg=2.0)
    n_yaw, ns, _ = vol.volume_shape
    score = vol.mask(torch.zeros(1, n_yaw, ns, ns))
    k, i, j = 3, ns // 2 + 4, ns // 2 - 7
    score[0, k, i, j] = 50.0
    pose, _, _ = vol.refine(score)
    idx, inside = vol.cell_of(pose)
    assert inside.all() and int(idx) == (k * ns + i) * ns + j
    assert abs(float(pose[0, 2]) - float(vol.yaws[k])) < 1e-6
    wrapped = pose.clone()
    wrapped[0, 2] += 2 * math.pi
    assert int(vol.cell_of(wrapped)[0]) == int(idx)
    lv = torch.log_softmax(score.flatten(1), 1).view_as(score)
    torch.testing.assert_close(volume_nll(lv, vol, pose), -lv[0, k, i, j])
    far = pose.clone()
    far[0, 0] += 40.0  # outside the searched disk: left out of the loss, not -inf
    assert not bool(vol.cell_of(far)[1]) and float(volume_nll(lv, vol, far)) == 0.0
    assert float(peak_probability(lv, 3)) > 0.99


@pytest.mark.slow
def test_orienternet_overfits_one_batch_in_eval_mode():
    """Trained on one batch, the matcher must localize it in eval mode to < 1 m and < 1° (its yaw step
    is 2°: the refinement must interpolate between candidates)."""
    torch.manual_seed(0)
    cfg = _config()
    model, loss = build_model(cfg), build_loss(cfg)
    batch = make_batch(cfg, batch=2, exact_warp=True)
    steps = 300
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    errors = (math.inf, math.inf)
    for step in range(1, steps + 1):
        model.train()
        total, _ = loss(model(batch), batch)
        opt.zero_grad()
        total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), float(cfg.train.grad_clip))
        opt.step()
        sched.step()
        if step % 20 == 0:
            model.eval()
            with torch.no_grad():
                pose, gt = model(batch)["pose_tile"][-1].double(), batch["pose_gt_tile"].double()
            yaw = torch.remainder(pose[:, 2] - gt[:, 2] + math.pi, 2 * math.pi) - math.pi
            errors = (
                float((pose[:, :2] - gt[:, :2]).norm(dim=-1).max()),
                math.degrees(float(yaw.abs().max())),
            )
            if errors[0] < 1.0 and errors[1] < 1.0:
                break
    assert errors[0] < 1.0 and errors[1] < 1.0, (
        f"eval-mode errors {errors[0]:.2f} m, {errors[1]:.2f}° after {step} steps"
    )
