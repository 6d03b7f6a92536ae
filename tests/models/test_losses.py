import math

import pytest
import torch
import torch.nn.functional as F
from model_batches import load_config

from holo.errors import InputError
from holo.models import HoloLoss, build_loss


def outputs(poses: list[torch.Tensor], b: int = 2) -> dict:
    return {
        "pose_tile": poses,
        "bev_logits": torch.randn(b, 2, 8, 6),
        "map_logits": torch.randn(b, 2, 10, 12),
    }


def targets(gt: torch.Tensor, b: int = 2) -> dict:
    return {
        "pose_gt_tile": gt,
        "bev_target": (torch.rand(b, 2, 8, 6) > 0.7).float(),
        "map_target": (torch.rand(b, 2, 10, 12) > 0.7).float(),
    }


def test_semantic_term_is_weighted_bce_with_pos_weight_and_perfect_poses_cost_nothing():
    gt = torch.tensor([[1.0, 2.0, 0.3], [-4.0, 0.5, -1.0]])
    out, batch = outputs([gt.clone(), gt.clone()]), targets(gt)
    total, terms = HoloLoss(lambda_sem=1000.0, pos_weight=2.13)(out, batch)
    pw = torch.tensor(2.13)
    bce = F.binary_cross_entropy_with_logits(out["bev_logits"], batch["bev_target"], pos_weight=pw)
    bce += F.binary_cross_entropy_with_logits(out["map_logits"], batch["map_target"], pos_weight=pw)
    torch.testing.assert_close(total, 1000.0 * bce)
    assert terms["pose"] == 0 and terms["pos_err_m/1"] == 0


def test_pose_terms_are_gamma_weighted_l2_squared_and_wrapped_l1():
    gt = torch.tensor([[0.0, 0.0, math.pi - 0.01]])
    first = torch.tensor([[3.0, 4.0, -math.pi + 0.01]])  # 5 m off, 0.02 rad across the wrap
    last = torch.tensor([[0.0, 1.0, math.pi - 0.01]])  # 1 m off, exact yaw
    loss = HoloLoss(lambda_sem=0.0, lambda_trans=1.0, lambda_ori=10.0, gamma=0.85)
    _, terms = loss(outputs([first, last], 1), targets(gt, 1))
    torch.testing.assert_close(
        terms["pose"], torch.tensor(0.85 * (25.0 + 10 * 0.02) + 1.0 * 1.0), atol=1e-4, rtol=0
    )
    torch.testing.assert_close(terms["yaw_err_deg/0"], torch.tensor(math.degrees(0.02)), atol=1e-3, rtol=0)
    torch.testing.assert_close(terms["pos_err_m/0"], torch.tensor(5.0))
    _, terms = HoloLoss(lambda_sem=0.0, translation_norm="euclidean")(outputs([first], 1), targets(gt, 1))
    torch.testing.assert_close(terms["pose"], torch.tensor(5.0 + 10 * 0.02), atol=1e-4, rtol=0)


def test_loss_gradients_reach_the_poses():
    gt = torch.zeros(2, 3)
    pose = torch.tensor([[1.0, -2.0, 0.1], [0.5, 0.5, -0.2]], requires_grad=True)
    total, _ = HoloLoss()(outputs([pose]), targets(gt))
    total.backward()
    assert pose.grad is not None and (pose.grad != 0).all()


def test_build_loss_reads_the_paper_weights_and_names_missing_fields():
    loss = build_loss(load_config("holo_nuscenes.yaml"))
    assert (loss.lambda_sem, loss.lambda_trans, loss.lambda_ori, loss.gamma) == (1000.0, 1.0, 10.0, 0.85)
    assert float(loss.pos_weight) == pytest.approx(2.13)
    with pytest.raises(InputError, match="'loss'"):
        build_loss(load_config("holo_nuscenes.yaml", loss=None))
    with pytest.raises(InputError, match="translation_norm"):
        build_loss(load_config("holo_nuscenes.yaml", **{"loss.translation_norm": "cubic"}))


def test_semantic_terms_select_which_bce_counts_but_both_are_logged():
    gt = torch.zeros(2, 3)
    out, batch = outputs([gt.clone()]), targets(gt)
    full, terms = HoloLoss(lambda_sem=10.0)(out, batch)
    bev_only, terms_bev = HoloLoss(lambda_sem=10.0, semantic_terms=("bev",))(out, batch)
    none, _ = HoloLoss(lambda_sem=10.0, semantic_terms=())(out, batch)
    torch.testing.assert_close(bev_only, 10.0 * terms["bce_bev"])
    torch.testing.assert_close(full - bev_only, 10.0 * terms["bce_map"])
    assert none == 0 and terms_bev["bce_map"] == terms["bce_map"]
    assert build_loss(load_config("holo_nuscenes.yaml")).semantic_terms == ("bev", "map")
    cfg = load_config("holo_nuscenes.yaml", **{"loss.semantic_terms": ["bev"]})
    assert build_loss(cfg).semantic_terms == ("bev",)
    with pytest.raises(InputError, match="semantic_terms"):
        build_loss(load_config("holo_nuscenes.yaml", **{"loss.semantic_terms": ["lidar"]}))
