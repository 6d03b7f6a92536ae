"""The training sample of HOLO, built from any ``DatasetAdapter`` (see docs/data.md for the contract)."""

from __future__ import annotations

import io
import logging
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from PIL import Image
from torch.utils.data import Dataset

from holo.config import check_prior_noise
from holo.data.augment import AugmentConfig
from holo.data.batch import camera_inputs, camera_transforms
from holo.data.calibration import check_camera, check_pose
from holo.data.frames import DatasetAdapter, Frame
from holo.data.maps import MapProvider
from holo.data.priors import sample_prior, token_rng
from holo.errors import InputError
from holo.geometry import SE2, GridSpec, homography_to_corners, relative_pose_to_homography

log = logging.getLogger(__name__)

#: Where the BEV targets' buildings (and ``osm_road`` roads) come from: the true world (what the
#: cameras see; synthetic data only), the SD map (the paper's definition on nuScenes, which labels
#: buildings missing from OSM as empty), or ``auto``: the true world where the dataset has it.
BEV_BUILDINGS = ("auto", "truth", "sdmap")

#: Evaluation priors: an independent error per keyframe (the benchmark's), or one error per drive, the
#: same world offset and yaw offset at every keyframe (a GPS bias that sequential fusion cannot average).
PRIOR_SCOPES = ("sample", "scene")


@dataclass(frozen=True)
class SampleConfig:
    """How samples are built: sizes, noise, cameras, augmentation, targets.

    All randomness comes from generators seeded by (seed, epoch, index) in training and by the sample
    token in evaluation, so results do not depend on the number of loader workers.
    """

    image_size: tuple[int, int] = (128, 352)
    noise_m: float = 30.0
    noise_deg: float = 30.0
    prior_scope: str = "sample"  # evaluation priors: an error per keyframe, or one per drive ("scene")
    train_cameras: int = 5
    bev_target: str = "hd_drivable"  # or "osm_road"
    bev_buildings: str = "auto"  # "truth", "sdmap" or "auto" (truth where the dataset has it)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    seed: int = 0
    on_error: str = "raise"  # or "skip"

    def __post_init__(self) -> None:
        if self.bev_target not in ("hd_drivable", "osm_road"):
            raise InputError(f"data.bev_target must be 'hd_drivable' or 'osm_road', got {self.bev_target!r}")
        if self.bev_buildings not in BEV_BUILDINGS:
            raise InputError(f"data.bev_buildings must be one of {BEV_BUILDINGS}, got {self.bev_buildings!r}")
        if self.prior_scope not in PRIOR_SCOPES:
            raise InputError(f"data.prior_scope must be one of {PRIOR_SCOPES}, got {self.prior_scope!r}")
        if self.on_error not in ("raise", "skip"):
            raise InputError(f"data.on_error must be 'raise' or 'skip', got {self.on_error!r}")
        if min(self.image_size) <= 0:
            raise InputError(f"data.image_size must be positive, got {self.image_size}")
        check_prior_noise(self.noise_m, self.noise_deg)


def _truncated(data: bytes) -> bool:
    """JPEG and PNG files whose end marker is missing: OpenCV decodes them partially, without error."""
    if data[:2] == b"\xff\xd8":
        return data.rstrip(b"\0")[-2:] != b"\xff\xd9"
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return data[-12:-4] != b"\0\0\0\0IEND"
    return False


