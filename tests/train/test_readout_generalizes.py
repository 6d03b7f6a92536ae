"""HOLO with the local-search readout learns a localization that holds on drives it never saw.

The paper's 4-corner regression, trained on one set of drives, reads the lateral offset and the yaw
of held-out drives but leaves their position along the road at the prior's error. This test trains the
search readout (oracle BEV, small grids so that it runs in about a minute) on the tiny synthetic
dataset's training drives (18 keyframes, priors ±10 m / ±10°, 200 steps at batch 4) and measures its
errors in eval mode on the validation drive (9 keyframes).
"""

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from holo.inference import world_poses
from holo.metrics import pose_errors
from holo_testing import synth_config

pytestmark = pytest.mark.slow


def _module(synth_root, readout: str):
    from holo.data.datamodule import HoloDataModule
    from holo.train.module import HoloModule

    cfg = synth_config(synth_root, base="holo_synth_oracle.yaml")
    OmegaConf.set_struct(cfg, False)
    OmegaConf.update(cfg, "grid.bev", {"height_m": 32.0, "width_m": 32.0, "mpp": 0.5}, merge=True)
    OmegaConf.update(cfg, "grid.map", {"height_m": 64.0, "width_m": 64.0, "mpp": 1.0}, merge=True)
    cfg.data.noise_m, cfg.data.noise_deg = 10.0, 10.0
    cfg.model.estimator.readout = readout
    cfg.model.estimator.iterations = 4
    cfg.model.estimator.search.yaw_span_deg = 10.0
    cfg.loss.translation_norm = "euclidean"
    cfg.train.update({"batch_size": 4, "num_workers": 0})
    OmegaConf.set_struct(cfg, True)
    torch.manual_seed(0)
    module = HoloModule(cfg)
    dm = HoloDataModule(cfg)
    dm.setup("fit")
    return module, dm


def _held_out_errors(module, dm):
    module.eval()
    pred, gt, prior = [], [], []
    with torch.no_grad():
        for batch in dm.val_dataloader():
            out = module.model(batch)
            pred.append(world_poses(batch["pose_prior"], out["pose_tile"][-1]))
            gt.append(batch["pose_gt"])
            prior.append(batch["pose_prior"])
    module.train()
    pred, gt, prior = torch.cat(pred), torch.cat(gt), torch.cat(prior)
    return pose_errors(pred, gt), pose_errors(prior, gt)


def test_search_readout_places_held_out_drives_along_the_road(synth_root, two_torch_threads):
    module, dm = _module(synth_root, "search")
    opt = torch.optim.AdamW(module.model.parameters(), lr=1e-3)
    step = 0
    while step < 200:
        for batch in dm.train_dataloader():
            opt.zero_grad()
            module.training_step(batch, step).backward()
            torch.nn.utils.clip_grad_norm_(module.model.parameters(), 1.0)
            opt.step()
            step += 1
            if step == 200:
                break
    model_err, prior_err = _held_out_errors(module, dm)
    along, along_prior = np.mean(model_err.longitudinal_m), np.mean(prior_err.longitudinal_m)
    lateral, lateral_prior = np.mean(model_err.lateral_m), np.mean(prior_err.lateral_m)
    # The along-road error falls below half the prior's within 200 steps on the held-out drives.
    assert along < 0.5 * along_prior, (along, along_prior)
    assert lateral < lateral_prior, (lateral, lateral_prior)
