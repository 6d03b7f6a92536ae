import torch
from model_batches import RIG, quat_to_matrix

from holo.geometry import GridSpec
from holo.models.bev import BEVPerception, LiftSplat, depth_bins

GRID = GridSpec.from_extent(64.0, 32.0, 0.5)  # non-square: 128 x 64 px


def camera_batch(scale: float, crop: float) -> dict[str, torch.Tensor]:
    """The CAM_FRONT and CAM_BACK_LEFT rig, images resized by ``scale`` and cropped at the top."""
    rot = torch.stack([quat_to_matrix(*RIG[i][1]) for i in (0, 4)])
    trans = torch.tensor([RIG[i][0] for i in (0, 4)])
    k = torch.stack(
        [torch.tensor([[f, 0, cx], [0, f, cy], [0, 0, 1]]) for f, cx, cy in (RIG[0][2], RIG[4][2])]
    )
    return {
        "intrinsics": k[None],
        "sensor2ego_rot": rot[None],
        "sensor2ego_trans": trans[None],
        "post_rot": torch.diag(torch.tensor([scale, scale, 1.0])).expand(1, 2, 3, 3),
        "post_trans": torch.tensor([0.0, -crop, 0.0]).expand(1, 2, 3),
    }


def test_depth_bins_are_the_paper_s_23_one_metre_bins():
    d = depth_bins(4.0, 27.0, 1.0)
    assert len(d) == 23 and d[0] == 4.5 and d[-1] == 26.5


def test_lifted_points_project_back_onto_their_augmented_pixels_at_their_depth():
    scale, crop = 176 / 1600, 900 * 176 / 1600 - 64
    lift = LiftSplat(GRID, (64, 176), 8, 4, (4.0, 27.0, 1.0), (-10.0, 10.0))
    batch = camera_batch(scale, crop)
    xyz = lift.geometry(batch)[0]  # [N, D, fh, fw, 3] ego metres
    for cam in range(2):
        r, t, k = (
            batch["sensor2ego_rot"][0, cam],
            batch["sensor2ego_trans"][0, cam],
            batch["intrinsics"][0, cam],
        )
        p_cam = (xyz[cam] - t) @ r  # R^T (x - t), row vectors
        depth = p_cam[..., 2]
        uv = (p_cam @ k.T)[..., :2] / depth[..., None]
        uv_aug = uv * scale + torch.tensor([0.0, -crop])
        torch.testing.assert_close(uv_aug, lift.frustum[..., :2], atol=1e-3, rtol=0)
        torch.testing.assert_close(depth, lift.frustum[..., 2], atol=1e-4, rtol=0)
    # The front camera looks forward: its central ray at depth d is about d + 1.7 m ahead of the ego.
    centre = xyz[0, :, 2, 5]
    assert (centre[:, 0] > lift.depths).all() and centre[:, 1].abs().max() < 3.0


def test_splat_sums_features_into_the_raster_cell_of_their_ego_position():
    lift = LiftSplat(GRID, (64, 176), 8, 3, (4.0, 27.0, 1.0), (-10.0, 10.0))
    # Points at (forward, left, up): two in one cell, one to the right-behind, one too high, one outside.
    xyz = torch.tensor(
        [[10.1, 5.1, 0.0], [10.3, 5.3, 1.0], [-20.2, -3.6, 0.0], [0.0, 0.0, 15.0], [40.0, 0.0, 0.0]]
    )
    feats = torch.arange(15, dtype=torch.float32).view(5, 3) + 1
    bev = lift.splat(feats.view(1, 5, 1, 1, 1, 3), xyz.view(1, 5, 1, 1, 1, 3))
    assert bev.shape == (1, 3, 128, 64)
    row, col = int(64 - 10.1 / 0.5), int(32 - 5.1 / 0.5)  # v = H/2 - f/mpp, u = W/2 - l/mpp
    torch.testing.assert_close(bev[0, :, row, col], feats[0] + feats[1])
    torch.testing.assert_close(bev[0, :, int(64 + 20.2 / 0.5), int(32 + 3.6 / 0.5)], feats[2])
    assert torch.isclose(bev.sum(), feats[:3].sum())


def test_oracle_mode_encodes_the_ground_truth_masks():
    model = BEVPerception(GRID, 8, mode="oracle", encoder_width=8)
    phi, logits = model({"bev_target": (torch.rand(2, 2, 128, 64) > 0.5).float()})
    assert phi.shape == (2, 8, 128, 64) and logits.shape == (2, 2, 128, 64)
    assert not hasattr(model, "backbone")


def test_stride_8_lifts_four_times_the_rays_at_the_same_total_weight():
    batch = camera_batch(176 / 1600, 900 * 176 / 1600 - 64)
    wide = GridSpec.from_extent(80.0, 80.0, 0.5)  # holds every frustum point of both cameras
    coarse = LiftSplat(wide, (64, 176), 8, 4, (4.0, 27.0, 1.0), (-1e9, 1e9))
    fine = LiftSplat(wide, (64, 176), 8, 4, (4.0, 27.0, 1.0), (-1e9, 1e9), stride=8)
    assert coarse.frustum.shape == (23, 4, 11, 3) and fine.frustum.shape == (23, 8, 22, 3)
    # Stride-8 ray centres sit at the centres of the 8 x 8 blocks (integer-centred pixels).
    assert fine.frustum[0, 1, 2, :2].tolist() == [19.5, 11.5]
    # A constant feature (context 1, uniform depth) splats the same total at both strides, so a
    # stride-16 model's BEV encoder sees the scale it was trained on.
    totals = []
    for lift, (fh, fw) in ((coarse, (4, 11)), (fine, (8, 22))):
        torch.nn.init.zeros_(lift.head.weight)
        with torch.no_grad():
            lift.head.bias.copy_(torch.cat([torch.zeros(23), torch.ones(4)]))
            totals.append(lift(torch.zeros(2, 8, fh, fw), batch).sum().item())
    assert abs(totals[0] - 2 * 4 * 11 * 4) < 1e-3  # 2 cameras x 4 x 11 rays x 4 channels, all kept
    assert abs(totals[1] / totals[0] - 1.0) < 1e-5
