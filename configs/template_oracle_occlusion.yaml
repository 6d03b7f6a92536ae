# The non-learned search on perfect BEV seen only as the cameras see it (docs/benchmark.md): BEV pixels
# hidden from all six cameras by the true buildings are unknown (model.template.occlusion,
# holo.geometry.visibility). Perfect BEV holds what no camera sees (building interiors, courtyards and
# streets behind them); this is the search's level with perfect perception of what is in view.
# The class models were refitted over the pixels seen (TemplateMatcher.fit_class_models with
# occlusion, every 7th training sample of the benchmark, as template_oracle.yaml's over all pixels):
# the buildings seen are their façades, so their model differs most.
#   holo eval configs/template_oracle_occlusion.yaml [--json OUT]
defaults: [template_oracle.yaml]

model:
  template:
    occlusion: true
    road: {probs: [0.99, 0.917, 0.683, 0.27, 0.081, 0.021, 0.014], marginal: 0.299}
    building: {probs: [0.474, 0.13, 0.01, 0.01], marginal: 0.013}
