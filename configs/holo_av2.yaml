# HOLO on Argoverse 2 (sensor dataset). The paper's appendix ("Results on the Argoverse Dataset") gives
# results but no cameras, image size or grids, so everything not set here is configs/holo_nuscenes.yaml:
# BEV 64 m at 0.25 m/px, map 128 m at 0.5 m/px, 128x352 network images, +-30 m / +-30 deg priors, the
# model, loss and recipe. Assumed where the paper is silent: all seven ring cameras (6 random ones per
# training sample, as nuScenes trains on 5 of 6), keyframes at 2 Hz (nuScenes' rate), and the HD target
# from the logs' vector-map drivable areas (HOLO-drivable; data.bev_target=osm_road for HOLO-road).
# The appendix's "Miami and Pittsburgh, 13,122 / 5,015 samples" describe Argoverse 1; AV2 has six cities.
# Data layout and frames: docs/data.md ("Argoverse 2").
defaults: [holo_nuscenes.yaml]

data:
  dataset: av2
  n_cameras: 7             # the ring cameras (data.cameras: null); OSM from DATAROOT/osm/<CITY>.osm[.pbf]
  train_cameras: 6
