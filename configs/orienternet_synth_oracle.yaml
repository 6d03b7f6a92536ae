# OrienterNet-style learned exhaustive matching (model.name: orienternet) on ground-truth BEV masks:
# the learned matcher's upper bound, as holo_synth_oracle.yaml is HOLO's; the matcher as
# orienternet_synth_cpu.yaml. Keys: docs/model.md.
defaults: [holo_synth_oracle.yaml]

model:
  name: orienternet
  estimator:
    iterations: 1           # one estimate per sample (the inherited HOLO estimator section is unused)
