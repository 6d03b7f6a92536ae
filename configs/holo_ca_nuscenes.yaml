# HOLO-CA (paper appendix A): attention fusion in place of correlation; otherwise the paper's sizes
# and recipe as in holo_nuscenes.yaml (HOLO-paper.tex Sec. 4.2, facts.md). Keys: docs/model.md.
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
  name: holo_ca            # holo | holo_ca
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
    iterations: 1          # appendix table: 1 (109.10 GFLOPs) or 2 with warping
    decoder_width: 128
    translation_scale_m: 30.0   # pose head only: output units
    yaw_scale_rad: 0.5236
  ca:
    patch: 4               # 4x4 patch embedding, stride 4 -> 64 x 64 tokens
    embed_dim: 256         # patch embedding channels
    token_dim: 96          # query/key/value width
    layers: 3              # self- then cross-attention, 3 times
    heads: 1
    warp: true             # re-warp Phi_bev by the estimate between iterations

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