def read_image(path) -> tuple[bytes, tuple[int, int]]:
    """The bytes of an image file and its (H, W) from their header; a missing, truncated or
    unreadable file raises ``InputError``. The file is read once."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read image {path}: {exc.strerror or exc}") from exc
    if _truncated(data):
        raise InputError(f"image {path} is truncated (no end-of-image marker)")
    return data, image_hw(io.BytesIO(data), name=path)


def decode_image(data: bytes, path, target_scale: float, size: tuple[int, int]) -> tuple[np.ndarray, float]:
    """Decode an image's bytes as RGB, at half resolution when the network needs less than half.

    ``size`` (H, W) is the size the header announced (``read_image``). Returns the image and the factor
    from original to decoded pixels; an undecodable file (``path`` names it) raises ``InputError``.
    """
    reduced = target_scale <= 0.5
    buf = np.frombuffer(data, np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_REDUCED_COLOR_2 if reduced else cv2.IMREAD_COLOR) if len(buf) else None
    if img is None:
        raise InputError(f"cannot decode image {path} (corrupt or not an image)")
    want = (-(-size[0] // 2), -(-size[1] // 2)) if reduced else tuple(size)
    if img.shape[:2] != want:
        raise InputError(
            f"image {path} decodes to {img.shape[1]}x{img.shape[0]} px, its header says {size[1]}x{size[0]}"
        )
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB), (0.5 if reduced else 1.0)


class LocalizationDataset(Dataset):
    """Keyframes of one split -> dicts of tensors (images, calibration, map tile, poses, targets)."""

    def __init__(
        self,
        adapter: DatasetAdapter,
        split: str,
        cfg: SampleConfig,
        bev_grid: GridSpec,
        map_grid: GridSpec,
        maps: MapProvider,
        train: bool,
    ) -> None:
        self.adapter, self.split, self.cfg, self.train = adapter, split, cfg, train
        self.bev_grid, self.map_grid, self.maps = bev_grid, map_grid, maps
        self.frames: list[Frame] = adapter.frames(split)
        if not self.frames:
            raise InputError(f"split '{split}' has no keyframes")
        self.epoch = 0
        # Build the map rasters here, in the main process, so that loader workers inherit them.
        maps.prepare({f.location for f in self.frames}, bev_grid, map_grid, cfg.bev_target, cfg.bev_buildings)

    def set_epoch(self, epoch: int) -> None:
        """Training randomness depends on (seed, epoch, index): a resumed run sees the same samples."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.frames)

    def _rng(self, index: int) -> tuple[np.random.Generator, np.random.Generator | None]:
        """(prior noise rng, augmentation rng or None)."""
        frame = self.frames[index]
        if self.train:
            rng = np.random.default_rng((self.cfg.seed, self.epoch, index))
            return rng, rng
        key = frame.token if self.cfg.prior_scope == "sample" else f"prior:{frame.scene}"
        return token_rng(key, self.cfg.seed), None

    def __getitem__(self, index: int) -> dict:
        """The sample, or with ``data.on_error=skip`` ``{"skipped": token}`` for an unreadable one
        (counted by ``collate`` through the batch, so loader worker processes lose no count)."""
        try:
            return self._build(index)
        except InputError as exc:
            if self.cfg.on_error == "raise":
                raise InputError(f"sample {index} ({self.frames[index].token}): {exc}") from exc
            log.warning("skipping sample %d (%s): %s", index, self.frames[index].token, exc)
            return {"skipped": self.frames[index].token}

    def _build(self, index: int) -> dict:
        frame = self.frames[index]
        noise_rng, aug_rng = self._rng(index)
        cams = list(frame.cameras)
        if aug_rng is not None and self.cfg.train_cameras < len(cams):
            keep = np.sort(aug_rng.choice(len(cams), self.cfg.train_cameras, replace=False))
            cams = [cams[i] for i in keep]
        out_hw = tuple(self.cfg.image_size)
        files = []
        for cam in cams:
            check_camera(cam.intrinsics, cam.sensor2ego_rot, cam.sensor2ego_trans, f"camera {cam.name}")
            files.append(read_image(cam.image_path))
            if cam.size is not None and files[-1][1] != tuple(cam.size):
                (h, w), (th, tw) = files[-1][1], cam.size
                raise InputError(
                    f"image {cam.image_path} is {w}x{h} px, its table and intrinsics are of {tw}x{th} px"
                )
        affines = camera_transforms([hw for _, hw in files], out_hw, self.cfg.augment, aug_rng)
        decoded = [
            decode_image(data, cam.image_path, float(np.abs(a[:, :2]).max()), hw)
            for cam, (data, hw), a in zip(cams, files, affines, strict=True)
        ]
        sample = camera_inputs(
            [img for img, _ in decoded],
            np.stack([c.intrinsics for c in cams]),
            np.stack([c.sensor2ego_rot for c in cams]),
            np.stack([c.sensor2ego_trans for c in cams]),
            out_hw,
            affines,
            [factor for _, factor in decoded],
        )

        gt = frame.ego_pose
        check_pose(gt, "ego pose")
        prior = sample_prior(gt, self.cfg.noise_m, self.cfg.noise_deg, noise_rng)
        rel = SE2(torch.tensor(gt, dtype=torch.float64)).relative_to(
            SE2(torch.tensor(prior, dtype=torch.float64))
        )
        h_gt = relative_pose_to_homography(rel, self.bev_grid, self.map_grid)
        tiles = self.maps.sample_tiles(
            frame.location,
            prior,
            gt,
            self.bev_grid,
            self.map_grid,
            self.cfg.bev_target,
            self.cfg.bev_buildings,
        )
        f32 = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
        return {
            **sample,
            "map": f32(tiles.map_input),
            "map_target": f32(tiles.map_target),
            "bev_target": f32(tiles.bev_target),
            "pose_gt": torch.tensor(gt, dtype=torch.float64),
            "pose_prior": torch.tensor(prior, dtype=torch.float64),
            "pose_gt_tile": rel.data.float(),
            "H_gt": h_gt.float(),
            "corners_gt": homography_to_corners(h_gt, self.bev_grid.corners_px(torch.float64)).float(),
            "index": index,
            "token": frame.token,
            "location": frame.location,
        }


def image_hw(source, name=None) -> tuple[int, int]:
    """(H, W) of an image file (a path or a binary file object) from its header, without decoding it;
    ``name`` names it in the error (default: ``source``)."""
    try:
        with Image.open(source) as im:
            return im.height, im.width
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read image {name or source} (missing or corrupt): {exc}") from exc


def collate(batch: list[dict]) -> dict:
    """Stack samples, dropping skipped ones: their tokens in ``batch['skipped']``, their number in
    ``batch['n_skipped']`` (a batch of skipped samples only has just these two keys)."""
    kept = [b for b in batch if "skipped" not in b]
    skipped = [b["skipped"] for b in batch if "skipped" in b]
    out = torch.utils.data.default_collate(kept) if kept else {}
    out["n_skipped"], out["skipped"] = len(skipped), skipped
    return out
