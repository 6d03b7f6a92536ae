"""Small synthetic batches in the model's batch contract, with the real nuScenes rig (facts.md)."""

from __future__ import annotations

import math
from pathlib import Path

import torch
import torch.nn.functional as F
from omegaconf import DictConfig, OmegaConf

from holo import config as holo_config
from holo.config import grids, map_classes
from holo.data.batch import INPUT_KEYS, TARGET_KEYS, check_batch
from holo.geometry import SE2, apply_homography, homography_to_corners, relative_pose_to_homography

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

# nuScenes log n015 rig: translation, rotation (w, x, y, z), (f, cx, cy) of the 1600 x 900 images.
RIG = [
    ((1.70079118954, 0.0159456324149, 1.51095763913), (0.4998015430569128, -0.5030316162024876, 0.4997798114386805, -0.49737083824542755), (1266.417203046554, 816.2670197447984, 491.50706579294757)),
    ((1.52387798135, 0.494631336551, 1.50932822144), (0.6757265034669446, -0.6736266522251881, 0.21214015046209478, -0.21122827103904068), (1272.5979470598488, 826.6154927353808, 479.75165386361925)),
    ((1.5508477543, -0.493404796419, 1.49574800619), (0.2060347966337182, -0.2026940577919598, 0.6824507824531167, -0.6713610884174485), (1260.8474446004698, 807.968244525554, 495.3344268742088)),
    ((0.0283260309358, 0.00345136761476, 1.57910346144), (0.5037872666382278, -0.49740249788611096, -0.4941850223835201, 0.5045496097725578), (809.2209905677063, 829.2196003259838, 481.77842384512485)),
    ((1.03569100218, 0.484795032713, 1.59097014818), (0.6924185592174665, -0.7031619420114925, -0.11648342771943819, 0.11203317912370753), (1256.7414812095406, 792.1125740759628, 492.7757465151356)),
    ((1.0148780988, -0.480568219723, 1.56239545128), (0.12280980120078765, -0.132400842670559, -0.7004305821388234, 0.690496031265798), (1259.5137405846733, 807.2529053838625, 501.19579884916527)),
]  # fmt: skip


def quat_to_matrix(w: float, x: float, y: float, z: float) -> torch.Tensor:
    return torch.tensor(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def load_config(name: str, **overrides) -> DictConfig:
    """A config of configs/ (with its ``defaults`` bases), then dotted-key overrides (new keys allowed)."""
    cfg = holo_config.load_config(CONFIGS / name)
    OmegaConf.set_struct(cfg, False)
    for key, value in overrides.items():
        OmegaConf.update(cfg, key, value, merge=True)
    return cfg


def random_raster(
    n: int, h: int, w: int, gen: torch.Generator, blob_px: int = 8, classes: int = 2
) -> torch.Tensor:
    """[n, classes, h, w] 0/1 masks of smooth random blobs (a stand-in for the map classes)."""
    noise = torch.rand(n, classes, max(1, h // blob_px), max(1, w // blob_px), generator=gen)
    return (F.interpolate(noise, size=(h, w), mode="bilinear", align_corners=False) > 0.6).float()


def make_batch(
    cfg: DictConfig, batch: int = 2, seed: int = 0, exact_warp: bool = False
) -> dict[str, torch.Tensor]:
    """A batch in the model contract (``holo.data.batch``, checked); with ``exact_warp`` the BEV target is the map warped by H_gt."""
    gen = torch.Generator().manual_seed(seed)
    bev, map_grid = grids(cfg)
    h_img, w_img = cfg.data.image_size
    n_cam = int(cfg.data.n_cameras)
    rot = torch.stack([quat_to_matrix(*RIG[i % 6][1]) for i in range(n_cam)])
    trans = torch.tensor([RIG[i % 6][0] for i in range(n_cam)])
    k = torch.zeros(n_cam, 3, 3)
    for i in range(n_cam):
        f, cx, cy = RIG[i % 6][2]
        k[i] = torch.tensor([[f, 0, cx], [0, f, cy], [0, 0, 1]])
    # Resize 1600 x 900 to the network width, crop the top to its height (the LSS augmentation).
    s = w_img / 1600.0
    crop = 900 * s - h_img
    post_rot = torch.diag(torch.tensor([s, s, 1.0]))
    post_trans = torch.tensor([0.0, -crop, 0.0])
    noise_m, noise_rad = float(cfg.data.noise_m), math.radians(float(cfg.data.noise_deg))
    rel = torch.cat(
        [
            (torch.rand(batch, 2, generator=gen) * 2 - 1) * noise_m,
            (torch.rand(batch, 1, generator=gen) * 2 - 1) * noise_rad,
        ],
        -1,
    )
    h_gt = relative_pose_to_homography(SE2(rel.double()), bev, map_grid).float()
    n_classes = len(map_classes(cfg))
    map_raster = random_raster(batch, map_grid.height, map_grid.width, gen, classes=n_classes)
    if exact_warp:
        uv = bev.pixel_centers(torch.float64).reshape(1, -1, 2).expand(batch, -1, -1)
        q = apply_homography(h_gt.double(), uv)
        norm = torch.stack([2 * q[..., 0] / map_grid.width - 1, 2 * q[..., 1] / map_grid.height - 1], -1)
        grid = norm.view(batch, bev.height, bev.width, 2).float()
        bev_target = (F.grid_sample(map_raster, grid, mode="nearest", align_corners=False) > 0.5).float()
    else:
        bev_target = random_raster(batch, bev.height, bev.width, gen, classes=n_classes)
    out = {
        "images": torch.randn(batch, n_cam, 3, h_img, w_img, generator=gen),
        "intrinsics": k.expand(batch, -1, -1, -1).clone(),
        "sensor2ego_rot": rot.expand(batch, -1, -1, -1).clone(),
        "sensor2ego_trans": trans.expand(batch, -1, -1).clone(),
        "post_rot": post_rot.expand(batch, n_cam, -1, -1).clone(),
        "post_trans": post_trans.expand(batch, n_cam, -1).clone(),
        "map": map_raster,
        "map_target": map_raster.clone(),
        "bev_target": bev_target,
        "pose_gt_tile": rel,
        "H_gt": h_gt,
        "corners_gt": homography_to_corners(h_gt, bev.corners_px()),
    }
    check_batch(out, (*INPUT_KEYS, *TARGET_KEYS), H=h_img, W=w_img, Hm=map_grid.height, Hb=bev.height)
    return out
