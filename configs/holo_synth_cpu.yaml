# HOLO sized for the synthetic data on a CPU: 64x176 images, BEV and map 128x128 px (BEV 64 m at
# 0.5 m/px, map 128 m at 1 m/px: a cross-resolution pair like the paper's), 32x32 correlation.
# Same architecture and loss as the paper's (the schema's defaults, configs/holo_nuscenes.yaml) with
# narrower layers, plus holo's corner loss. Keys: docs/model.md.
grid:
  bev: {mpp: 0.5}
  map: {mpp: 1.0}

data:
  image_size: [64, 176]

model:
  feature_dim: 32
  image_backbone:
    name: efficientnet-lite0   # its ImageNet weights ship in a PyPI package (offline)
    channels: 128
    weights: packaged
  lift:
    context_dim: 32
  bev_encoder:
    width: 16
  map_encoder:
    embed_dim: 8
    vgg_blocks: 3
    decoder_dim: 64
  estimator:
    corr_dim: 64
    encoder_width: 32
    decoder_width: 64

loss:
  lambda_corner: 10.0         # holo's addition (IHN's corner loss, map px); 0 = the paper's loss

train:
  batch_size: 4
  steps: 20000
