# Benchmark variant: HOLO with the local-search readout (holo_oracle_search.yaml) on the two-class camera
# model's BEV (runs/bench/two_class.ckpt: the two-class model that README's "Made by" builds first):
# its BEV network stays fixed, the map encoder and the estimator are
# trained. Images at 128x352.
defaults: [holo.yaml]
data:
  image_size: [128, 352]
model:
  estimator:
    readout: search
loss:
  translation_norm: euclidean
train:
  init_checkpoint: runs/bench/two_class.ckpt
  init_modules: [bev]
  freeze: [bev]
