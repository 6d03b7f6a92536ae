"""3D boxes of the cars around the ego and how much of each the cameras see (nuScenes visibility)."""

from __future__ import annotations

import cv2
import numpy as np

from holo.synth.rig import Camera
from holo.synth.world import CAR_BOXES

#: nuScenes box size [width, length, height] of a car: the body's footprint, the cabin's roof height.
CAR_SIZE = (max(b[1] for b in CAR_BOXES), max(b[0] for b in CAR_BOXES), max(b[2] + b[3] for b in CAR_BOXES))


def visibility_level(fraction: float) -> str:
    """nuScenes visibility token: '1' 0-40 %, '2' 40-60 %, '3' 60-80 %, '4' 80-100 %."""
    return "1" if fraction < 0.4 else "2" if fraction < 0.6 else "3" if fraction < 0.8 else "4"


def _box_corners(cars: np.ndarray) -> np.ndarray:
    """[K, 2, 8, 3] world corners of the body and cabin boxes of cars at (x, y, yaw)."""
    out = []
    for ln, wd, ht, z0 in CAR_BOXES:
        sx, sy, sz = np.meshgrid([-ln / 2, ln / 2], [-wd / 2, wd / 2], [z0, z0 + ht], indexing="ij")
        out.append(np.stack([sx.ravel(), sy.ravel(), sz.ravel()], -1))
    local = np.stack(out)  # [2, 8, 3]
    c, s = np.cos(cars[:, 2]), np.sin(cars[:, 2])
    x = (
        local[None, ..., 0] * c[:, None, None]
        - local[None, ..., 1] * s[:, None, None]
        + cars[:, 0, None, None]
    )
    y = (
        local[None, ..., 0] * s[:, None, None]
        + local[None, ..., 1] * c[:, None, None]
        + cars[:, 1, None, None]
    )
    return np.stack([x, y, np.broadcast_to(local[None, ..., 2], x.shape)], -1)


def car_visibility(
    car_ids: np.ndarray, cams: list[Camera], pose: np.ndarray, cars: np.ndarray, ids: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Visible and silhouette pixel counts, summed over the cameras, of cars ``cars`` [K, 3] with ids ``ids``.

    ``car_ids`` [C, H, W] is the renderer's car-id image. The silhouette is the union of the projected
    hulls of the body and cabin boxes; in a camera that a box crosses the image plane of, the car is
    counted as fully visible there (its silhouette is unbounded).
    """
    vis = np.zeros(len(cars), np.int64)
    sil = np.zeros(len(cars), np.int64)
    if not len(cars):
        return vis, sil
    c, s = np.cos(pose[2]), np.sin(pose[2])
    corners = _box_corners(cars).reshape(-1, 3) - [pose[0], pose[1], 0.0]
    ego = np.c_[corners[:, 0] * c + corners[:, 1] * s, -corners[:, 0] * s + corners[:, 1] * c, corners[:, 2]]
    lut = np.full(int(max(ids.max(), car_ids.max(initial=0))) + 2, -1)
    lut[ids] = np.arange(len(ids))
    for ci, cam in enumerate(cams):
        counts = np.bincount(lut[car_ids[ci][car_ids[ci] >= 0]] + 1, minlength=len(cars) + 1)[1:]
        vis += counts
        pc = (ego - cam.translation) @ cam.rotation_matrix  # camera -> ego rotation, so ego -> camera is R^T
        depth = pc[:, 2].reshape(len(cars), 16)
        uv = (pc @ cam.intrinsic.T)[:, :2] / np.maximum(pc[:, 2:], 1e-6)
        uv = uv.reshape(len(cars), 2, 8, 2)
        for k in range(len(cars)):
            if (depth[k] <= 0.1).any():
                sil[k] += counts[k] if (depth[k] > 0.1).any() else 0
                continue
            pts = uv[k].reshape(-1, 2)
            x0, y0 = np.floor(np.maximum(pts.min(0), 0)).astype(int)
            x1, y1 = np.ceil(np.minimum(pts.max(0), [cam.width - 1, cam.height - 1])).astype(int)
            if x1 < x0 or y1 < y0:
                continue
            mask = np.zeros((y1 - y0 + 1, x1 - x0 + 1), np.uint8)
            for box in uv[k]:
                hull = cv2.convexHull(np.round((box - [x0, y0]) * 16).astype(np.int32))
                cv2.fillConvexPoly(mask, hull, 1, lineType=cv2.LINE_8, shift=4)
            sil[k] += int(mask.sum())
    return vis, np.maximum(sil, vis)
