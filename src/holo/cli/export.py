"""``holo export --checkpoint CKPT --onnx OUT.onnx``: the pose estimator as an ONNX graph, verified."""

from __future__ import annotations

import argparse


def _export(args: argparse.Namespace) -> int:
    from holo.export import export_estimator, onnx_parity
    from holo.train.evaluate import load_checkpoint

    module, _ = load_checkpoint(args.checkpoint)
    path = export_estimator(module.model, args.onnx, opset=args.opset)
    diff = onnx_parity(module.model, path)
    print(f"wrote {path}: pose estimator (Phi_bev, Phi_map) -> corners, poses per iteration")
    print(
        f"onnxruntime vs PyTorch, max |diff|: corners {diff['corners_px']:.2e} px, poses {diff['pose']:.2e}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export the pose estimator to ONNX")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--onnx", required=True, help="output .onnx path")
    p.add_argument("--opset", type=int, default=17)
    p.set_defaults(func=_export)
