"""Inference below training and the API: checkpoints without Lightning, and poses read off outputs."""

from holo.inference.checkpoint import (
    build_from_config,
    checkpoint_config,
    load_model,
    read_checkpoint,
    slim_checkpoint,
)
from holo.inference.device import resolve_device
from holo.inference.poses import confidence_from_iterates, world_poses

__all__ = [
    "build_from_config",
    "checkpoint_config",
    "confidence_from_iterates",
    "load_model",
    "read_checkpoint",
    "resolve_device",
    "slim_checkpoint",
    "world_poses",
]
