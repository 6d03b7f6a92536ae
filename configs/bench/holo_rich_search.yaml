# HOLO's estimator (search readout) on the nine-class camera BEV of holo_rich_bev.yaml: that run's BEV
# network stays fixed; its map encoder (the two-class model's grown to nine classes, computing the
# two-class features until trained) and the two-class model's estimator are fine-tuned on the same data,
# so that HOLO alone reads the richer map. Validated from the ±30 m prior (model.coarse off). The
# shipped checkpoint is this run's last one with its class models fitted (README, "Made by").
# Train: holo train configs/bench/holo_rich_search.yaml --run-dir RUN [train.init_checkpoint=CKPT]
defaults: [holo_search.yaml]

map:
  classes: [road, building, footway, crossing, parking, green, barrier, tree, pole]

data:
  extra_train_roots: [data/train-us-grid-31, data/train-suburb-32, data/train-industrial-33]

train:
  init_checkpoint: runs/bench/rich_bev/checkpoints/last.ckpt  # holo_rich_bev.yaml's run
  init_modules: [bev, map_encoder, estimator]
  steps: 500
  lr: 1.0e-4
  val_every: 250
  ckpt_every: 50
  threads: 2
