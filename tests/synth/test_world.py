"""World derivation, drives, the rig and the SD-map error model on small hand-made inputs."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from conftest import SMALL_CITY
from holo.errors import InputError
from holo.osm import read_osm, resolve_origin
from holo.osm.types import Building, Road
from holo.synth.rig import nuscenes_rig, scale_intrinsic
from holo.synth.sdmap import ErrorModel, write_sdmap
from holo.synth.sources import procedural
from holo.synth.trajectory import DriveConfig, drive
from holo.synth.world import SPEED_LIMIT, WorldConfig, build_world, road_width


def _road(coords, **kw):
    return Road(
        osm_id=kw.pop("osm_id", 1),
        highway=kw.pop("highway", "residential"),
        coords=np.array(coords, float),
        **kw,
    )


def test_road_width_from_tags_then_lanes_then_class():
    cfg = WorldConfig()
    assert road_width(_road([[0, 0], [1, 0]], width=9.0), cfg) == 9.0
    assert road_width(_road([[0, 0], [1, 0]], lanes=2), cfg) == pytest.approx(6.5)
    assert road_width(_road([[0, 0], [1, 0]], highway="primary"), cfg) == 12.0


def test_world_surfaces_and_buildings():
    # Crossing roads share the junction vertex, as OSM ways do.
    roads = [
        _road([[0, 0], [50, 0], [100, 0]], osm_id=1, width=8.0),
        _road([[50, -50], [50, 0], [50, 50]], osm_id=2),
    ]
    overlapping = Building(10, shapely.box(40, -2, 60, 20), None)  # crosses the road: clipped off it
    tall = Building(11, shapely.box(70, 10, 90, 30), 25.0)
    w = build_world(roads, [overlapping, tall], seed=0)
    assert w.drivable.contains(shapely.Point(10, 3.9)) and not w.drivable.contains(shapely.Point(10, 4.1))
    assert w.sidewalk.contains(shapely.Point(10, 5.0))
    assert w.junctions.contains(shapely.Point(50, 0))
    assert w.markings.area > 0 and w.drivable.contains(w.markings)
    heights = {b.osm_id: b.height for b in w.buildings}
    assert heights[11] == 25.0 and heights[10] >= 3.0
    clipped = next(b for b in w.buildings if b.osm_id == 10)
    assert not clipped.polygon.intersects(w.drivable)
    assert w.walls.vertices[:, 2].max() == pytest.approx(25.0)
    assert w.graph.degree((50.0, 0.0)) == 4


def test_no_drivable_roads_is_an_input_error():
    with pytest.raises(InputError, match="no drivable roads"):
        build_world([], [Building(1, shapely.box(0, 0, 10, 10), 10.0)], seed=0)


def test_drive_is_plausible_and_on_the_road():
    src = procedural(2, SMALL_CITY)
    cfg = DriveConfig(duration_s=20.0)
    tr = drive(src.world, np.random.default_rng(0), cfg)
    assert len(tr.t) == 41 and np.allclose(np.diff(tr.t), 0.5)
    assert tr.speed.max() <= max(SPEED_LIMIT.values()) and tr.speed.min() > 0
    step = np.diff(tr.xy, axis=0)
    moving = np.linalg.norm(step, axis=1) > 0.5
    heading = np.arctan2(step[:, 1], step[:, 0])
    mid_yaw = np.angle(np.exp(1j * tr.yaw[:-1]) + np.exp(1j * tr.yaw[1:]))
    err = np.abs(np.angle(np.exp(1j * (heading - mid_yaw))))[moving]
    assert np.degrees(err).max() < 10.0
    assert shapely.contains_xy(src.world.drivable, tr.xy[:, 0], tr.xy[:, 1]).all()
    again = drive(src.world, np.random.default_rng(0), cfg)
    np.testing.assert_array_equal(tr.xy, again.xy)


def test_rig_intrinsics_scale_with_the_image():
    cams = nuscenes_rig(800, 450)
    front = cams[0]
    assert front.channel == "CAM_FRONT"
    assert front.intrinsic[0, 0] == pytest.approx(1266.417203046554 / 2)
    assert front.intrinsic[0, 2] == pytest.approx((816.2670197447984 + 0.5) / 2 - 0.5)
    rays = front.pixel_rays()
    c = rays[225, 408]  # near the principal point: straight ahead, level
    assert c[0] > 0.99 and abs(c[1]) < 0.05 and abs(c[2]) < 0.05
    back = next(c for c in cams if c.channel == "CAM_BACK").pixel_rays()[225, 400]
    assert back[0] < -0.99
    np.testing.assert_allclose(scale_intrinsic(np.eye(3), 1.0, 1.0), np.eye(3))
    with pytest.raises(InputError, match="positive"):
        nuscenes_rig(0, 10)


def test_sdmap_drops_and_records(tmp_path):
    src = procedural(4, SMALL_CITY)
    model = ErrorModel(drift_m=(0.0, 0.0), jitter_m=0.0, drop_roads=0.3, drop_buildings=0.5)
    rec = write_sdmap(src.world, src.origin, tmp_path / "m.osm", model, np.random.default_rng(0))
    sd = read_osm(tmp_path / "m.osm", resolve_origin(f"{src.origin[0]!r},{src.origin[1]!r}"), progress=False)
    assert len(sd.roads) == rec["roads_total"] - rec["roads_dropped"] and rec["roads_dropped"] > 0
    assert (
        len(sd.buildings) == rec["buildings_total"] - rec["buildings_dropped"]
        and rec["buildings_dropped"] > 0
    )
    # No drift and no jitter: every SD-map road starts on a true road start, to OSM's 1e-7 deg precision.
    true = np.array([r.coords[0] for r in src.world.roads])
    got = np.array([r.coords[0] for r in sd.roads])
    assert np.linalg.norm(got[:, None] - true[None], axis=-1).min(1).max() < 0.02
    with pytest.raises(InputError, match="drop_roads"):
        ErrorModel(drop_roads=1.5)
