"""Every model kind answers the interface the entry points rely on (``holo.models.kinds``), and its
answers agree with what its forward pass does."""

import pytest
import torch
from model_batches import load_config, make_batch

from holo.errors import InputError
from holo.models import build_model
from holo.models.kinds import LEARNED_CALIBRATION, SEARCH_CALIBRATION, LocalizationModel
from holo.models.pose_volume import PoseVolume

SMALL_CA = {
    "model.name": "holo_ca",
    "model.ca": {"patch": 4, "embed_dim": 32, "token_dim": 16, "layers": 1, "heads": 2, "warp": False},
    "model.estimator.iterations": 1,
}
#: (config, overrides, estimate picked from a pose volume, runs a template search, ONNX graph kind)
KINDS = {
    "template": ("template_oracle.yaml", {}, True, True, None),
    "learned matcher": ("orienternet_synth_oracle.yaml", {}, True, False, None),
    "HOLO": ("holo_synth_oracle.yaml", {}, False, False, "poses"),
    "HOLO-CA": ("holo_synth_oracle.yaml", SMALL_CA, False, False, "poses"),
    "search + HOLO iterations": (
        "holo_synth_oracle.yaml",
        {"model.coarse.enabled": True, "model.coarse.refine_iterations": 1},
        False,
        True,
        "poses",
    ),
    "search alone (HOLO's coarse stage)": (
        "holo_synth_oracle.yaml",
        {"model.coarse.enabled": True, "model.coarse.refine_iterations": 0},
        True,
        True,
        "bev",
    ),
}


@pytest.mark.parametrize("kind", list(KINDS))
def test_each_kind_answers_the_interface_as_its_forward_pass_behaves(kind):
    name, overrides, from_volume, searches, graph = KINDS[kind]
    cfg = load_config(name, **overrides)
    model = build_model(cfg).eval()
    assert isinstance(model, LocalizationModel)
    batch = make_batch(cfg, batch=1)
    with torch.no_grad():
        out = model(batch)
    volume = model.estimate_volume()
    assert (volume is not None) == from_volume == ("pose_volume" in out)
    if volume is not None:
        assert isinstance(volume, PoseVolume)
        assert out["pose_volume"].shape[1:] == volume.volume_shape
    assert (model.exhaustive_search() is not None) == searches
    assert model.fusion_calibration == (
        LEARNED_CALIBRATION if kind == "learned matcher" else SEARCH_CALIBRATION
    )
    bev = model.bev_network()
    assert (bev is None) == (kind == "template")  # the oracle template matches the given masks
    if graph is None:
        with pytest.raises(InputError, match="export"):
            model.graph_kind()
    else:
        assert model.graph_kind() == graph
    assert len(out["pose_tile"]) == len(model.stage_names())
    stages = model.latency_stages(batch)
    assert list(stages)[-1] == "whole model" and ("exhaustive search" in stages) == searches
    with torch.no_grad():
        for fn in stages.values():
            fn()
