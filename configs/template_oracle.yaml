# Non-learned baseline on holo's synthetic benchmark: exhaustive search of the ground-truth BEV masks
# over the SD-map tile (holo.models.template, docs/model.md "Template matcher"), with
# model.template's defaults: yaws every 1 deg over +-(data.noise_deg + 3), every map cell within
# data.noise_m * sqrt(2) + 3 m, the class models fitted on the benchmark's training split. No weights:
#   holo eval configs/template_oracle.yaml [--limit N] [--json OUT]
# With a trained camera model's predicted BEV instead of the oracle:
#   holo eval configs/template_oracle.yaml model.bev_input=camera model.template.bev_checkpoint=CKPT
# With the BEV seen only within a sensor's range (27 m: the camera model's depth bins):
#   holo eval configs/template_oracle.yaml model.template.visible_m=27
defaults: [bench/holo.yaml]

model:
  name: template
  bev_input: oracle
  estimator:
    iterations: 1            # one estimate per sample (the inherited HOLO sections are unused)
