# holo_img128_bev.yaml with the camera feature at stride 8 instead of 16 (model.image_backbone.stride):
# 16x44 frustum rays per camera instead of 8x22, so each ray covers ~1.5 deg of the image instead of
# ~3 deg. Why: the search on perfect BEV loses most between 27 and 45 m, where a stride-16 cell row
# spans everything from ~24 m to the horizon. The stride-8 branch starts at zero, so training starts
# from the two-class camera model's BEV.
# Measured: no gain over the two-class model after 1,400 BEV-stage steps (docs/benchmark.md).
# Train (BEV stage) from the two-class model (runs/bench/two_class.ckpt, README "Made by"):
#   holo train configs/bench/holo_img128_bev_s8.yaml --run-dir RUN \
#     train.init_checkpoint=runs/bench/two_class.ckpt
defaults: [holo_img128_bev.yaml]

model:
  image_backbone:
    stride: 8

train:
  init_new: [bev.backbone.fine]
