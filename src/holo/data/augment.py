"""LSS-style image augmentation as one affine warp per camera, with its exact post_rot / post_trans.

An augmented pixel is ``post_rot @ [u, v, 1]ᵀ + post_trans`` of the original pixel (top-left-corner
origin). Parameters follow the authors' public config (facts.md): resize in ``resize_lim`` relative to the
evaluation scale (their [0.193, 0.225] for 1600 px -> 352 px, i.e. [0.877, 1.023] of 0.22), crop from
the bottom by ``bot_pct_lim`` [0, 0.22], rotation ±5.4°, random horizontal flip. Without augmentation
the image is resized to the output width and cropped at the mean bottom fraction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from holo.config.schema import AugmentSection

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)


_AUGMENT = AugmentSection()


@dataclass(frozen=True)
class AugmentConfig:
    """Training-time image augmentation; defaults from the config schema (``data.augment``)."""

    resize_lim: tuple[float, float] = tuple(_AUGMENT.resize_lim)
    bot_pct_lim: tuple[float, float] = tuple(_AUGMENT.bot_pct_lim)
    rot_lim_deg: tuple[float, float] = tuple(_AUGMENT.rot_lim_deg)
    flip: bool = _AUGMENT.flip


def sample_transform(
    image_hw: tuple[int, int], out_hw: tuple[int, int], cfg: AugmentConfig, rng: np.random.Generator | None
) -> np.ndarray:
    """2x3 affine matrix original -> output pixels; ``rng=None`` gives the deterministic evaluation transform."""
    h, w = image_hw
    fh, fw = out_hw
    base = max(fh / h, fw / w)
    if rng is None:
        scale, bot, rot, flip = base, float(np.mean(cfg.bot_pct_lim)), 0.0, False
    else:
        scale = base * rng.uniform(*cfg.resize_lim)
        bot = rng.uniform(*cfg.bot_pct_lim)
        rot = math.radians(rng.uniform(*cfg.rot_lim_deg))
        flip = bool(cfg.flip and rng.random() < 0.5)
    new_w, new_h = w * scale, h * scale
    crop_top = max(0.0, (1.0 - bot) * new_h - fh)
    crop_left = max(0.0, (new_w - fw) / 2.0) if rng is None else rng.uniform(0.0, max(0.0, new_w - fw))
    a = np.array([[scale, 0.0, -crop_left], [0.0, scale, -crop_top], [0.0, 0.0, 1.0]])
    if flip:
        a = np.array([[-1.0, 0.0, fw], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) @ a
    if rot:
        c, s = math.cos(rot), math.sin(rot)
        cx, cy = fw / 2.0, fh / 2.0
        r = np.array([[c, -s, cx - c * cx + s * cy], [s, c, cy - s * cx - c * cy], [0.0, 0.0, 1.0]])
        a = r @ a
    return a[:2]


def warp_image(image: np.ndarray, affine: np.ndarray, out_hw: tuple[int, int]) -> np.ndarray:
    """Apply the 2x3 transform (original -> output pixels, corner origin) with bilinear sampling."""
    # cv2 uses pixel-centre coordinates; with corner-origin maps the shift cancels for affine maps
    # only if applied on both sides: x_c' = A (x_c + 0.5) - 0.5.
    a = affine.copy()
    a[:, 2] += a[:, :2] @ np.array([0.5, 0.5]) - 0.5
    return cv2.warpAffine(
        image, a, (out_hw[1], out_hw[0]), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
    )


def post_transform(affine: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """2x3 affine -> LSS (post_rot [3, 3], post_trans [3])."""
    rot = np.eye(3)
    rot[:2, :2] = affine[:, :2]
    trans = np.zeros(3)
    trans[:2] = affine[:, 2]
    return rot, trans


def to_network_image(
    image: np.ndarray, affine: np.ndarray, out_hw: tuple[int, int], decode_factor: float = 1.0
) -> np.ndarray:
    """RGB uint8 image (decoded at ``decode_factor`` of the original size) -> [3, H, W] float32 network input.

    ``affine`` maps original pixels to output pixels; it is rescaled for the decoded image.
    """
    decoded = affine.copy()
    decoded[:, :2] /= decode_factor
    out = warp_image(image, decoded, out_hw).astype(np.float32) / 255.0
    return ((out - IMAGENET_MEAN) / IMAGENET_STD).transpose(2, 0, 1)
