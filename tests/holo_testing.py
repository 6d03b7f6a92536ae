"""Helpers shared by the tests (imported as ``holo_testing``; fixtures live in conftest.py)."""

from __future__ import annotations

from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def save_checkpoint(cfg, path: Path, seed: int = 0) -> Path:
    """A freshly initialised model saved in the layout of a training checkpoint."""
    from omegaconf import OmegaConf

    from holo.train.module import HoloModule

    torch.manual_seed(seed)
    module = HoloModule(cfg)
    torch.save(
        {"state_dict": module.state_dict(), "hyper_parameters": {"cfg": OmegaConf.to_container(cfg)}}, path
    )
    return path


def synth_config(root: Path, base: str = "holo_synth_cpu.yaml", **data):
    """A config of ``configs/`` pointed at a synthetic dataroot (cache inside it)."""
    from omegaconf import OmegaConf

    from holo.config import load_config

    cfg = load_config(CONFIGS / base)
    OmegaConf.set_struct(cfg, False)
    cfg.data.update(
        {
            "dataset": "nuscenes",
            "dataroot": str(root),
            "version": "v1.0-holo",
            "cache_dir": str(root / "holo" / "cache"),
            **data,
        }
    )
    OmegaConf.set_struct(cfg, True)
    return cfg
