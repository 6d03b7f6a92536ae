# OrienterNet-style learned exhaustive matching (model.name: orienternet) from the cameras, with
# holo_synth_cpu.yaml's BEV perception and map encoder: the paper's matching baseline. The matcher is
# model.orienternet's defaults: unit 8-d features matched by cosine similarity at a learned
# temperature, yaws every 2 deg and every map pixel of the prior's range, the pose volume's NLL
# weighted by loss.lambda_nll = 100. Keys: docs/model.md.
defaults: [holo_synth_cpu.yaml]

model:
  name: orienternet
  estimator:
    iterations: 1           # one estimate per sample (the inherited HOLO estimator section is unused)
