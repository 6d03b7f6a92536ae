# Oracle-BEV HOLO on the synthetic data: the ground-truth BEV masks replace the camera branch (an upper
# bound of the pose estimator, and the fastest way to train it on a CPU). Otherwise holo_synth_cpu.yaml.
defaults: [holo_synth_cpu.yaml]

model:
  bev_input: oracle       # ground-truth BEV masks replace the camera branch
  image_backbone:         # unused without cameras
    name: efficientnet-b0
    weights: null
