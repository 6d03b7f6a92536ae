# The shipped demo model: HOLO at CPU size (configs/holo_synth_cpu.yaml) trained on holo's synthetic
# Helsinki dataset. Regenerate the data and train with:
#   holo synth --osm tests/data/helsinki.osm.pbf --out data/synth-helsinki --scenes 48 --seed 1 --image-size 352x198
#   holo train configs/holo_synth_helsinki.yaml
defaults: [holo_synth_cpu.yaml]

seed: 0

data:
  dataset: nuscenes
  dataroot: data/synth-helsinki
  version: v1.0-holo
  osm_dir: null
  cache_dir: null          # default: DATAROOT/holo/cache
  train_split: train
  val_split: val
  train_cameras: 5
  road_width_m: 5.0
  on_error: raise
  augment:
    resize_lim: [0.877, 1.023]
    bot_pct_lim: [0.0, 0.22]
    rot_lim_deg: [-5.4, 5.4]
    flip: true

train:
  batch_size: 4
  steps: 3000
  num_workers: 1
  val_every: 500
  limit_val_batches: 25
  ckpt_every: 250
  log_every: 10
  accelerator: cpu
  devices: 1
  num_nodes: 1
  strategy: auto
  precision: 32-true
  accumulate: 1
  threads: null           # torch CPU threads (null: torch default)
