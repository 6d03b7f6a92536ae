"""ONNX export of a holo model: the whole network, from the batch's inputs to its poses.

Graph inputs are the keys of ``holo.data.batch``: the camera keys and ``map`` (``map`` and ``bev_target``
for an oracle model). Outputs, for a model that regresses its pose (HOLO, HOLO-CA): ``corners``
[B, I, 4, 2] (map-tile pixels, TL, TR, BL, BR), ``pose_tile`` [B, I, 3] and ``homography`` [B, I, 3, 3]
per iteration. A model whose estimate is the exhaustive search's (``model.coarse`` with
``refine_iterations: 0``, or ``model.name: template`` on a camera BEV) exports its network up to
``bev_logits`` [B, C, Hb, Wb]: the search has no weights and runs on FFTs, which ONNX lacks, so
``holo.inference.onnx.OnnxModel`` runs it in PyTorch on the graph's output. The experiment config is
stored in the file (metadata ``holo_config``): the file alone is a model.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torch import nn

from holo.data.batch import CAMERA_KEYS
from holo.errors import InputError
from holo.files import atomic_path
from holo.inference.onnx import CONFIG_KEY, KIND_KEY, OnnxModel
from holo.models.kinds import LocalizationModel


def graph_inputs(model: LocalizationModel) -> tuple[str, ...]:
    bev = model.bev_network()
    if model.graph_kind() == "bev":
        return CAMERA_KEYS if bev.mode == "camera" else ()
    return (*CAMERA_KEYS, "map") if bev.mode == "camera" else ("map", "bev_target")


class ModelGraph(nn.Module):
    """The exported computation: positional tensors in ``graph_inputs`` order -> the outputs above."""

    def __init__(self, model: LocalizationModel) -> None:
        super().__init__()
        self.model, self.kind, self.keys = model, model.graph_kind(), graph_inputs(model)

    def forward(self, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        batch = dict(zip(self.keys, tensors, strict=True))
        if self.kind == "bev":
            return (self.model.bev_network()(batch)[1],)
        out = self.model(batch)
        return tuple(torch.stack(out[k], 1) for k in ("corners", "pose_tile", "homography"))


def output_names(kind: str) -> tuple[str, ...]:
    return ("bev_logits",) if kind == "bev" else ("corners", "pose_tile", "homography")


def export_model(model: LocalizationModel, cfg: DictConfig, path: str | Path, opset: int = 17) -> Path:
    """Write ``model`` (eval mode) with its config to the ONNX file ``path``, atomically."""
    import onnx

    from holo.bench import synthetic_batch

    path = Path(path)
    if path.suffix != ".onnx":
        raise InputError(f"ONNX output {path} must end in .onnx")
    graph = ModelGraph(model.eval()).eval()
    if not graph.keys:
        raise InputError("this model has no network between its inputs and the search to export")
    batch = synthetic_batch(cfg, torch.device("cpu"))
    names = output_names(graph.kind)
    with atomic_path(path) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tracer warnings about shape checks that are constant here
        torch.onnx.export(
            graph,
            tuple(batch[k] for k in graph.keys),
            str(tmp),
            input_names=list(graph.keys),
            output_names=list(names),
            opset_version=opset,
            dynamo=False,
            dynamic_axes={k: {0: "batch"} for k in (*graph.keys, *names)},
        )
        proto = onnx.load(str(tmp))
        for key, value in ((CONFIG_KEY, OmegaConf.to_yaml(cfg)), (KIND_KEY, graph.kind)):
            proto.metadata_props.add(key=key, value=value)
        onnx.save(proto, str(tmp))
    return path


def onnx_parity(
    model: LocalizationModel, cfg: DictConfig, path: str | Path, batch: int = 2
) -> dict[str, float]:
    """Max |onnxruntime - PyTorch| of the final pose (metres, degrees) and corners (px) on a synthetic
    batch of another size than the exported one."""
    from holo.bench import synthetic_batch
    from holo.geometry import angle_diff

    b = synthetic_batch(cfg, torch.device("cpu"), batch)
    with torch.inference_mode():
        ref = model.eval()(b)
    got = OnnxModel(path)(b)
    p, q = ref["pose_tile"][-1].double(), got["pose_tile"][-1].double()
    return {
        "position_m": float((p[:, :2] - q[:, :2]).norm(dim=-1).max()),
        "yaw_deg": float(np.degrees(angle_diff(p[:, 2], q[:, 2]).abs().max())),
        "corners_px": float((ref["corners"][-1] - got["corners"][-1]).abs().max()),
    }
