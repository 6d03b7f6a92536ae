# The benchmark's learned matcher: holo.yaml's data, BEV perception, map encoder and training recipe
# with OrienterNet-style exhaustive matching (model.orienternet's defaults) in place of HOLO's
# estimator (docs/model.md, "Learned matcher").
# Train: holo train configs/bench/orienternet.yaml --run-dir runs/bench/orienternet
defaults: [holo.yaml]

model:
  name: orienternet
  estimator:
    iterations: 1           # one estimate per sample (the inherited HOLO estimator section is unused)
