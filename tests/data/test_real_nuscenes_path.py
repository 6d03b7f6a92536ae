"""The code path of real nuScenes, run on a dataset written as a real nuScenes map would be held: the
official v1.0-mini scene names and splits, a real location's name, origin and OSM drift correction,
its map expansion and an OSM file from data.osm_dir, the paper config's grids."""

import json

import numpy as np
import pytest

from holo.config import load_config
from holo.data.datamodule import build_adapter
from holo.osm.align import NUSCENES_DRIFT_DEG
from holo.synth.generate import SynthConfig, generate
from holo.synth.procedural import ProceduralConfig
from holo.synth.sources import procedural
from holo.synth.trajectory import DriveConfig
from holo_testing import train_and_evaluate

MINI_TRAIN_FIRST = ["scene-0061", "scene-0553"]  # create_splits_scenes()["mini_train"][:2]
MINI_VAL_FIRST = ["scene-0103"]


@pytest.fixture(scope="module")
def real_layout(tmp_path_factory):
    from holo.synth.sdmap import ErrorModel

    src = procedural(5, ProceduralConfig(blocks=(3, 3)))
    cfg = SynthConfig(
        scenes=3,
        seed=1,
        resolution=(160, 90),
        version="v1.0-mini",
        drive=DriveConfig(duration_s=3.0),
        val_fraction=0.34,
        traffic_per_scene=1,
        error_model=ErrorModel(drift_sigma_m=0.0, jitter_m=0.0, drop_roads=0.0, drop_buildings=0.0),
        nuscenes_location="boston-seaport",
    )
    out = tmp_path_factory.mktemp("real") / "nuscenes"
    generate(out, src.world, src.origin, src.location, cfg, world_info=src.info, progress=False)
    return out, src.world


def _config(root, *extra):
    return load_config(
        "configs/holo_nuscenes.yaml",
        [f"data.dataroot={root}", f"data.osm_dir={root / 'osm'}", "data.image_size=[64,176]", *extra],
    )


def test_the_dataset_reads_as_real_nuscenes(real_layout):
    real_layout, _ = real_layout
    assert not (real_layout / "holo").exists() and (real_layout / "osm" / "boston-seaport.osm").is_file()
    cfg = _config(real_layout)
    adapter = build_adapter(cfg.data)
    assert not adapter.is_synthetic and adapter.version == "v1.0-mini"
    assert adapter.split_scenes("train")[:2] == MINI_TRAIN_FIRST  # the devkit's official mini splits
    assert {f.scene for f in adapter.frames("val")} == set(MINI_VAL_FIRST)
    assert {f.scene for f in adapter.frames("train")} == set(MINI_TRAIN_FIRST)
    assert {f.location for f in adapter.frames("train")} == {"boston-seaport"}
    log = json.loads((real_layout / "v1.0-mini" / "log.json").read_text())
    assert {row["location"] for row in log} == {"boston-seaport"}


def test_the_osm_drift_correction_aligns_the_map_with_the_world(real_layout):
    """The OSM file carries Boston's drift (what real OSM has there); the built-in correction the adapter
    applies must undo it exactly, and an uncorrected read is ~3 m off."""
    from holo.osm import read_osm, resolve_origin

    root, world = real_layout
    lm = build_adapter(_config(root).data).location_maps("boston-seaport", with_hd=False)
    assert lm.osm_path == root / "osm" / "boston-seaport.osm"
    truth = np.concatenate([r.coords[:, :2] for r in world.roads])
    corrected = read_osm(lm.osm_path, resolve_origin(lm.origin), progress=False)
    np.testing.assert_allclose(np.concatenate([r.coords[:, :2] for r in corrected.roads]), truth, atol=0.02)
    lat, lon = resolve_origin("boston-seaport").lat0, resolve_origin("boston-seaport").lon0
    raw = read_osm(lm.osm_path, resolve_origin(f"{lat!r},{lon!r}"), progress=False)
    off = np.linalg.norm(np.concatenate([r.coords[:, :2] for r in raw.roads]) - truth, axis=1)
    dlat, dlon = NUSCENES_DRIFT_DEG["boston-seaport"]
    expected = np.hypot(dlat * 111_132, dlon * 111_320 * np.cos(np.radians(lat)))
    assert off.mean() == pytest.approx(expected, rel=0.02)  # 3.1 m


@pytest.mark.slow
def test_the_paper_config_trains_and_evaluates_on_it(real_layout, tmp_path):
    real_layout, _ = real_layout
    args = [f"data.dataroot={real_layout}", f"data.osm_dir={real_layout / 'osm'}", "data.image_size=[64,176]"]
    train_and_evaluate("configs/holo_nuscenes.yaml", tmp_path / "run", args)
