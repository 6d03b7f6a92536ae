# HOLO sized for the synthetic data on a CPU: 64x176 images, BEV and map 128x128 px (BEV 64 m at
# 0.5 m/px, map 128 m at 1 m/px: a cross-resolution pair like the paper's), 32x32 correlation.
# Same architecture and loss as configs/holo_nuscenes.yaml, narrower layers. Keys: docs/model.md.
grid:
  bev: {height_m: 64.0, width_m: 64.0, mpp: 0.5}
  map: {height_m: 128.0, width_m: 128.0, mpp: 1.0}

data:
  image_size: [64, 176]
  n_cameras: 6
  noise_m: 30.0
  noise_deg: 30.0
  bev_target: hd_drivable

model:
  name: holo
  bev_input: camera
  feature_dim: 32
  n_classes: 2
  image_backbone:
    name: efficientnet-lite0   # its ImageNet weights ship in a PyPI package (offline)
    channels: 128
    weights: packaged
  lift:
    depth: [4.0, 27.0, 1.0]
    z_range: [-10.0, 10.0]
    context_dim: 32
  bev_encoder:
    width: 16
  map_encoder:
    embed_dim: 8
    vgg_blocks: 3
    decoder_dim: 64
    weights: null
  estimator:
    head: homography
    iterations: 6
    corr_dim: 64
    encoder_width: 32
    radius: 4
    levels: 2
    decoder_width: 64
    translation_scale_m: 30.0
    yaw_scale_rad: 0.5236
  coarse:                 # coarse-to-fine (holo's own): exhaustive search first, then the iterations
    enabled: false
    refine_iterations: null   # HOLO iterations after the search (null: model.estimator.iterations; 0: none)
    yaw_step_deg: 1.0
    # P(BEV class | distance to the map's class pixels), fitted to true BEV masks on synthetic Helsinki;
    # refit them to a camera model's own BEV with `holo fit-coarse`.
    road: {bands_m: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], probs: [0.99, 0.917, 0.682, 0.267, 0.079, 0.02, 0.01], marginal: 0.18}
    building: {bands_m: [0.0, 1.0, 3.0], probs: [0.974, 0.254, 0.032, 0.069], marginal: 0.358}

loss:
  lambda_sem: 1000.0
  lambda_trans: 1.0
  lambda_ori: 10.0
  gamma: 0.85
  pos_weight: 2.13
  translation_norm: squared
  semantic_terms: [bev, map]  # BCE terms in the loss (the paper's loss ablation drops map, then both)
  lambda_corner: 10.0         # holo's addition (IHN's corner loss, map px); 0 = the paper's loss

train:
  batch_size: 4
  steps: 20000
  optimizer: adamw
  lr: 3.5e-4
  weight_decay: 5.0e-4
  scheduler: onecycle
  pct_start: 0.05
  anneal_strategy: linear
  grad_clip: 1.0
