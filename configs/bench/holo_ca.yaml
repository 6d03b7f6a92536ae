# Benchmark variant: HOLO-CA, cross-attention fusion with the homography head, one iteration (paper
# Table 4, "HOLO-CA Homo."). Token widths scaled down with the rest of the CPU model (the 4x4 patches
# give 32 x 32 tokens on the 128 px grids).
defaults: [holo.yaml]
model:
  name: holo_ca
  estimator: {iterations: 1}
  ca:
    embed_dim: 64
    token_dim: 48
