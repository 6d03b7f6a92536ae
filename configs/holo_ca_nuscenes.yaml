# HOLO-CA (paper appendix A): attention fusion (model.ca: 4x4 patches, 256-channel embedding, 96-wide
# tokens, 3 self/cross-attention layers, warping between iterations) in place of correlation;
# otherwise the paper's sizes and recipe as holo_nuscenes.yaml. Keys: docs/model.md.
defaults: [holo_nuscenes.yaml]

model:
  name: holo_ca
  estimator:
    iterations: 1          # appendix table: 1 (109.10 GFLOPs) or 2 with warping
