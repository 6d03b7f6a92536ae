"""Map encoder: per-class learnable embeddings, a VGG16 U-Net, Phi_map and a 2-class segmentation head.

The encoder is ``self.features``, an ``nn.Sequential`` laid out exactly like torchvision's
``vgg16().features`` (same indices, no batch norm), so a torchvision VGG16 state dict saved to a file
loads by name (``features.<i>.weight``); only the first convolution differs, since the input has
2N embedding channels instead of RGB, and is skipped when its shape does not match.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from holo.config.schema import MapEncoderSection
from holo.models.backbones import conv_bn_relu, load_state_dict_file

#: torchvision's VGG16 ("configuration D"): channels per conv, "M" = 2x2 max pool.
VGG16_LAYOUT = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512, "M")


def vgg16_features(in_channels: int, blocks: int) -> tuple[nn.Sequential, list[int], list[int]]:
    """The first ``blocks`` (1..5) VGG16 stages, the indices of their last ReLU and their widths."""
    if not 1 <= blocks <= 5:
        raise ValueError(f"model.map_encoder.vgg_blocks must be in 1..5, got {blocks}")
    layers: list[nn.Module] = []
    ends: list[int] = []
    widths: list[int] = []
    ch = in_channels
    for v in VGG16_LAYOUT:
        if v == "M":
            ends.append(len(layers) - 1)
            widths.append(ch)
            if len(ends) == blocks:
                break
            layers.append(nn.MaxPool2d(2, 2))
        else:
            layers += [nn.Conv2d(ch, v, 3, padding=1), nn.ReLU(inplace=True)]
            ch = v
    return nn.Sequential(*layers), ends, widths


class MapEncoder(nn.Module):
    """[B, n_classes, H, W] 0/1 rasters -> Phi_map [B, C, H, W] and segmentation logits [B, 2, H, W]."""

    def __init__(
        self,
        feature_dim: int,
        n_classes: int = 2,  # the paper's map: roads, buildings
        embed_dim: int = MapEncoderSection.embed_dim,
        vgg_blocks: int = MapEncoderSection.vgg_blocks,
        decoder_dim: int = MapEncoderSection.decoder_dim,
        weights: str | None = None,
    ) -> None:
        super().__init__()
        # One learnable N-vector per class and per raster value (absent / present): 2N input channels.
        self.embedding = nn.Parameter(0.1 * torch.randn(n_classes, 2, embed_dim))
        self.features, self.ends, widths = vgg16_features(n_classes * embed_dim, vgg_blocks)
        if weights:
            load_state_dict_file(self, weights, "model.map_encoder")
        dec = [min(w, decoder_dim) for w in widths]
        self.skip = nn.ModuleList(nn.Conv2d(w, d, 1) for w, d in zip(widths, dec, strict=True))
        self.lift = nn.ModuleList(nn.Conv2d(dec[i + 1], dec[i], 1) for i in range(len(dec) - 1))
        self.refine = nn.ModuleList(conv_bn_relu(d, d) for d in dec[:-1])
        self.out = nn.Conv2d(dec[0], feature_dim, 1)
        self.seg_head = nn.Conv2d(feature_dim, n_classes, 1)

    def embed(self, raster: torch.Tensor) -> torch.Tensor:
        """Blend each class's two embeddings by the raster value (exact lookup for 0/1 masks)."""
        e0, e1 = self.embedding[:, 0], self.embedding[:, 1]  # [C, N]
        m = raster.unsqueeze(2)  # [B, C, 1, H, W]
        x = e0[None, :, :, None, None] + m * (e1 - e0)[None, :, :, None, None]
        return x.flatten(1, 2)

    def forward(self, raster: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.embed(raster.float())
        skips = []
        for i, layer in enumerate(self.features):
            x = layer(x)
            if i in self.ends:
                skips.append(x)
        y = self.skip[-1](skips[-1])
        for j in range(len(skips) - 2, -1, -1):
            s = self.skip[j](skips[j])
            y = F.interpolate(self.lift[j](y), size=s.shape[-2:], mode="bilinear", align_corners=False)
            y = self.refine[j](y + s)
        phi = self.out(y)
        return phi, self.seg_head(phi)
