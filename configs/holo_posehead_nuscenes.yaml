# HOLO with a direct 3-DoF pose head in place of the homography head and no iterations (the paper's
# head ablation); otherwise holo_nuscenes.yaml. The head's output units follow the prior's range
# (model.estimator.translation_scale_m, yaw_scale_rad). Keys: docs/model.md.
defaults: [holo_nuscenes.yaml]

model:
  estimator:
    head: pose
    iterations: 1
