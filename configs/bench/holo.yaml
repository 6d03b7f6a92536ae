# holo's synthetic benchmark (docs/benchmark.md): HOLO at CPU size (../holo_synth_cpu.yaml) trained on
# synthetic Helsinki with train and validation drives in areas 300 m apart. Every variant in this
# folder extends this file and changes one thing; all share the data, seed, steps and batch.
# Data:  holo synth --osm src/holo/assets/helsinki.osm.pbf --out data/bench-helsinki --scenes 60 --seed 7 \
#          --image-size 352x198 --val-area 0.35 --area-gap 300
# Train: holo train configs/bench/holo.yaml --run-dir runs/bench/holo
defaults: [../holo_synth_cpu.yaml]

data:
  dataset: nuscenes
  dataroot: data/bench-helsinki
  version: v1.0-holo

train:
  steps: 700
  num_workers: 1
  val_every: 100
  limit_val_batches: 10
  ckpt_every: 100
  accelerator: cpu
  threads: 1               # two variants train side by side on a 2-core machine
