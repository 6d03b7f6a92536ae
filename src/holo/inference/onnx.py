"""A holo model exported to ONNX (``holo.export``), run by onnxruntime with the torch model's interface."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from holo.config import from_container, grids
from holo.errors import InputError
from holo.models.kinds import SEARCH_CALIBRATION
from holo.models.pose_volume import PoseVolume, batch_prior_yaw

#: The ONNX metadata keys ``holo.export`` writes: the experiment config (YAML) and the graph's kind.
CONFIG_KEY, KIND_KEY = "holo_config", "holo_graph"


class OnnxModel:
    """``OnnxModel(path)(batch)`` -> the output dict of the torch model (``pose_tile``, ``homography``,
    ``corners`` per iteration, ``bev_logits`` where the graph computes them). The search that follows a
    ``bev`` graph runs in PyTorch, built from the config stored in the file (``search``), and gives the
    torch model's ``pose_volume``, margin and confidence, so the spread and sequences work alike. CPU
    only."""

    def __init__(self, path: str | Path, threads: int | None = None) -> None:
        import onnxruntime as ort

        path = Path(path)
        if not path.is_file():
            raise InputError(f"ONNX model {path} does not exist")
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types for unreadable files
            raise InputError(f"cannot load ONNX model {path}: {exc}") from exc
        meta = self.session.get_modelmeta().custom_metadata_map
        if CONFIG_KEY not in meta or KIND_KEY not in meta:
            raise InputError(f"ONNX model {path} was not written by holo export (no {CONFIG_KEY} metadata)")
        self.cfg: DictConfig = from_container(OmegaConf.create(meta[CONFIG_KEY]), f"ONNX model {path}")
        self.kind = meta[KIND_KEY]
        self.inputs = [i.name for i in self.session.get_inputs()]
        self.bev_grid, self.map_grid = grids(self.cfg)
        self.search = None
        if self.kind == "bev":
            from holo.models.template import build_template

            section = "model.template" if self.cfg.model.name == "template" else "model.coarse"
            self.search = build_template(self.cfg, self.bev_grid, self.map_grid, section=section)

    #: The search after a BEV graph is the one the torch model runs: its calibration too.
    fusion_calibration = SEARCH_CALIBRATION

    def estimate_volume(self) -> PoseVolume | None:
        """The search after a BEV graph; None for a graph that computes the poses."""
        return self.search

    def pick(self, volume: torch.Tensor) -> dict[str, Any]:
        """The search's estimate outputs from (e.g. restricted) scores of its candidates."""
        if self.search is None:
            raise InputError("an ONNX graph that computes the poses picks no estimate from a pose volume")
        return self.search.pick(volume)

    def to(self, device: str | torch.device) -> OnnxModel:
        if torch.device(device).type != "cpu":
            raise InputError("the ONNX backend runs on the CPU (onnxruntime's CPU provider)")
        return self

    def eval(self) -> OnnxModel:
        return self

    def __call__(self, batch: dict[str, torch.Tensor]) -> dict[str, Any]:
        feed = {}
        for key in self.inputs:
            if key not in batch:
                raise InputError(f"the ONNX model needs batch[{key!r}]")
            feed[key] = batch[key].detach().cpu().float().numpy()
        outs = [torch.from_numpy(np.asarray(o)) for o in self.session.run(None, feed)]
        if self.kind == "poses":
            corners, poses, hs = outs
            return {
                "corners": list(corners.unbind(1)),
                "pose_tile": list(poses.unbind(1)),
                "homography": list(hs.unbind(1)),
            }
        logits = outs[0]
        volume = self.search.search_scores(
            torch.sigmoid(logits), batch["map"].float().cpu(), batch_prior_yaw(batch)
        )
        return {**self.search.pick(volume), "bev_logits": logits}
