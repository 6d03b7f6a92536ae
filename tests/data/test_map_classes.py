"""Samples of a dataset whose map holds feature classes: a channel per class, drawn where the maps
put each element (the SD map in the map tile, the true world in the BEV target)."""

from __future__ import annotations

import numpy as np
import pytest

from holo.config import apply_overrides, grids
from holo.data.datamodule import build_dataset
from holo.osm import read_osm, resolve_origin, world_to_tile_px
from holo.osm.classes import ALL_CLASSES
from holo_testing import synth_config

RICH = f"map.classes=[{','.join(ALL_CLASSES)}]"


@pytest.fixture(scope="module")
def rich(synth_root):
    cfg = apply_overrides(synth_config(synth_root), [RICH])
    return cfg, build_dataset(cfg, "train", train=False)


def test_every_map_class_has_its_channel_in_the_map_tile_and_both_targets(rich):
    cfg, ds = rich
    bev, tile = grids(cfg)
    s = ds[0]
    n = len(ALL_CLASSES)
    assert s["map"].shape == (n, tile.height, tile.width) == s["map_target"].shape
    assert s["bev_target"].shape == (n, bev.height, bev.width)
    # The procedural city's streets hold lamps, trees and sidewalks: some sample of the split sees them.
    seen = np.zeros(n, bool)
    for i in range(0, len(ds), max(1, len(ds) // 8)):
        seen |= ds[i]["map"].flatten(1).amax(1).numpy() > 0
    assert seen[[ALL_CLASSES.index(c) for c in ("road", "building", "pole", "tree", "footway")]].all()


def test_the_bev_target_holds_each_true_tree_and_pole_where_the_true_world_puts_it(rich, synth_root):
    cfg, ds = rich
    bev, _ = grids(cfg)
    frame = ds.frames[0]
    maps = ds.adapter.location_maps(frame.location)
    truth = read_osm(maps.truth_path, resolve_origin(maps.origin), progress=False)
    checked = 0
    for i in range(0, len(ds), max(1, len(ds) // 6)):
        s = ds[i]
        x, y, yaw = s["pose_gt"].tolist()
        for cls in ("tree", "pole"):
            pts = np.array([f.geometry.coords[0] for f in truth.features if f.cls == cls])
            uv = world_to_tile_px(pts, x, y, yaw, bev)
            inside = (uv > 2).all(1) & (uv[:, 0] < bev.width - 2) & (uv[:, 1] < bev.height - 2)
            channel = s["bev_target"][ALL_CLASSES.index(cls)].numpy()
            for u, v in uv[inside]:
                assert channel[int(v), int(u)] == 1, (cls, u, v)
                checked += 1
    assert checked >= 5


def test_the_paper_map_and_the_richer_one_share_a_cache_folder_without_mixing(rich, synth_root):
    two = build_dataset(synth_config(synth_root), "train", train=False)
    assert two[0]["map"].shape[0] == 2 and rich[1][0]["map"].shape[0] == len(ALL_CLASSES)
    np.testing.assert_array_equal(two[0]["map"].numpy(), rich[1][0]["map"][:2].numpy())
