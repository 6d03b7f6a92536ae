"""The batch contract of every holo model, and the one path that turns camera images into it.

A batch is a dict of tensors. B is the batch size, N the number of cameras, H x W the network's image
size (``data.image_size``), Hm x Wm the map tile and Hb x Wb the BEV grid (``grid.map``, ``grid.bev``;
docs/conventions.md defines every frame), C the map classes (``map.classes``: road, building, then any
feature classes).

Inputs (``INPUT_KEYS``; the oracle variants read ``bev_target`` instead of the camera keys):

============== ================= ==========================================================================
key            shape             meaning
============== ================= ==========================================================================
images         [B, N, 3, H, W]   RGB normalised with the ImageNet mean and std, float32
intrinsics     [B, N, 3, 3]      K of the original image (pixels, top-left-corner origin)
sensor2ego_rot [B, N, 3, 3]      camera -> ego rotation (ego: x forward, y left, z up)
sensor2ego_... [B, N, 3]         ``sensor2ego_trans``: camera centre in the ego frame, metres
post_rot       [B, N, 3, 3]      original -> network image pixels: ``post_rot @ [u, v, 1] + post_trans``
post_trans     [B, N, 3]         (resize, crop, flip, rotation of the preprocessing or augmentation)
map            [B, C, Hm, Wm]    SD-map tile at the prior, heading-up: roads (1 px lines), buildings...; 0/1
============== ================= ==========================================================================

Training targets (``TARGET_KEYS``): ``map_target`` [B, C, Hm, Wm] (roads at their width), ``bev_target``
[B, C, Hb, Wb] (drivable area, buildings... at the true pose), ``pose_gt_tile`` [B, 3] (true pose in the
prior's tile frame: forward m, left m, yaw rad), ``H_gt`` [B, 3, 3] (BEV px -> map-tile px) and
``corners_gt`` [B, 4, 2] (the BEV corners in map-tile px). Datasets add ``pose_gt``, ``pose_prior``
[B, 3] float64 in the world frame and ``index``, ``token``, ``location``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from holo.data.augment import AugmentConfig, post_transform, sample_transform, to_network_image
from holo.errors import InputError

CAMERA_KEYS = ("images", "intrinsics", "sensor2ego_rot", "sensor2ego_trans", "post_rot", "post_trans")
INPUT_KEYS = (*CAMERA_KEYS, "map")
TARGET_KEYS = ("map_target", "bev_target", "pose_gt_tile", "H_gt", "corners_gt")

#: Each key's shape; letters are sizes bound by the first key that has them (or given to check_batch).
SHAPES: dict[str, tuple[int | str, ...]] = {
    "images": ("B", "N", 3, "H", "W"),
    "intrinsics": ("B", "N", 3, 3),
    "sensor2ego_rot": ("B", "N", 3, 3),
    "sensor2ego_trans": ("B", "N", 3),
    "post_rot": ("B", "N", 3, 3),
    "post_trans": ("B", "N", 3),
    "map": ("B", "C", "Hm", "Wm"),
    "map_target": ("B", "C", "Hm", "Wm"),
    "bev_target": ("B", "C", "Hb", "Wb"),
    "pose_gt_tile": ("B", 3),
    "H_gt": ("B", 3, 3),
    "corners_gt": ("B", 4, 2),
}


def check_batch(batch: dict, keys: Sequence[str], **sizes: int) -> dict[str, int]:
    """Refuse a batch that lacks one of ``keys`` or whose shapes disagree with ``SHAPES``, the given
    ``sizes`` (e.g. ``H=128, Hm=128``) or each other. Returns every size bound, e.g. ``{"B": 4, ...}``."""
    bound, source = dict(sizes), {}

    def expected(spec: tuple) -> str:
        return "[" + ", ".join(str(sizes.get(s, s)) if isinstance(s, str) else str(s) for s in spec) + "]"

    for key in keys:
        spec, t = SHAPES[key], batch.get(key)
        if t is None:
            raise InputError(f"batch[{key!r}] is missing: expected a tensor {expected(spec)}")
        shape = tuple(getattr(t, "shape", ()))
        ok, clash = len(shape) == len(spec), []
        for s, d in zip(spec, shape if ok else (), strict=False):
            if isinstance(s, int) or s in bound:
                if d != bound.get(s, s):
                    ok = False
                    if s in source:
                        clash.append(f"{s} = {bound[s]} in batch[{source[s]!r}]")
            else:
                bound[s], source[s] = int(d), key
        if not ok:
            why = f" ({', '.join(clash)})" if clash else ""
            raise InputError(f"batch[{key!r}] must be {expected(spec)}, got {list(shape)}{why}")
    return bound


def camera_transforms(
    source_hw: Sequence[tuple[int, int]],
    out_hw: tuple[int, int],
    augment: AugmentConfig | None = None,
    rng: np.random.Generator | None = None,
) -> list[np.ndarray]:
    """The 2x3 affine (original -> network pixels) of each camera image of (H, W) ``source_hw``: the
    evaluation resize-and-crop to ``out_hw`` when ``rng`` is None, else augmentations drawn from it."""
    return [sample_transform(tuple(hw), out_hw, augment or AugmentConfig(), rng) for hw in source_hw]


def camera_inputs(
    images: Sequence[np.ndarray],
    intrinsics: np.ndarray,
    sensor2ego_rot: np.ndarray,
    sensor2ego_trans: np.ndarray,
    out_hw: tuple[int, int],
    affines: Sequence[np.ndarray] | None = None,
    decode_factors: Sequence[float] | None = None,
) -> dict[str, torch.Tensor]:
    """One rig's camera keys of the contract (no batch dimension) from its N HxWx3 uint8 RGB images.

    ``affines`` (``camera_transforms``; default: the evaluation transform of each image) map original
    pixels, in which ``intrinsics`` are expressed, to the network's ``out_hw`` (H, W). An image decoded
    at a reduced scale gives that scale in ``decode_factors``.
    """
    if affines is None:
        affines = camera_transforms([img.shape[:2] for img in images], out_hw)
    net, rots, trans = [], [], []
    for i, (img, affine) in enumerate(zip(images, affines, strict=True)):
        net.append(to_network_image(img, affine, out_hw, decode_factors[i] if decode_factors else 1.0))
        r, t = post_transform(affine)
        rots.append(r)
        trans.append(t)
    f32 = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    return {
        "images": torch.from_numpy(np.stack(net)),
        "intrinsics": f32(intrinsics),
        "sensor2ego_rot": f32(sensor2ego_rot),
        "sensor2ego_trans": f32(sensor2ego_trans),
        "post_rot": f32(rots),
        "post_trans": f32(trans),
    }
