# The camera BEV trained through the exhaustive search (train.stage=search, holo's addition): the BEV
# BCE plus loss.lambda_search times the NLL of the true pose under the search's posterior
# softmax(LLR / loss.search_temperature) over every candidate, with the search's class models fixed.
# Why: the shipped search's misses are confident (the true pose scores a median 194 nats below the
# winner); BCE weighs every BEV pixel alike, this loss weighs them by what moves the ranking.
# Class models: `holo fit-coarse` on runs/v9/bev_extra (the BEV stage on 135 training drives).
# Train: holo train configs/bench/holo_img128_search.yaml --run-dir RUN \
#   train.init_checkpoint=runs/v9/bev_extra/checkpoints/last.ckpt "data.extra_train_roots=[data/bench-helsinki-extra]"
# then refit the class models to the new BEV (`holo fit-coarse`).
# Measured (docs/benchmark.md): 800 steps from runs/v9/bev_extra did not move held-out Helsinki
# (R@2m 58.37 against 60.49 %, APE 6.92 against 7.08 m); not shipped.
defaults: [holo_img128_bev.yaml]

model:
  coarse:
    rings_m: [10.0, 20.0]
    road:
      probs:
        - [0.987, 0.939, 0.726, 0.309, 0.09, 0.024, 0.02]
        - [0.97, 0.912, 0.707, 0.331, 0.114, 0.037, 0.01]
        - [0.914, 0.855, 0.68, 0.391, 0.198, 0.099, 0.015]
      marginal: [0.457, 0.222, 0.152]
    building:
      probs:
        - [0.868, 0.314, 0.033, 0.01]
        - [0.974, 0.514, 0.124, 0.05]
        - [0.916, 0.658, 0.425, 0.13]
      marginal: [0.069, 0.32, 0.448]

loss:
  lambda_search: 10.0  # equal gradient norm with the weighted BCE at the default T = 30 (one batch)

train:
  stage: search
  steps: 800
  val_every: 200
