# Benchmark variant: oracle BEV, the ground-truth BEV masks replace the camera branch (an upper bound
# of the pose estimator; not in the paper).
defaults: [holo.yaml]
model:
  bev_input: oracle
