# holo_img128_bev.yaml with the camera frustum's depth bins extended from 4-27 m to 4-45 m, so the BEV
# reaches the corners of its 64 m grid: the search on perfect BEV seen only within 27 m loses 13.5
# points of R@2m and 4 m of APE against the whole grid (docs/benchmark.md).
# Measured: no gain over the two-class model after 2,700 BEV-stage steps (docs/benchmark.md).
# Train (BEV stage) from the two-class model's run, its depth head grown to 41 bins:
#   holo train configs/bench/holo_img128_bev45.yaml --run-dir RUN train.init_checkpoint=GROWN.ckpt
defaults: [holo_img128_bev.yaml]

model:
  lift:
    depth: [4.0, 45.0, 1.0]
