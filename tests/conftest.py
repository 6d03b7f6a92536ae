"""Shared fixtures: configs and checkpoints made inside the tests (nothing is downloaded)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def save_checkpoint(cfg, path: Path, seed: int = 0) -> Path:
    """A freshly initialised model saved in the layout of a training checkpoint."""
    from omegaconf import OmegaConf

    from holo.train.module import HoloModule

    torch.manual_seed(seed)
    module = HoloModule(cfg)
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": {"cfg": OmegaConf.to_container(cfg)}}, path)
    return path


@pytest.fixture
def oracle_checkpoint(tmp_path):
    from holo.config import load_config

    cfg = load_config(CONFIGS / "holo_synth_oracle.yaml")
    return save_checkpoint(cfg, tmp_path / "oracle.ckpt"), cfg
