# Benchmark variant: HOLO with the local-search readout (holo_oracle_search.yaml) on the shipped camera
# model's BEV: the BEV network comes from the shipped checkpoint and stays fixed, the map encoder and
# the estimator are trained. Images at the shipped model's 128x352.
defaults: [holo.yaml]
data:
  image_size: [128, 352]
model:
  estimator:
    readout: search
loss:
  translation_norm: euclidean
train:
  init_checkpoint: src/holo/assets/holo_synth_helsinki.ckpt
  init_modules: [bev]
  freeze: [bev]
