# Benchmark variant: HOLO without the map semantic loss (paper appendix, loss ablation, second row).
defaults: [holo.yaml]
loss:
  semantic_terms: [bev]
