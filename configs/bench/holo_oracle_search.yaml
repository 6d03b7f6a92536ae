# Benchmark variant: HOLO on ground-truth BEV masks (holo_oracle.yaml) with the local-search readout of
# the correlation in place of the paper's 4-corner regression (docs/model.md, "Readouts"): each of the
# 6 iterations scores pose offsets from the same lookup, coarse to fine. Its loss adds the candidates'
# NLL of the true pose and measures translation in metres, not squared metres (a wrong mode 20 m away
# would otherwise take the whole clipped gradient).
defaults: [holo_oracle.yaml]
model:
  estimator:
    readout: search
loss:
  translation_norm: euclidean
