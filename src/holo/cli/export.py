"""``holo export --checkpoint CKPT --onnx OUT.onnx``: the model as an ONNX graph, verified."""

from __future__ import annotations

import argparse
import logging

from holo.cli.args import count

log = logging.getLogger(__name__)


def _export(args: argparse.Namespace) -> int:
    from holo.errors import InputError
    from holo.export import export_model, onnx_parity
    from holo.inference import load_model, slim_checkpoint

    model, cfg = load_model(args.checkpoint)
    if args.weights:
        path = slim_checkpoint(args.checkpoint, args.weights)
        log.info(f"wrote {path}: float16 weights and config ({path.stat().st_size / 2**20:.1f} MiB)")
    if not args.onnx:
        if not args.weights:
            raise InputError("nothing to export: give --onnx OUT.onnx and/or --weights OUT.ckpt")
        return 0
    path = export_model(model, cfg, args.onnx, opset=args.opset)
    what = (
        "the network up to the BEV logits (the exhaustive search runs in PyTorch on them)"
        if model.graph_kind() == "bev"
        else "the whole network, inputs to poses"
    )
    log.info(f"wrote {path} ({path.stat().st_size / 2**20:.1f} MiB): {what}; config stored in the file")
    diff = onnx_parity(model, cfg, path)
    print(
        f"onnxruntime vs PyTorch, max |diff| of the final pose: {diff['position_m']:.2e} m, "
        f"{diff['yaw_deg']:.2e} deg (corners {diff['corners_px']:.2e} px)"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export a model to ONNX, or a slim inference checkpoint")
    p.add_argument("--checkpoint", required=True, help="trained checkpoint to export")
    p.add_argument("--onnx", help="output .onnx path (run it with holo.Localizer.from_onnx)")
    p.add_argument("--weights", help="also write a slim inference checkpoint (float16 weights + config)")
    p.add_argument("--opset", type=count(16), default=17, help="ONNX opset version (grid_sample needs 16)")
    p.set_defaults(func=_export)
