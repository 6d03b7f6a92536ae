# The two-class camera BEV taught the seven feature classes of docs/osm.md (map.classes below), on
# Helsinki and three procedural kinds of city: the shipped model's BEV. The BEV stage (train.stage=bev)
# from the two-class checkpoint (runs/bench/two_class.ckpt, README "Made by"), its segmentation head and map embedding grown from two classes to nine (train.init_new:
# the trained classes keep their weights). Validated with the exhaustive search on the nine classes;
# the class models are then refitted with `holo fit-coarse`.
# Data (352x198 renders, docs/benchmark.md "A richer map"): data/bench-helsinki (the benchmark), and the training drives of procedural us-grid (seed 31),
# suburb (32) and industrial (33) cities.
# Train: holo train configs/bench/holo_rich_bev.yaml --run-dir RUN
defaults: [holo_img128_bev.yaml]

map:
  classes: [road, building, footway, crossing, parking, green, barrier, tree, pole]

model:
  estimator:
    readout: search  # the two-class model's estimator's (not trained here)
  coarse:
    rings_m: [10.0, 20.0]

data:
  extra_train_roots: [data/train-us-grid-31, data/train-suburb-32, data/train-industrial-33]

loss:
  translation_norm: euclidean
  # sqrt(negatives / positives) of each class in Helsinki's training BEV targets (road: 2.2, close to
  # pos_weight's 2.13, which road and building keep)
  class_pos_weight: {footway: 3.0, crossing: 8.2, parking: 11.1, green: 3.6, barrier: 10.2, tree: 11.6,
                     pole: 35.6}

train:
  init_checkpoint: runs/bench/two_class.ckpt
  init_new: [bev.seg_head, map_encoder.embedding, map_encoder.features.0, map_encoder.seg_head]
  steps: 1200
  val_every: 400
