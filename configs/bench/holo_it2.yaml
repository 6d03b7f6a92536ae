# Benchmark variant: HOLO with two iterations (paper Table 5, "2").
defaults: [holo.yaml]
model:
  estimator: {iterations: 2}
