# A BEV-only stage on top of holo_img128.yaml: the camera BEV segmentation trained alone
# (train.stage=bev: BCE on the BEV, the map encoder and estimator untouched), validated with the
# exhaustive search (model.coarse) that holo's camera models use, with class models refitted by
# `holo fit-coarse` to holo_img128's BEV. Why: in the full loss the pose terms (1e3-4e3) outweigh the
# weighted BEV BCE (~300) and take most of the gradient norm clipped at 1.0.
# Train: holo train configs/bench/holo_img128_bev.yaml --run-dir RUN \
#   train.init_checkpoint=runs/v3/holo_img128/checkpoints/last.ckpt
defaults: [holo_img128.yaml]

model:
  coarse:
    enabled: true
    refine_iterations: 0
    road: {probs: [0.835, 0.793, 0.666, 0.456, 0.29, 0.193, 0.058], marginal: 0.225}
    building: {probs: [0.909, 0.663, 0.44, 0.127], marginal: 0.411}

train:
  stage: bev
  steps: 1800
  val_every: 450
  threads: 2
