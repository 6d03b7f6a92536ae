# HOLO on nuScenes with the paper's sizes and recipe (the HOLO paper, CVPR 2026, Sec. 4.2; the
# authors' published train_cfg.json). They are the defaults of holo's config schema
# (src/holo/config/schema.py, keys in docs/model.md): BEV 64 m at 0.25 m/px and map 128 m at 0.5 m/px
# (256 x 256 px each), 128x352 images from 6 cameras, +-30 m / +-30 deg priors, EfficientNet-B0 and
# 23 depth bins (4-27 m), a ResNet-18 BEV encoder, the 5-stage VGG16 map encoder, 6 iterations of the
# homography head, lambda_sem 1000 / trans 1 / ori 10 (degrees), batch 16 for 180k steps of AdamW
# with OneCycle at 3.5e-4. This file names the dataset and, as the paper, starts the image backbone
# from ImageNet EfficientNet-B0 (downloaded once from the efficientnet-pytorch release into torch's
# hub cache; offline: model.image_backbone.weights=PATH of that file, or null to train from scratch).
# Train: holo train configs/holo_nuscenes.yaml data.dataroot=/data/nuscenes
data:
  dataset: nuscenes

model:
  image_backbone:
    weights: imagenet
