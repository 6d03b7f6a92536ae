"""The Python API: ``Localizer.from_checkpoint(path).localize(images, calibration, prior, osm)``."""

from __future__ import annotations

import warnings
from collections.abc import Hashable
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig
from torch.utils.data import default_collate

from holo.config import grids, map_classes
from holo.data.batch import camera_inputs
from holo.data.calibration import check_camera, check_pose
from holo.data.maps import prior_tile
from holo.errors import InputError
from holo.inference import load_model, resolve_device
from holo.inference.predictor import Prediction, Predictor
from holo.osm import Alignment, OSMMap, read_osm, resolve_origin
from holo.osm.raster import CityRaster


class Localizer:
    """A trained HOLO model with its preprocessing, ready to localize camera rigs on OSM maps."""

    def __init__(self, model, cfg: DictConfig, device: str | torch.device = "cpu") -> None:
        """``model``: a torch model (``holo.models.build_model``) or an ``holo.inference.onnx.OnnxModel``."""
        self.cfg, self.device = cfg, resolve_device(device)
        self.model = model.to(self.device).eval()
        self.predictor = Predictor(self.model, cfg)
        self.bev_grid, self.map_grid = grids(cfg)
        self.image_size = tuple(int(v) for v in cfg.data.image_size)
        self.n_cameras = cfg.data.n_cameras
        self._rasters: dict[tuple, tuple[object, CityRaster]] = {}

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str | torch.device = "cpu") -> Localizer:
        device = resolve_device(device)  # a bad device name is the device's fault, not the file's
        model, cfg = load_model(path, map_location=str(device))
        return cls(model, cfg, device)

    @classmethod
    def from_onnx(cls, path: str | Path, threads: int | None = None) -> Localizer:
        """The model of a ``holo export --onnx`` file (its config is inside), run by onnxruntime."""
        from holo.inference.onnx import OnnxModel

        model = OnnxModel(path, threads)
        return cls(model, model.cfg, "cpu")

    def map_raster(
        self, osm: str | Path | OSMMap | CityRaster, origin: str | tuple[float, float] | None = None
    ) -> CityRaster:
        """The map-input raster of an OSM source (built once per source and kept)."""
        classes = map_classes(self.cfg)
        if isinstance(osm, CityRaster):
            if osm.classes != classes:
                raise InputError(
                    f"the map raster holds classes {list(osm.classes)}; this model reads {list(classes)}"
                )
            return osm
        # An OSMMap is keyed by identity: the cache holds the map too, so its id cannot be reused.
        key = ("map", id(osm)) if isinstance(osm, OSMMap) else ("file", str(Path(osm).resolve()), str(origin))
        if key not in self._rasters:
            source = osm
            if not isinstance(osm, OSMMap):
                if origin is None:
                    raise InputError(f"an origin (city name or 'LAT,LON') is needed to align {osm}")
                osm = read_osm(osm, resolve_origin(origin), progress=False, feature_classes=classes[2:])
            raster = CityRaster.build(osm, self.map_grid.mpp, road_width_m=None, classes=classes)
            self._rasters[key] = (source, raster)
        return self._rasters[key][1]

    def _check(self, name: str, a: np.ndarray, shape: tuple) -> np.ndarray:
        try:
            a = np.asarray(a, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(
                f"{name} must be numbers of shape {list(shape)}, got {type(a).__name__} {a!r:.60}"
            ) from None
        if a.shape[-len(shape) :] != shape or a.ndim not in (len(shape), len(shape) + 1):
            raise InputError(
                f"{name} must be {list(shape)} or [B, {', '.join(map(str, shape))}], got {list(a.shape)}"
            )
        return a if a.ndim == len(shape) + 1 else a[None]

    def sequence(
        self,
        frames: int = 8,
        temperature: float | None = None,
        floor: float | None = None,
        future: int = 0,
    ) -> SequenceLocalizer:
        """A localizer of drives, keyframe by keyframe, each fused with the last ``frames`` of its drive
        and, offline (``future > 0``: ``push`` / ``flush``), with its next ``future`` ones
        (``holo.inference.sequence``; temperature and floor default to the config's ``sequence``, and
        where that leaves them unset to the model's, ``holo.inference.sequence.calibration``)."""
        return SequenceLocalizer(self, frames, temperature, floor, future)

    def localize(
        self,
        images,
        intrinsics,
        sensor2ego_rot,
        sensor2ego_trans,
        prior,
        osm: str | Path | OSMMap | CityRaster,
        origin: str | tuple[float, float] | None = None,
        prior_noise=None,
    ) -> Prediction:
        """Localize B rigs of N cameras: images [B?][N] of HxWx3 uint8 RGB (any size: they are resized
        and cropped exactly as in evaluation; smaller than the network input warns), intrinsics
        [B?, N, 3, 3] of those images, camera -> ego rotation [B?, N, 3, 3] and translation [B?, N, 3],
        prior [B?, 3] (x, y, yaw) in the map frame. ``prior_noise`` [B?, 2] (metres per axis, degrees):
        each prior's own uncertainty, within the model's ``data.noise_m`` / ``noise_deg`` (default:
        those), for a model whose estimate is picked from a pose volume."""
        out, priors = self._run(
            images, intrinsics, sensor2ego_rot, sensor2ego_trans, prior, osm, origin, prior_noise
        )
        return self.predictor.prediction(out, priors, self.map_raster(osm, origin).georeference())

    def _run(
        self,
        images,
        intrinsics,
        sensor2ego_rot,
        sensor2ego_trans,
        prior,
        osm: str | Path | OSMMap | CityRaster,
        origin: str | tuple[float, float] | None = None,
        prior_noise=None,
    ) -> tuple[dict, np.ndarray]:
        """The model's output for the inputs of ``localize``, and the priors [B, 3]."""
        n = self.n_cameras
        k = self._check("intrinsics", intrinsics, (n, 3, 3))
        rot = self._check("sensor2ego_rot", sensor2ego_rot, (n, 3, 3))
        trans = self._check("sensor2ego_trans", sensor2ego_trans, (n, 3))
        priors = self._check("prior", prior, (3,))
        check_camera(k, rot, trans, "calibration")
        check_pose(priors, "prior")
        if isinstance(images, np.ndarray) and images.ndim in (3, 4):
            images = images[None]  # one rig of N images (HxWx3 or, to be refused below, HxW)
        elif not isinstance(images, np.ndarray) and len(images) and isinstance(images[0], np.ndarray):
            images = [images]
        b = len(priors)
        if not (len(images) == b == len(k) == len(rot) == len(trans)):
            raise InputError(
                f"batch sizes differ: {len(images)} image sets, {b} priors, {len(k)} calibrations"
            )
        raster = self.map_raster(osm, origin)
        samples = []
        for i in range(b):
            if len(images[i]) != n:
                raise InputError(f"expected {n} camera images per rig, got {len(images[i])}")
            rig = [np.asarray(img) for img in images[i]]
            for img in rig:
                if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or min(img.shape[:2]) == 0:
                    raise InputError(
                        f"images must be non-empty HxWx3 uint8 RGB arrays, got {img.shape} {img.dtype}"
                    )
                if img.shape[0] < self.image_size[0] or img.shape[1] < self.image_size[1]:
                    warnings.warn(
                        f"image of {img.shape[1]}x{img.shape[0]} px is smaller than the network input "
                        f"{self.image_size[1]}x{self.image_size[0]}: it is upsampled",
                        stacklevel=2,
                    )
            sample = camera_inputs(rig, k[i], rot[i], trans[i], self.image_size)
            tile = prior_tile(raster, priors[i], self.map_grid, f"the OSM map {raster.bounds}")
            # The prior's world pose orients the search's box support (holo.models.pose_volume).
            samples.append(
                {
                    **sample,
                    "map": torch.from_numpy(tile.astype(np.float32)),
                    "pose_prior": torch.as_tensor(priors[i], dtype=torch.float64),
                }
            )
        batch = {key: v.to(self.device) for key, v in default_collate(samples).items()}
        noise = None
        if prior_noise is not None:
            noise = self._check("prior_noise", prior_noise, (2,))
            if len(noise) == 1 < b:
                noise = np.repeat(noise, b, 0)
            if len(noise) != b:
                raise InputError(f"prior_noise: {len(noise)} rows for {b} priors")
            noise = torch.from_numpy(noise)
        return self.predictor.outputs(batch, noise), priors


class SequenceLocalizer:
    """Localizes a drive's keyframes in time order, each fused with the search posteriors of the last
    ``frames`` keyframes of the same drive, carried by the odometry (``Localizer.sequence``): online
    with ``localize``, or smoothed offline with the next ``future`` keyframes too (``push``, ``flush``)."""

    def __init__(
        self,
        localizer: Localizer,
        frames: int,
        temperature: float | None,
        floor: float | None,
        future: int = 0,
    ) -> None:
        self.localizer = localizer
        self.fusion = localizer.predictor.fusion(frames, future, temperature, floor)
        # The priors and map alignments of keyframes pushed, not yet returned.
        self._pending: dict[Hashable, tuple[np.ndarray, Alignment | None]] = {}

    def localize(
        self,
        drive: str,
        images,
        intrinsics,
        sensor2ego_rot,
        sensor2ego_trans,
        prior,
        odometry,
        osm: str | Path | OSMMap | CityRaster,
        origin: str | tuple[float, float] | None = None,
    ) -> Prediction:
        """One keyframe of ``drive`` (a new name starts a new drive): the arguments of
        ``Localizer.localize`` for one rig, plus its odometry pose [3] (x, y, yaw in any frame fixed for
        the drive). ``confidence`` grows with the fused posterior's margin (``SequenceFusion.outputs``).
        Online only: with ``future > 0`` use ``push`` and ``flush``."""
        if self.fusion.future:
            raise InputError(
                "a sequence with future > 0 waits for the next keyframes: use push/flush, not localize"
            )
        ((_, result),) = self.push(
            None, drive, images, intrinsics, sensor2ego_rot, sensor2ego_trans, prior, odometry, osm, origin
        )
        return result

    def push(
        self,
        key: Hashable,
        drive: str,
        images,
        intrinsics,
        sensor2ego_rot,
        sensor2ego_trans,
        prior,
        odometry,
        osm: str | Path | OSMMap | CityRaster,
        origin: str | tuple[float, float] | None = None,
    ) -> list[tuple[Hashable, Prediction]]:
        """One keyframe, named ``key``, with the arguments of ``localize`` -> ``(key, result)`` of every
        keyframe now complete: the one ``future`` keyframes back, and first the previous drive's
        pending ones when ``drive`` changes. ``flush`` after a drive's last keyframe returns the rest."""
        odo = self.localizer._check("odometry", odometry, (3,))
        check_pose(odo, "odometry")  # a NaN would drop the keyframe out of the fusion unseen
        if len(odo) != 1 or len(self.localizer._check("prior", prior, (3,))) != 1:
            raise InputError("a sequence localizes one rig at a time: prior and odometry must be [3]")
        if key in self._pending:
            raise InputError(f"keyframe key {key!r} is already pending in this sequence")
        out, prior_t = self.localizer._run(
            images, intrinsics, sensor2ego_rot, sensor2ego_trans, prior, osm, origin
        )
        self._pending[key] = (prior_t, self.localizer.map_raster(osm, origin).georeference())
        ready = self.fusion.push(
            key, drive, out["pose_volume"][0], torch.from_numpy(prior_t[0]), torch.from_numpy(odo[0])
        )
        return self._results(ready)

    def flush(self) -> list[tuple[Hashable, Prediction]]:
        """The pending keyframes of the drive, fused with the next keyframes they have; then a new drive."""
        return self._results(self.fusion.flush())

    def _results(self, ready: list[tuple[Hashable, torch.Tensor]]) -> list[tuple[Hashable, Prediction]]:
        if not ready:
            return []
        keys, pose, margin, spread = self.fusion.estimates(ready)
        results = []
        for i, key in enumerate(keys):
            fused = self.fusion.outputs(pose[i : i + 1], margin[i : i + 1], spread[i : i + 1])
            prior_t, alignment = self._pending.pop(key)
            results.append((key, self.localizer.predictor.prediction(fused, prior_t, alignment)))
        return results
