# HOLO as the refinement stage of the two-class camera model: the exhaustive search runs during training too
# (model.coarse), so the local-search readout learns from where the search actually lands (its
# errors, not the ±30 m prior) and runs the last 3 iterations of its schedule: windows of ±4 m, then
# ±2 m twice at the coarser correlation level (±2 / ±1 m at the finer), steps of 0.25-1 m and yaws
# ±3.75 then ±1.9°. BEV from the two-class checkpoint (runs/bench/two_class.ckpt, fixed); map encoder
# and estimator start from its own and are fine-tuned. Coarse class models: that checkpoint's
# (holo fit-coarse on its BEV).
# Train: holo train configs/bench/holo_refine.yaml --run-dir RUN
# Measured (docs/benchmark.md, "HOLO's estimator with the local-search readout"): 600 steps leave the
# camera search worse on held-out Helsinki (R@1m 39.84 -> 28.94 %, R@2m 60.81 -> 51.22 %); not shipped.
defaults: [holo_search.yaml]

model:
  coarse:
    enabled: true
    refine_iterations: 3
    road:
      probs:
        - [0.987, 0.942, 0.738, 0.322, 0.094, 0.024, 0.02]
        - [0.974, 0.918, 0.721, 0.342, 0.117, 0.036, 0.01]
        - [0.931, 0.877, 0.706, 0.413, 0.211, 0.106, 0.016]
      marginal: [0.46, 0.224, 0.157]
    building:
      probs:
        - [0.883, 0.341, 0.039, 0.01]
        - [0.974, 0.509, 0.125, 0.049]
        - [0.915, 0.653, 0.414, 0.127]
      marginal: [0.071, 0.32, 0.445]
    rings_m: [10.0, 20.0]

train:
  init_modules: [bev, map_encoder, estimator]
  steps: 600
  lr: 1.0e-4
  val_every: 200
