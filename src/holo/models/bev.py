"""BEV perception: lift camera features with a depth distribution, splat them onto the BEV grid, encode.

The lift/splat scheme is that of LSS (Philion & Fidler 2020); the code is holo's own. The BEV grid is the
project's heading-up raster (docs/conventions.md): an ego point (forward f, left l) falls in pixel
``(u, v) = (W/2 - l/mpp, H/2 - f/mpp)``, so Phi_bev and a map tile are related exactly by ``H_gt``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F
from omegaconf import DictConfig
from torch import nn

from holo.config import grids
from holo.config.schema import BevEncoderSection, DataSection, ImageBackboneSection, LiftSection, ModelSection
from holo.data.batch import CAMERA_KEYS, check_batch
from holo.errors import InputError
from holo.geometry import GridSpec, inv3x3
from holo.models.backbones import ImageBackbone, conv_bn_relu, resnet_layer


def depth_bins(start: float, stop: float, step: float) -> torch.Tensor:
    """Centres of the depth bins covering [start, stop) metres (paper: 4..27 m at 1 m -> 23 bins)."""
    n = round((stop - start) / step)
    if n <= 0 or abs(n * step - (stop - start)) > 1e-6:
        raise ValueError(f"depth range [{start}, {stop}) is not a positive whole number of {step} m bins")
    return start + step * (torch.arange(n, dtype=torch.float32) + 0.5)


class LiftSplat(nn.Module):
    """Camera features -> depth-weighted frustum features -> sum-pooled BEV grid [B, C, H_bev, W_bev]."""

    def __init__(
        self,
        grid: GridSpec,
        image_size: tuple[int, int],
        in_channels: int,
        context_channels: int,
        depth: tuple[float, float, float],
        z_range: tuple[float, float],
        stride: int = 16,
    ) -> None:
        super().__init__()
        h, w = image_size
        if h % stride or w % stride:
            raise ValueError(f"image size {h}x{w} is not divisible by the feature stride {stride}")
        self.grid, self.z_range, self.context_channels = grid, z_range, context_channels
        # Each frustum point stands for a stride x stride pixel block; weighting it by the block's area
        # (relative to stride 16) keeps the sum-pooled BEV's scale independent of the stride.
        self.point_weight = (stride / 16.0) ** 2
        self.register_buffer("depths", depth_bins(*depth), persistent=False)
        fh, fw = h // stride, w // stride
        # Centres of the stride x stride pixel blocks, in the integer-centred pixel convention of K.
        v = (torch.arange(fh, dtype=torch.float32) + 0.5) * stride - 0.5
        u = (torch.arange(fw, dtype=torch.float32) + 0.5) * stride - 0.5
        d = self.depths
        dd, vv, uu = torch.meshgrid(d, v, u, indexing="ij")
        self.register_buffer("frustum", torch.stack([uu, vv, dd], -1), persistent=False)  # [D, fh, fw, 3]
        self.head = nn.Conv2d(in_channels, len(d) + context_channels, 1)

    def geometry(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Ego-frame xyz [B, N, D, fh, fw, 3] of every frustum point, in float32."""
        post_rot = batch["post_rot"].float()
        post_trans = batch["post_trans"].float()
        k = batch["intrinsics"].float()
        rot, trans = batch["sensor2ego_rot"].float(), batch["sensor2ego_trans"].float()
        b, n = k.shape[:2]
        pts = self.frustum.view(1, 1, -1, 3) - post_trans.view(b, n, 1, 3)
        pts = pts @ inv3x3(post_rot).transpose(-1, -2)  # undo the image augmentation
        pts = torch.cat([pts[..., :2] * pts[..., 2:], pts[..., 2:]], -1)  # (u d, v d, d)
        cam_to_ego = rot @ inv3x3(k)
        pts = pts @ cam_to_ego.transpose(-1, -2) + trans.view(b, n, 1, 3)
        return pts.view(b, n, *self.frustum.shape)

    def splat(self, feats: torch.Tensor, xyz: torch.Tensor) -> torch.Tensor:
        """Sum frustum features [B, N, D, fh, fw, C] into BEV cells by one vectorised index_add."""
        b, c = feats.shape[0], feats.shape[-1]
        g = self.grid
        col = torch.floor(g.width / 2.0 - xyz[..., 1] / g.mpp).long()
        row = torch.floor(g.height / 2.0 - xyz[..., 0] / g.mpp).long()
        z = xyz[..., 2]
        keep = (col >= 0) & (col < g.width) & (row >= 0) & (row < g.height)
        keep = keep & (z >= self.z_range[0]) & (z < self.z_range[1])
        bidx = torch.arange(b, device=feats.device).view(b, *([1] * (xyz.dim() - 2)))
        cells = b * g.height * g.width
        # Points outside the grid go to one extra cell, dropped after: shapes stay static (ONNX, no
        # boolean indexing) and nothing is copied per point.
        flat = torch.where(keep, (bidx * g.height + row) * g.width + col, cells)
        out, flat, feats = feats.new_zeros(cells + 1, c), flat.reshape(-1), feats.reshape(-1, c)
        if torch.onnx.is_in_onnx_export():  # index_add exports without accumulating repeated indices
            out = out.scatter_add(0, flat.unsqueeze(1).expand(-1, c), feats)
        else:  # on a CPU 4x faster than scatter_add, 5x faster than indexing the kept points
            out = out.index_add(0, flat, feats)
        return out[:cells].view(b, g.height, g.width, c).permute(0, 3, 1, 2)

    def forward(self, cam_feats: torch.Tensor, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """[B*N, C_in, fh, fw] camera features -> [B, C_ctx, H_bev, W_bev]."""
        b, n = batch["intrinsics"].shape[:2]
        out = self.head(cam_feats)
        nd = len(self.depths)
        depth = out[:, :nd].softmax(1)
        ctx = out[:, nd:]
        vol = depth.unsqueeze(1) * ctx.unsqueeze(2)  # [B*N, C, D, fh, fw]
        if self.point_weight != 1.0:
            vol = vol * self.point_weight
        vol = vol.view(b, n, *vol.shape[1:]).permute(0, 1, 3, 4, 5, 2)  # [B, N, D, fh, fw, C]
        with torch.autocast(device_type=cam_feats.device.type, enabled=False):
            xyz = self.geometry(batch)
            return self.splat(vol.float(), xyz)


class BEVEncoder(nn.Module):
    """ResNet-18 style trunk (stem, stages 1-3) with a two-step upsampling decoder back to full size."""

    def __init__(self, in_channels: int, out_channels: int, width: int = 64) -> None:
        super().__init__()
        self.stem = conv_bn_relu(in_channels, width, 7, 2)
        self.layer1 = resnet_layer(width, width)
        self.layer2 = resnet_layer(width, 2 * width, stride=2)
        self.layer3 = resnet_layer(2 * width, 4 * width, stride=2)
        self.up1 = nn.Sequential(conv_bn_relu(5 * width, 4 * width), conv_bn_relu(4 * width, 4 * width))
        self.up2 = nn.Sequential(conv_bn_relu(4 * width, 2 * width), nn.Conv2d(2 * width, out_channels, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[-2:]
        x1 = self.layer1(self.stem(x))
        x3 = self.layer3(self.layer2(x1))
        y = F.interpolate(x3, size=x1.shape[-2:], mode="bilinear", align_corners=False)
        y = self.up1(torch.cat([x1, y], 1))
        y = F.interpolate(y, size=size, mode="bilinear", align_corners=False)
        return self.up2(y)


class BEVPerception(nn.Module):
    """Images (or, in oracle mode, the ground-truth BEV masks) -> Phi_bev [B, C, H, W] and one logit per
    map class.

    ``mode="camera"`` runs backbone -> lift/splat -> BEV encoder; ``mode="oracle"`` feeds the batch's
    ``bev_target`` straight into the BEV encoder, an upper bound that also trains fast on a CPU.
    """

    def __init__(
        self,
        grid: GridSpec,
        feature_dim: int,
        mode: str = ModelSection.bev_input,
        image_size: tuple[int, int] = tuple(DataSection().image_size),
        backbone: str = ImageBackboneSection.name,
        backbone_channels: int = ImageBackboneSection.channels,
        backbone_weights: str | None = ImageBackboneSection.weights,
        backbone_stride: int = ImageBackboneSection.stride,
        context_channels: int = LiftSection.context_dim,
        depth: tuple[float, float, float] = tuple(LiftSection().depth),
        z_range: tuple[float, float] = tuple(LiftSection().z_range),
        encoder_width: int = BevEncoderSection.width,
        n_classes: int = 2,  # the paper's map: roads, buildings
    ) -> None:
        super().__init__()
        if mode not in ("camera", "oracle"):
            raise ValueError(f"model.bev_input must be 'camera' or 'oracle', got {mode!r}")
        self.mode, self.image_size, self.n_classes = mode, tuple(image_size), int(n_classes)
        if mode == "camera":
            self.backbone = ImageBackbone(backbone, backbone_channels, backbone_weights, backbone_stride)
            self.lift = LiftSplat(
                grid, image_size, backbone_channels, context_channels, depth, z_range, backbone_stride
            )
            in_ch = context_channels
        else:
            in_ch = n_classes
        self.encoder = BEVEncoder(in_ch, feature_dim, encoder_width)
        self.seg_head = nn.Conv2d(feature_dim, n_classes, 1)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        if self.mode == "oracle":
            bev = batch["bev_target"].float()
        else:
            images = batch["images"]
            feats = self.backbone(images.flatten(0, 1))
            bev = self.lift(feats, batch)
        phi = self.encoder(bev)
        return phi, self.seg_head(phi)

    def latency_stages(self, batch: dict[str, torch.Tensor]) -> dict[str, Callable[[], Any]]:
        """The BEV's stages on ``batch`` as callables, for ``holo bench``."""
        stages: dict[str, Callable[[], Any]] = {}
        grid = batch.get("bev_target")
        if self.mode == "camera":
            images = batch["images"].flatten(0, 1)
            feats = self.backbone(images)
            grid = self.lift(feats, batch)
            stages["image backbone"] = lambda: self.backbone(images)
            stages["view transform"] = lambda: self.lift(feats, batch)
        stages["BEV encoder"] = lambda: self.seg_head(self.encoder(grid.float()))
        return stages


def check_inputs(
    batch: dict[str, torch.Tensor], bev: BEVPerception, bev_grid: GridSpec, map_grid: GridSpec
) -> None:
    """Refuse a batch whose map tile or BEV input (the camera keys, or the oracle's masks) does not fit
    the model (``holo.data.batch``: the contract)."""
    sizes = {"Hm": map_grid.height, "Wm": map_grid.width, "C": bev.n_classes}
    if bev.mode == "oracle":
        check_batch(batch, ("map", "bev_target"), **sizes, Hb=bev_grid.height, Wb=bev_grid.width)
    else:
        h, w = bev.image_size
        check_batch(batch, ("map", *CAMERA_KEYS), **sizes, H=h, W=w)


def build_bev(cfg: DictConfig) -> BEVPerception:
    """The BEV perception of a config (``model.bev_input``, ``model.feature_dim``, ``model.n_classes``,
    ``model.bev_encoder``; for cameras ``model.image_backbone``, ``model.lift``, ``data.image_size``)."""
    bev_grid, _ = grids(cfg)
    m = cfg.model
    dim = cfg.model.feature_dim
    mode = m.bev_input
    if mode not in ("camera", "oracle"):
        raise InputError(f"config field 'model.bev_input' is {mode!r}, expected 'camera' or 'oracle'")
    kwargs: dict[str, Any] = {}
    if mode == "camera":
        bb, lift = cfg.model.image_backbone, cfg.model.lift
        kwargs = dict(
            image_size=tuple(cfg.data.image_size),
            backbone=bb.name,
            backbone_channels=int(bb.channels),
            backbone_weights=bb.weights,
            backbone_stride=int(bb.stride),
            context_channels=int(lift.context_dim),
            depth=tuple(float(v) for v in lift.depth),
            z_range=tuple(float(v) for v in lift.z_range),
        )
    width = cfg.model.bev_encoder.width
    try:
        return BEVPerception(bev_grid, dim, mode, encoder_width=width, n_classes=m.n_classes, **kwargs)
    except ValueError as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"config: {exc}") from exc
