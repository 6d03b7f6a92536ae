# Benchmark variant: HOLO with a direct 3-DoF pose head, one iteration (paper Table 4, "HOLO(one-iter)
# Pose"); compare with holo_it1.yaml ("HOLO(one-iter) Homo.").
defaults: [holo.yaml]
model:
  estimator: {head: pose, iterations: 1}
