# The learned matcher on the shipped camera model's BEV: orienternet.yaml with 128x352 images, its BEV
# perception and map encoder started from the shipped run (holo_img128_bev.yaml) and the BEV kept fixed
# (train.freeze), so what is learned is the matching alone: the 1x1 feature and confidence heads, the
# temperature and the map encoder. Compares with the exhaustive search on the same BEV.
# Measured (docs/benchmark.md): 2,400 steps; better yaw than the search (R@2deg 86.0 vs 77.4 %), worse
# position (R@2m 53.2 vs 60.5 %, APE 7.66 vs 6.83 m).
# Train: holo train configs/bench/orienternet_img128_bev.yaml --run-dir RUN \
#   train.init_checkpoint=runs/v6/holo_img128_bev3/checkpoints/last.ckpt
defaults: [orienternet.yaml]

data:
  image_size: [128, 352]

loss:
  semantic_terms: [map]     # the BEV is fixed: its BCE would have no gradient

train:
  init_modules: [bev, map_encoder]
  freeze: [bev]
  steps: 2400
  val_every: 400
  ckpt_every: 200
  threads: 2
