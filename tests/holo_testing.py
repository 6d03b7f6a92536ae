"""Helpers shared by the tests (imported as ``holo_testing``; fixtures live in conftest.py)."""

from __future__ import annotations

import json
import math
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


def train_and_evaluate(config: str, run: Path, data_args: list[str]) -> dict:
    """Trains ``config`` 3 steps at batch 1 through the CLI, evaluates 2 validation samples from the
    checkpoint alone and returns the report (asserting it is finite and on the validation split)."""
    from holo.cli.main import main

    train = ["train.batch_size=1", "train.steps=3", "train.val_every=3", "train.ckpt_every=3"]
    train += ["train.limit_val_batches=1", "train.accelerator=cpu"]
    assert main(["train", config, "--run-dir", str(run), *data_args, *train]) == 0
    out = run / "eval.json"
    ckpt = run / "checkpoints" / "last.ckpt"
    assert main(["eval", "--checkpoint", str(ckpt), "--limit", "2", "--json", str(out), *data_args]) == 0
    rep = json.loads(out.read_text())
    assert rep["n"] == 2 and rep["split"] == "val" and math.isfinite(rep["ape_m"])
    return rep
