# Benchmark variant: HOLO with one iteration (paper Table 5, "1").
defaults: [holo.yaml]
model:
  estimator: {iterations: 1}
