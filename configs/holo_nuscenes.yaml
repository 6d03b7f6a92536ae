# HOLO on nuScenes, the paper's sizes and recipe (HOLO-paper.tex Sec. 4.2; authors' train_cfg.json via
# shared/reference/facts.md). Keys are documented in docs/model.md.
grid:
  bev: {height_m: 64.0, width_m: 64.0, mpp: 0.25}   # 256 x 256 px, centred on the ego
  map: {height_m: 128.0, width_m: 128.0, mpp: 0.5}  # 256 x 256 px, centred on the noisy prior

data:
  image_size: [128, 352]   # H, W after resizing from 1600 x 900
  n_cameras: 6
  noise_m: 30.0            # prior perturbation, uniform in +-30 m per axis
  noise_deg: 30.0          # and +-30 deg
  bev_target: hd_drivable  # HOLO-drivable; "osm_road" for HOLO-road

model:
  name: holo               # holo | holo_ca
  bev_input: camera        # camera | oracle (ground-truth BEV masks in place of camera features)
  feature_dim: 64          # C of Phi_bev and Phi_map
  n_classes: 2
  image_backbone:
    name: efficientnet-b0  # or efficientnet-lite0
    channels: 512          # width of the fused stride-16 camera feature
    weights: null          # local state-dict file, "packaged" (lite0 ImageNet weights), or null
  lift:
    depth: [4.0, 27.0, 1.0]   # metres: start, stop, step (23 bins)
    z_range: [-10.0, 10.0]    # one vertical cell (authors' zbound)
    context_dim: 64
  bev_encoder:
    width: 64              # ResNet-18 stem width
  map_encoder:
    embed_dim: 16          # N: learnable embedding per class -> 2N input channels
    vgg_blocks: 5          # all five VGG16 stages
    decoder_dim: 128
    weights: null          # local torchvision VGG16 state-dict file, or null
  estimator:
    head: homography       # homography | pose
    iterations: 6
    corr_dim: 128          # D of F_bev and F_map
    encoder_width: 64
    radius: 4              # (2r+1)^2 = 81 samples per level, as IHN/HC-Net
    levels: 2              # C and its 2x average-pooled level
    decoder_width: 128
    translation_scale_m: 30.0   # pose head only: output units
    yaw_scale_rad: 0.5236

loss:
  lambda_sem: 1000.0
  lambda_trans: 1.0
  lambda_ori: 10.0
  gamma: 0.85
  pos_weight: 2.13
  translation_norm: squared   # paper Eq. 9: ||t_hat - t||_2^2
  semantic_terms: [bev, map]  # BCE terms in the loss (the paper's loss ablation drops map, then both)

train:
  batch_size: 16
  steps: 180000
  optimizer: adamw
  lr: 3.5e-4
  weight_decay: 5.0e-4
  scheduler: onecycle
  pct_start: 0.05
  anneal_strategy: linear
  grad_clip: 1.0
