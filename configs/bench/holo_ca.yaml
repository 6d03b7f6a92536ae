# Benchmark variant: HOLO-CA, cross-attention fusion with the homography head, one iteration (paper
# Table 4, "HOLO-CA Homo."). Token widths scaled down with the rest of the CPU model.
defaults: [holo.yaml]
model:
  name: holo_ca
  estimator: {head: homography, iterations: 1}
  ca:
    patch: 4               # 4x4 patch embedding, stride 4 -> 32 x 32 tokens on the 128 px grids
    embed_dim: 64
    token_dim: 48
    layers: 3
    heads: 1
    warp: true
