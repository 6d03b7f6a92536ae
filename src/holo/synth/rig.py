"""Camera rigs with intrinsics scaled to the rendered image size: nuScenes (log n015, Singapore) and
Argoverse 2 (``av2_rig``: the seven ring cameras of one published log, see ``_AV2_54BC``).

nuScenes extrinsics (sensor -> ego, rotation quaternion [w, x, y, z]) and intrinsics (fx = fy, cx, cy at
1600x900) are the published nuScenes calibration (nuScenes, CC BY-NC-SA 4.0: the
``calibrated_sensor`` table of v1.0-mini, https://www.nuscenes.org/). Camera frames are OpenCV-like (x right, y down, z forward) and pixel
centres lie at integer coordinates, as in the nuScenes devkit's ``view_points``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from holo.errors import InputError

#: Size of the real nuScenes images the intrinsics refer to (width, height).
NUSCENES_IMAGE_SIZE = (1600, 900)

#: channel: (translation xyz m, rotation wxyz, (f, cx, cy) at 1600x900).
_N015: dict[
    str, tuple[tuple[float, float, float], tuple[float, float, float, float], tuple[float, float, float]]
] = {
    "CAM_FRONT": (
        (1.70079118954, 0.0159456324149, 1.51095763913),
        (0.4998015430569128, -0.5030316162024876, 0.4997798114386805, -0.49737083824542755),
        (1266.417203046554, 816.2670197447984, 491.50706579294757),
    ),
    "CAM_FRONT_RIGHT": (
        (1.5508477543, -0.493404796419, 1.49574800619),
        (0.2060347966337182, -0.2026940577919598, 0.6824507824531167, -0.6713610884174485),
        (1260.8474446004698, 807.968244525554, 495.3344268742088),
    ),
    "CAM_BACK_RIGHT": (
        (1.0148780988, -0.480568219723, 1.56239545128),
        (0.12280980120078765, -0.132400842670559, -0.7004305821388234, 0.690496031265798),
        (1259.5137405846733, 807.2529053838625, 501.19579884916527),
    ),
    "CAM_BACK": (
        (0.0283260309358, 0.00345136761476, 1.57910346144),
        (0.5037872666382278, -0.49740249788611096, -0.4941850223835201, 0.5045496097725578),
        (809.2209905677063, 829.2196003259838, 481.77842384512485),
    ),
    "CAM_BACK_LEFT": (
        (1.03569100218, 0.484795032713, 1.59097014818),
        (0.6924185592174665, -0.7031619420114925, -0.11648342771943819, 0.11203317912370753),
        (1256.7414812095406, 792.1125740759628, 492.7757465151356),
    ),
    "CAM_FRONT_LEFT": (
        (1.52387798135, 0.494631336551, 1.50932822144),
        (0.6757265034669446, -0.6736266522251881, 0.21214015046209478, -0.21122827103904068),
        (1272.5979470598488, 826.6154927353808, 479.75165386361925),
    ),
}

#: Camera channels in nuScenes order.
CAMERA_CHANNELS: tuple[str, ...] = (
    "CAM_FRONT",
    "CAM_FRONT_RIGHT",
    "CAM_BACK_RIGHT",
    "CAM_BACK",
    "CAM_BACK_LEFT",
    "CAM_FRONT_LEFT",
)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera of the rig: sensor -> ego extrinsics and 3x3 intrinsics for ``width x height``."""

    channel: str
    translation: np.ndarray  # [3] metres, camera centre in the ego frame
    rotation_wxyz: np.ndarray  # [4] camera -> ego
    intrinsic: np.ndarray  # [3, 3]
    width: int
    height: int

    @property
    def rotation_matrix(self) -> np.ndarray:
        """[3, 3] camera -> ego rotation."""
        w, x, y, z = self.rotation_wxyz
        return Rotation.from_quat([x, y, z, w]).as_matrix()

    def pixel_rays(self) -> np.ndarray:
        """[H, W, 3] unit ray directions in the ego frame through every pixel centre."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        pix = np.stack([u, v, np.ones_like(u)], -1)
        d_cam = pix @ np.linalg.inv(self.intrinsic).T
        d_ego = d_cam @ self.rotation_matrix.T
        return d_ego / np.linalg.norm(d_ego, axis=-1, keepdims=True)


def scale_intrinsic(intrinsic: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """Intrinsics of an image resized by (sx, sy), pixel centres at integer coordinates.

    A pixel centre c maps to (c + 0.5) * s - 0.5 under resizing, hence the half-pixel terms.
    """
    k = np.array(intrinsic, dtype=np.float64)
    k[0, 0] *= sx
    k[1, 1] *= sy
    k[0, 2] = (k[0, 2] + 0.5) * sx - 0.5
    k[1, 2] = (k[1, 2] + 0.5) * sy - 0.5
    return k


def nuscenes_rig(width: int = 800, height: int = 450) -> list[Camera]:
    """The six n015 cameras with intrinsics scaled from 1600x900 to ``width x height``."""
    if width <= 0 or height <= 0:
        raise InputError(f"image size must be positive, got {width}x{height}")
    sx, sy = width / NUSCENES_IMAGE_SIZE[0], height / NUSCENES_IMAGE_SIZE[1]
    cams = []
    for ch in CAMERA_CHANNELS:
        t, q, (f, cx, cy) = _N015[ch]
        k = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
        cams.append(Camera(ch, np.array(t), np.array(q), scale_intrinsic(k, sx, sy), width, height))
    return cams


#: Size of the real Argoverse 2 ring images (width, height): landscape, except ring_front_center (portrait).
AV2_IMAGE_SIZE = (2048, 1550)
AV2_PORTRAIT = "ring_front_center"

#: camera: (translation xyz m, rotation wxyz, (f, cx) at the real image size) of the example log
#: 54bc6dbc-ebfb-3fba-b5b3-57f88b4b79ca printed in the av2-api guide (guide/src/datasets/sensor.md,
#: Argoverse 2 Sensor Dataset, CC BY-NC-SA 4.0). The guide's table cuts off cy; it is taken as the
#: image centre (an approximation). Optical axes at about 0, +-45, +-99 and +-153 deg of yaw.
_AV2_54BC: dict[
    str, tuple[tuple[float, float, float], tuple[float, float, float, float], tuple[float, float]]
] = {
    "ring_front_center": (
        (1.631216, -0.000779, 1.432780),
        (0.502809, -0.499689, 0.500147, -0.497340),
        (1773.504272, 775.826693),
    ),
    "ring_front_left": (
        (1.550015, 0.197539, 1.431329),
        (0.635526, -0.671957, 0.275463, -0.262107),
        (1682.010713, 1025.068254),
    ),
    "ring_front_right": (
        (1.554057, -0.194171, 1.430575),
        (0.264354, -0.278344, 0.671740, -0.633567),
        (1684.834479, 1024.373455),
    ),
    "ring_side_left": (
        (1.310427, 0.267904, 1.433233),
        (0.684152, -0.724938, -0.058345, 0.054735),
        (1684.902403, 1027.822264),
    ),
    "ring_side_right": (
        (1.310236, -0.273345, 1.435529),
        (-0.053810, 0.056105, 0.727113, -0.682103),
        (1682.936559, 1024.948976),
    ),
    "ring_rear_left": (
        (1.104117, 0.124369, 1.446070),
        (0.600598, -0.603227, -0.371096, 0.371061),
        (1686.494558, 1025.655905),
    ),
    "ring_rear_right": (
        (1.103432, -0.128317, 1.428135),
        (-0.368149, 0.369885, 0.603626, -0.602733),
        (1683.375120, 1024.381124),
    ),
}


def av2_rig(width: int = 512, height: int = 388) -> list[Camera]:
    """The seven Argoverse 2 ring cameras (in ``holo.data.av2.RING_CAMERAS`` order) of one published log,
    intrinsics scaled from the real sizes: ``width x height`` is the landscape cameras' size, the
    portrait ring_front_center gets ``height x width``. Translations are in AV2's egovehicle frame,
    whose origin is the rear axle's centre (above the ground, unlike nuScenes')."""
    if width <= 0 or height <= 0:
        raise InputError(f"image size must be positive, got {width}x{height}")
    cams = []
    for ch, (t, q, (f, cx)) in _AV2_54BC.items():
        portrait = ch == AV2_PORTRAIT
        real_w, real_h = AV2_IMAGE_SIZE[::-1] if portrait else AV2_IMAGE_SIZE
        w, h = (height, width) if portrait else (width, height)
        k = np.array([[f, 0.0, cx], [0.0, f, real_h / 2.0], [0.0, 0.0, 1.0]])
        k = scale_intrinsic(k, w / real_w, h / real_h)
        cams.append(Camera(ch, np.array(t), np.array(q), k, w, h))
    return cams
