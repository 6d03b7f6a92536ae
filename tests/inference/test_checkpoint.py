"""Loading a checkpoint reads its own weights only: the initial weights its config names (a file that
may be gone, an ImageNet download) are not read again."""

import torch
from omegaconf import OmegaConf

from holo.config import load_config
from holo.inference import load_model
from holo_testing import CONFIGS, save_checkpoint


def test_a_checkpoint_loads_without_the_initial_weights_its_config_names(tmp_path, monkeypatch):
    import efficientnet_pytorch.utils

    cfg = load_config(CONFIGS / "holo_synth_cpu.yaml")
    ckpt = save_checkpoint(cfg, tmp_path / "packaged.ckpt")
    state = torch.load(ckpt, weights_only=False)
    for weights, name in (
        (str(tmp_path / "deleted-b0.pth"), "efficientnet-lite0"),
        ("imagenet", "efficientnet-b0"),
    ):
        hp = OmegaConf.create(state["hyper_parameters"]["cfg"])
        OmegaConf.update(hp, "model.image_backbone", {"name": name, "weights": weights}, merge=True)
        if name == "efficientnet-b0":  # B0's trunk: the weights must fit it
            from holo.train.module import HoloModule

            torch.manual_seed(0)
            b0 = OmegaConf.merge(cfg, {"model": {"image_backbone": {"name": name, "weights": None}}})
            state["state_dict"] = HoloModule(b0).state_dict()
        torch.save({**state, "hyper_parameters": {"cfg": OmegaConf.to_container(hp)}}, tmp_path / "c.ckpt")
        # No download is possible: an address where nothing listens, an empty hub cache.
        monkeypatch.setitem(
            efficientnet_pytorch.utils.url_map, "efficientnet-b0", "http://127.0.0.1:9/b0.pth"
        )
        monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty-torch-home"))
        model, saved = load_model(tmp_path / "c.ckpt")
        assert saved.model.image_backbone.weights == weights  # the config keeps what the run started from
        loaded = model.bev.backbone.net._conv_stem.weight
        torch.testing.assert_close(loaded, state["state_dict"]["model.bev.backbone.net._conv_stem.weight"])
