"""One path from a batch to holo's estimates, for every entry point and model kind.

``Predictor(model, cfg)`` runs a model (torch, or ``holo.inference.onnx.OnnxModel``) on a batch
(``holo.data.batch.SHAPES``) and completes its outputs the same way wherever they are read: the
confidence (the model's own, else the convergence of its iterates), the position spread of a pose
volume's posterior with the configured systematic floor, and the sequence fusion calibrated from the
config. ``Prediction`` is the typed result the Python API returns; ``holo eval`` reads the completed
output dict (it also scores per stage and the segmentations).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from holo.errors import InputError
from holo.inference.poses import confidence_from_iterates, world_poses
from holo.inference.sequence import SequenceFusion, calibration, search_volume, spread_floor, with_spread
from holo.models.pose_volume import batch_prior_yaw
from holo.osm.align import Alignment


@dataclass
class Prediction:
    """Estimates for B keyframes, numpy float64. World frame: the map's metric frame (ENU metres of
    the OSM origin, or an AV2 city frame), yaw in radians counter-clockwise from east; tile frame: the
    prior's heading-up map tile (docs/conventions.md).

    Fields:
        pose: [B, 3] the final estimate (x m, y m, yaw rad), world frame.
        per_iteration: [B, S, 3] the estimate after each stage (``model.stage_names()``: the
            exhaustive search, HOLO iteration i, ...), world frame; ``pose`` is its last row.
        pose_tile: [B, 3] the final estimate relative to the prior (forward m, left m, yaw rad).
        homography: [B, 3, 3] the final BEV-pixel -> map-tile-pixel homography.
        confidence: [B] in [0, 1], higher where the estimate is more likely right: monotone in the
            exhaustive search's margin (or a fused posterior's), the local-search readout's mode mass,
            else 1 / (1 + last update in m + in deg) (NaN for one stage without either).
        position_std_m: [B, 2] standard deviation (m) of the position along and across the estimated
            heading: the pose volume's posterior spread with ``sequence.spread_floor_m`` added in
            quadrature; None for a model whose estimate is not picked from a pose volume.
        lat_lon: [B, 2] the final position in WGS84 degrees (latitude, longitude), through the map's
            ``holo.osm.Alignment`` (its drift and offset undone); None where the map frame is not
            geo-referenced.
    """

    pose: np.ndarray
    per_iteration: np.ndarray
    pose_tile: np.ndarray
    homography: np.ndarray
    confidence: np.ndarray
    position_std_m: np.ndarray | None = None
    lat_lon: np.ndarray | None = None


class Predictor:
    """A model with the config that calibrates its spread and fusion (section ``sequence``)."""

    def __init__(self, model: Any, cfg: DictConfig) -> None:
        self.model, self.cfg = model, cfg
        self.spread_floor_m = spread_floor(cfg.sequence.spread_floor_m)

    def outputs(
        self, batch: dict[str, torch.Tensor], prior_noise: torch.Tensor | None = None
    ) -> dict[str, Any]:
        """The model's output dict (docs/model.md) with ``confidence`` and, where the estimate is picked
        from a pose volume, ``position_std_m`` filled in. ``prior_noise`` [B, 2] (m per axis, degrees):
        each query's own prior range, within the model's (its estimate is picked from the candidates
        inside it)."""
        with torch.inference_mode():
            out = self.model(batch)
            if prior_noise is not None:
                volume = self.model.estimate_volume()
                if volume is None:
                    raise InputError(
                        "a prior uncertainty per query needs a model whose estimate is picked from a pose "
                        "volume (an exhaustive search or the learned matcher)"
                    )
                scores = volume.restrict(
                    out["pose_volume"], batch_prior_yaw(batch), prior_noise[:, 0], prior_noise[:, 1]
                )
                out = {**out, **self.model.pick(scores)}
        out = with_spread(self.model, out, self.cfg.sequence.temperature, self.spread_floor_m)
        if "confidence" not in out:
            per_it = torch.stack([world_poses(batch["pose_prior"], p) for p in out["pose_tile"]], 1)
            out["confidence"] = torch.from_numpy(confidence_from_iterates(per_it.cpu().numpy()))
        return out

    @staticmethod
    def prediction(
        out: dict[str, Any], priors: torch.Tensor | np.ndarray, alignment: Alignment | None = None
    ) -> Prediction:
        """Completed outputs (``outputs``, or a fusion's) and their priors [B, 3] (world) -> ``Prediction``;
        with the map's ``alignment``, the position in latitude and longitude too."""
        prior = torch.as_tensor(np.asarray(priors), dtype=torch.float64)
        per_it = torch.stack([world_poses(prior, p.cpu()) for p in out["pose_tile"]], 1).numpy()
        spread = out.get("position_std_m")
        lat_lon = None if alignment is None else alignment.unproject(per_it[:, -1, :2])[:, ::-1].copy()
        return Prediction(
            pose=per_it[:, -1],
            per_iteration=per_it,
            pose_tile=out["pose_tile"][-1].double().cpu().numpy(),
            homography=out["homography"][-1].double().cpu().numpy(),
            confidence=out["confidence"].double().cpu().numpy(),
            position_std_m=None if spread is None else spread.double().cpu().numpy(),
            lat_lon=lat_lon,
        )

    def fusion(
        self, frames: int, future: int = 0, temperature: float | None = None, floor: float | None = None
    ) -> SequenceFusion:
        """The sequence fusion of this model's pose volumes: ``frames`` past and ``future`` next keyframes,
        temperature and floor as given, else the config's, else the model's (``calibration``)."""
        seq = self.cfg.sequence
        temperature, floor = calibration(
            self.model,
            seq.temperature if temperature is None else temperature,
            seq.floor if floor is None else floor,
        )
        return SequenceFusion(
            search_volume(self.model),
            frames,
            temperature,
            floor,
            future,
            self.spread_floor_m,
            float(seq.correlation),
        )
