# Non-learned baseline on holo's synthetic benchmark: exhaustive search of the ground-truth BEV masks
# over the SD-map tile (holo.models.template, docs/model.md "Template matcher"). No weights:
#   holo eval configs/template_oracle.yaml [--limit N] [--json OUT]
# With a trained camera model's predicted BEV instead of the oracle:
#   holo eval configs/template_oracle.yaml model.bev_input=camera model.template.bev_checkpoint=CKPT
defaults: [bench/holo.yaml]

model:
  name: template
  bev_input: oracle
  estimator:
    iterations: 1            # one estimate per sample (the inherited HOLO sections are unused)
  template:
    yaw_step_deg: 1.0        # candidate yaws every step over ±(data.noise_deg + yaw_margin_deg)
    yaw_margin_deg: 3.0
    translation_margin_m: 3.0  # translations: every map cell within data.noise_m·√2 + margin of the centre
    yaw_chunk: 16            # yaws per FFT batch (memory)
    visible_m: null          # BEV pixels beyond this distance from the ego are unknown (a sensor's range;
                             # 27 reproduces the camera model's depth range, docs/benchmark.md)
    bev_checkpoint: null     # a holo camera checkpoint: match its predicted BEV (model.bev_input: camera)
    # P(BEV class | map) by distance to the map's pixels of the class (probs[k]: within bands_m[k],
    # probs[-1]: beyond), and the marginal π of the null model; fitted on the benchmark's training split
    # (TemplateMatcher.fit_class_models, docs/model.md).
    road: {bands_m: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], probs: [0.99, 0.917, 0.682, 0.267, 0.079, 0.02, 0.01], marginal: 0.18}
    building: {bands_m: [0.0, 1.0, 3.0], probs: [0.974, 0.254, 0.032, 0.069], marginal: 0.358}
