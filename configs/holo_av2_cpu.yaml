# configs/holo_synth_cpu.yaml (HOLO sized for a CPU: 64x176 images, BEV and map 128x128 px) on an
# Argoverse 2 sensor-dataset root, e.g. one written by `holo synth --format av2`. Data settings as
# configs/holo_av2.yaml.
defaults: [holo_synth_cpu.yaml]

data:
  dataset: av2
  n_cameras: 7
  train_cameras: 6
