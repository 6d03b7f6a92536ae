"""Localize one keyframe of a nuScenes-format dataroot with holo's Python API.

    python examples/localize_keyframe.py DATAROOT [--sample 0] [--checkpoint CKPT] [--osm-dir DIR]

The six camera images, their calibration and the true ego pose come from the nuScenes devkit; the
prior is the true pose moved by a GPS-like error (12 m forward, 8 m right, 10 degrees); the OSM map is
the dataroot's own (a ``holo synth`` dataroot) or ``--osm-dir/<location>.osm.pbf`` (real nuScenes).
Prints the estimate, its error against the truth, its confidence and its spread.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from nuscenes.nuscenes import NuScenes
from PIL import Image
from pyquaternion import Quaternion

import holo
from holo.assets import shipped_checkpoint
from holo.data.nuscenes import CAMERAS, NuScenesAdapter
from holo.osm import read_osm, resolve_origin


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataroot")
    p.add_argument("--sample", type=int, default=0, help="index into the dataroot's sample table")
    p.add_argument("--checkpoint", help="default: the shipped model")
    p.add_argument("--osm-dir", help="real nuScenes: the folder of <location>.osm.pbf")
    args = p.parse_args()

    adapter = NuScenesAdapter(args.dataroot, osm_dir=args.osm_dir)
    nusc: NuScenes = adapter.nusc
    sample = nusc.sample[args.sample]
    images, intrinsics, rotations, translations = [], [], [], []
    for cam in CAMERAS:
        sd = nusc.get("sample_data", sample["data"][cam])
        cs = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
        images.append(np.asarray(Image.open(f"{args.dataroot}/{sd['filename']}").convert("RGB")))
        intrinsics.append(cs["camera_intrinsic"])
        rotations.append(Quaternion(cs["rotation"]).rotation_matrix)
        translations.append(cs["translation"])
    ego = nusc.get("ego_pose", nusc.get("sample_data", sample["data"]["CAM_FRONT"])["ego_pose_token"])
    yaw = Quaternion(ego["rotation"]).yaw_pitch_roll[0]
    truth = np.array([ego["translation"][0], ego["translation"][1], yaw])
    c, s = math.cos(yaw), math.sin(yaw)
    prior = truth + np.array([12 * c + 8 * s, 12 * s - 8 * c, math.radians(10)])  # 12 m ahead, 8 m right

    location = nusc.get("log", nusc.get("scene", sample["scene_token"])["log_token"])["location"]
    maps = adapter.location_maps(location, with_hd=False)
    osm = read_osm(maps.osm_path, resolve_origin(maps.origin, maps.offset_m), progress=False)

    localizer = holo.Localizer.from_checkpoint(args.checkpoint or shipped_checkpoint())
    k, rot, trans = np.array(intrinsics), np.array(rotations), np.array(translations)
    res = localizer.localize(images, k, rot, trans, prior, osm)
    x, y, est_yaw = res.pose[0]
    err_m = float(np.hypot(x - truth[0], y - truth[1]))
    err_deg = abs(math.degrees(math.atan2(math.sin(est_yaw - yaw), math.cos(est_yaw - yaw))))
    print(f"prior     x {prior[0]:.2f} m, y {prior[1]:.2f} m, yaw {math.degrees(prior[2]):.2f} deg")
    print(f"estimate  x {x:.2f} m, y {y:.2f} m, yaw {math.degrees(est_yaw):.2f} deg")
    print(f"truth     x {truth[0]:.2f} m, y {truth[1]:.2f} m, yaw {math.degrees(yaw):.2f} deg")
    print(f"error     {err_m:.2f} m, {err_deg:.2f} deg (the prior's: 14.42 m, 10.00 deg)")
    print(f"confidence {res.confidence[0]:.2f}", end="")
    if res.position_std_m is not None:
        along, across = res.position_std_m[0]
        print(f", spread along / across the heading {along:.2f} / {across:.2f} m", end="")
    print()


if __name__ == "__main__":
    main()
