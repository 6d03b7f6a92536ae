"""Small synthetic datasets shared by the synth tests (tiny images, short scenes)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from holo.synth.generate import SynthConfig, generate
from holo.synth.procedural import ProceduralConfig
from holo.synth.sdmap import ErrorModel
from holo.synth.sources import procedural
from holo.synth.trajectory import DriveConfig
from holo.synth.world import WorldConfig

SMALL_CITY = ProceduralConfig(blocks=(3, 3))


def small_config(**kw) -> SynthConfig:
    base = SynthConfig(
        scenes=2, seed=7, resolution=(160, 90), drive=DriveConfig(duration_s=3.0), traffic_per_scene=3
    )
    return replace(base, **kw)


@pytest.fixture(scope="session")
def clear_dataset(tmp_path_factory):
    """Two scenes through a city without cars, SD map with a known drift and no drops: (root, source, cfg)."""
    src = procedural(3, SMALL_CITY, WorldConfig(parked_car_fraction=0.0))
    cfg = small_config(
        traffic_per_scene=0,
        error_model=ErrorModel(drift_m=(3.0, -2.0), jitter_m=0.2, drop_roads=0.0, drop_buildings=0.0),
    )
    root = tmp_path_factory.mktemp("synth") / "clear"
    generate(root, src.world, src.origin, src.location, cfg, world_info=src.info, progress=False)
    return root, src, cfg


@pytest.fixture(scope="session")
def busy_dataset(tmp_path_factory):
    """Two scenes with parked and moving cars, default error model: (root, source, cfg)."""
    src = procedural(5, SMALL_CITY)
    cfg = small_config()
    root = tmp_path_factory.mktemp("synth") / "busy"
    generate(root, src.world, src.origin, src.location, cfg, world_info=src.info, progress=False)
    return root, src, cfg
