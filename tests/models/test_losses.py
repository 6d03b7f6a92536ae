import math

import pytest
import torch
import torch.nn.functional as F
from model_batches import CONFIGS, load_config

from holo import config as holo_config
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
    deg = math.degrees(0.02)  # the yaw term is in degrees, as in the authors' loss
    torch.testing.assert_close(
        terms["pose"], torch.tensor(0.85 * (25.0 + 10 * deg) + 1.0 * 1.0), atol=1e-3, rtol=0
    )
    torch.testing.assert_close(terms["yaw_err_deg/0"], torch.tensor(math.degrees(0.02)), atol=1e-3, rtol=0)
    torch.testing.assert_close(terms["pos_err_m/0"], torch.tensor(5.0))
    _, terms = HoloLoss(lambda_sem=0.0, translation_norm="euclidean")(outputs([first], 1), targets(gt, 1))
    torch.testing.assert_close(terms["pose"], torch.tensor(5.0 + 10 * deg), atol=1e-3, rtol=0)


def test_one_degree_of_yaw_costs_lambda_ori_and_pulls_as_hard_as_metres():
    """The radians bug: yaw weighted 57x less, so its gradient vanished next to translation's."""
    gt = torch.zeros(1, 3)
    pose = torch.tensor([[1.0, 0.0, math.radians(1.0)]], requires_grad=True)
    loss = HoloLoss(lambda_sem=0.0, lambda_trans=1.0, lambda_ori=10.0, translation_norm="euclidean")
    total, _ = loss(outputs([pose], 1), targets(gt, 1))
    torch.testing.assert_close(total, torch.tensor(1.0 + 10.0), atol=1e-4, rtol=0)
    total.backward()
    # d/d(yaw rad) = 10 * 180/pi per radian, vs 1 per metre for translation.
    assert pose.grad[0, 2] == pytest.approx(10 * 180 / math.pi, rel=1e-4)


def test_corner_term_is_gamma_weighted_mean_corner_distance_and_optional():
    gt = torch.zeros(1, 3)
    corners_gt = torch.tensor([[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]]])
    off = corners_gt + torch.tensor([3.0, 4.0])  # every corner 5 px off
    out = outputs([gt.clone(), gt.clone()], 1) | {"corners": [off, corners_gt.clone()]}
    batch = targets(gt, 1) | {"corners_gt": corners_gt}
    _, terms = HoloLoss(lambda_sem=0.0, lambda_corner=2.0, gamma=0.5)(out, batch)
    torch.testing.assert_close(terms["pose"], torch.tensor(0.5 * 2.0 * 5.0))
    assert terms["corner_err_px/0"] == pytest.approx(5.0) and terms["corner_err_px/1"] == 0
    _, terms = HoloLoss(lambda_sem=0.0)(out, batch)  # the paper's loss: no corner term
    assert terms["pose"] == 0 and "corner_err_px/0" not in terms
    with pytest.raises(InputError, match="corners_gt"):
        HoloLoss(lambda_corner=1.0)(out, targets(gt, 1))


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
    with pytest.raises(InputError, match=r"loss\.lambda_sem"):
        holo_config.load_config(CONFIGS / "holo_nuscenes.yaml", ["loss.lambda_sem=null"])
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


def test_class_pos_weight_weighs_each_class_of_the_bce_by_its_own_positive_weight():
    """Known values: a per-class weight equals the BCE of each channel with its own scalar weight."""
    gt = torch.zeros(2, 3)
    out, batch = outputs([gt.clone()]), targets(gt)
    cfg = load_config("holo_nuscenes.yaml", **{"loss.class_pos_weight": {"building": 9.0}})
    loss = build_loss(cfg)
    _, terms = loss(out, batch)
    per_channel = [
        F.binary_cross_entropy_with_logits(
            out["bev_logits"][:, c], batch["bev_target"][:, c], pos_weight=torch.tensor(w)
        )
        for c, w in enumerate([2.13, 9.0])
    ]
    torch.testing.assert_close(terms["bce_bev"], sum(per_channel) / 2)
    with pytest.raises(InputError, match=r"loss.class_pos_weight.*\['pole'\]"):
        build_loss(load_config("holo_nuscenes.yaml", **{"loss.class_pos_weight": {"pole": 9.0}}))
    with pytest.raises(InputError, match="2 class positive weights for 3 classes"):
        loss.bce(torch.zeros(1, 3, 4, 4), torch.zeros(1, 3, 4, 4))
