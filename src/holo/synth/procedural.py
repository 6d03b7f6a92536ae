"""Procedural worlds as OSM-like elements: a jittered grid of streets with building lots, in presets
for kinds of city that look unlike each other from a car.

- ``dense`` (the default): short blocks of attached multi-storey buildings close to the street, a
  European centre like the synthetic Helsinki the shipped model trained on.
- ``us-grid``: long straight blocks (about 200 x 90 m), wide streets, two rows of detached one- and
  two-storey houses set back behind front yards; block after block looks alike.
- ``us-uniform``: a planned subdivision, the us-grid made regular: equal blocks on a straight grid,
  every lot 18 m wide and built with the same house, no empty lot or park. Roads and buildings repeat
  every lot; only the street furniture, the trees and the fences differ.
- ``suburb``: winding streets with many missing links (dead ends), detached houses on wide lots, many
  lots empty.
- ``industrial``: large blocks of a few big, low halls far apart, four-lane arterials.

Each preset also places map features its own way (``holo.synth.placement``): street trees, lamps,
traffic lights, crossings, sidewalks, fences and hedges, parks, yards and parking lots.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import networkx as nx
import numpy as np
import shapely

from holo.osm.types import Building, MapFeature, Road
from holo.synth.placement import FeatureLayout, Lot, place_features
from holo.synth.world import WorldConfig, road_width


@dataclass(frozen=True)
class ProceduralConfig:
    """Layout of a procedural city (metres; a (low, high) pair is a uniform range)."""

    blocks: tuple[int, int] = (5, 5)  # blocks along east, north
    block_size: tuple[float, float] = (70.0, 130.0)  # east-west block length
    block_size_north: tuple[float, float] | None = None  # north-south length (None: block_size)
    jitter: float = 6.0  # junction displacement; half of it bends each street
    drop_fraction: float = 0.12  # streets removed (the network stays connected)
    arterial_every: int = 3  # every n-th street line is a secondary road
    arterial_lanes: int = 4  # lanes of half of the arterials (the others: the class default)
    street_width: float | None = None  # carriageway of the residential streets (None: class default)
    lot_size: tuple[float, float] = (14.0, 30.0)
    lot_rows: int | None = None  # lots across a block's short side (None: from lot_size)
    lot_gap: tuple[float, float] = (0.0, 2.5)  # gap between a building and its lot's edge
    house_depth: float | None = None  # building depth across the block (None: the whole lot)
    setback: float = 5.5  # block edge behind the road's centreline, beyond 6 m of carriageway
    empty_lot_fraction: float = 0.15
    levels: tuple[int, int] = (2, 8)  # storeys, inclusive
    storey_m: float = 3.0
    street_clearance: float = 0.0  # no building within this of a carriageway (a bent street's too)
    margin: float = 60.0
    features: FeatureLayout = field(default_factory=FeatureLayout)

    def __post_init__(self) -> None:
        pairs = {"block_size": self.block_size, "lot_size": self.lot_size, "lot_gap": self.lot_gap}
        if self.block_size_north is not None:
            pairs["block_size_north"] = self.block_size_north
        for name, (lo, hi) in pairs.items():
            if not 0 <= lo <= hi:
                raise ValueError(f"procedural {name} must be 0 <= low <= high, got {(lo, hi)}")
        if min(self.blocks) < 1 or not 1 <= self.levels[0] <= self.levels[1]:
            raise ValueError(f"procedural blocks and levels must be >= 1, got {self.blocks}, {self.levels}")


#: The named kinds of city (``holo synth --procedural --preset NAME``).
PRESETS: dict[str, ProceduralConfig] = {
    "dense": ProceduralConfig(),
    "us-grid": ProceduralConfig(
        blocks=(3, 5),
        block_size=(190.0, 230.0),
        block_size_north=(80.0, 100.0),
        jitter=1.0,
        drop_fraction=0.03,
        arterial_every=4,
        street_width=11.0,
        lot_size=(16.0, 22.0),
        lot_rows=2,
        lot_gap=(2.5, 4.5),
        house_depth=13.0,
        setback=8.0,
        empty_lot_fraction=0.12,
        levels=(1, 2),
        street_clearance=2.5,
        features=FeatureLayout(
            street_trees=0.75,
            tree_gap=0.15,
            yard_trees=0.9,
            crossings=0.3,
            fences=0.35,
            front_barriers=0.15,
            front_grass=True,
            park_blocks=0.06,
            empty_lot_park=0.3,
            empty_lot_parking=0.15,
        ),
    ),
    "suburb": ProceduralConfig(
        blocks=(5, 5),
        block_size=(90.0, 160.0),
        jitter=18.0,
        drop_fraction=0.3,
        arterial_every=5,
        street_width=7.5,
        lot_size=(22.0, 32.0),
        lot_rows=2,
        lot_gap=(3.0, 6.0),
        house_depth=12.0,
        setback=7.0,
        empty_lot_fraction=0.35,
        levels=(1, 2),
        street_clearance=2.5,
        features=FeatureLayout(
            street_trees=0.5,
            tree_gap=0.3,
            yard_trees=1.4,
            lamp_spacing=(30.0, 45.0),
            lamp_missing=0.3,
            lamps_both_sides=0.0,
            signals=0.4,
            crossings=0.15,
            fences=0.5,
            front_barriers=0.3,
            hedge_share=0.6,
            front_grass=True,
            park_blocks=0.05,
            empty_lot_park=0.2,
            empty_lot_parking=0.05,
        ),
    ),
    "industrial": ProceduralConfig(
        blocks=(3, 3),
        block_size=(160.0, 260.0),
        jitter=3.0,
        drop_fraction=0.05,
        arterial_every=2,
        lot_size=(45.0, 90.0),
        lot_gap=(6.0, 14.0),
        setback=12.0,
        empty_lot_fraction=0.3,
        levels=(2, 3),
        storey_m=4.0,
        street_clearance=2.5,
        features=FeatureLayout(
            street_trees=0.1,
            tree_gap=0.4,
            lamps_both_sides=1.0,
            signals=0.6,
            crossings=0.2,
            fences=0.6,
            front_barriers=0.5,
            hedge_share=0.05,
            empty_lot_park=0.0,
            empty_lot_parking=0.6,
            lot_parking=0.7,
        ),
    ),
}


#: The us-grid made regular: equal blocks, no jitter or missing street, one house on every lot.
PRESETS["us-uniform"] = replace(
    PRESETS["us-grid"],
    block_size=(200.0, 200.0),
    block_size_north=(90.0, 90.0),
    jitter=0.0,
    drop_fraction=0.0,
    lot_size=(18.0, 18.0),
    lot_gap=(3.5, 3.5),
    empty_lot_fraction=0.0,
    features=replace(PRESETS["us-grid"].features, park_blocks=0.0, empty_lot_park=0.0, empty_lot_parking=0.0),
)


def preset(name: str, **overrides: object) -> ProceduralConfig:
    """The preset ``name`` with fields replaced by ``overrides``."""
    if name not in PRESETS:
        raise ValueError(f"unknown procedural preset {name!r}, expected one of {sorted(PRESETS)}")
    return replace(PRESETS[name], **overrides)


def procedural_city(
    seed: int, cfg: ProceduralConfig | None = None
) -> tuple[list[Road], list[Building], list[MapFeature]]:
    """Roads (one per grid edge, sharing the junction vertices), buildings (lots of each block) and map
    features (``holo.synth.placement``). The features draw from a random stream of their own, so the
    streets and the buildings are those of the same seed without them, but for the blocks left as parks."""
    cfg = cfg or ProceduralConfig()
    rng = np.random.default_rng(seed)
    frng = np.random.default_rng([seed, 1])
    nx_, ny_ = cfg.blocks[0] + 1, cfg.blocks[1] + 1
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(*cfg.block_size, nx_ - 1))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(*(cfg.block_size_north or cfg.block_size), ny_ - 1))])
    # The city starts ``margin`` metres north-east of the origin, so its frame has no negative coordinates
    # (nuScenes map frames and basemaps assume that).
    xs, ys = xs + cfg.margin, ys + cfg.margin
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    nodes = np.stack([gx, gy], -1) + rng.uniform(-cfg.jitter, cfg.jitter, (nx_, ny_, 2))

    edges = [((i, j), (i + 1, j), j) for i in range(nx_ - 1) for j in range(ny_)]
    edges += [((i, j), (i, j + 1), nx_ + i) for i in range(nx_) for j in range(ny_ - 1)]
    g = nx.Graph()
    g.add_edges_from((a, b) for a, b, _ in edges)
    order = rng.permutation(len(edges))
    dropped: set[int] = set()
    for k in order[: int(cfg.drop_fraction * len(edges))]:
        a, b, _ = edges[k]
        g.remove_edge(a, b)
        if nx.is_connected(g) and min(g.degree(a), g.degree(b)) >= 1:
            dropped.add(int(k))
        else:
            g.add_edge(a, b)

    roads = []
    for k, (a, b, line_id) in enumerate(edges):
        if k in dropped:
            continue
        pa, pb = nodes[a], nodes[b]
        # A gentle bend through a displaced midpoint gives curved streets.
        mid = (pa + pb) / 2 + rng.normal(0, cfg.jitter / 2, 2)
        coords = np.stack([pa, mid, pb])
        arterial = line_id % cfg.arterial_every == 0
        roads.append(
            Road(
                osm_id=k + 1,
                highway="secondary" if arterial else "residential",
                coords=coords,
                lanes=cfg.arterial_lanes if arterial and rng.random() < 0.5 else None,
                width=None if arterial else cfg.street_width,
                oneway=bool(not arterial and rng.random() < 0.15),
                tags={"name": f"Street {line_id}"},
            )
        )

    # Streets bend through displaced midpoints, blocks do not: keep the buildings off the carriageway
    # (its width as the world builder will give it) and its clearance.
    wcfg = WorldConfig()
    keep_out = shapely.union_all(
        [r.line.buffer(road_width(r, wcfg) / 2 + cfg.street_clearance) for r in roads]
    )
    shapely.prepare(keep_out)
    buildings = []
    lots: list[Lot] = []
    parks: list[shapely.Polygon] = []
    bid = 1
    for i in range(nx_ - 1):
        for j in range(ny_ - 1):
            quad = shapely.Polygon([nodes[i, j], nodes[i + 1, j], nodes[i + 1, j + 1], nodes[i, j + 1]])
            block = quad.buffer(-cfg.setback - 6.0, join_style="mitre")
            if block.is_empty or block.area < 200:
                continue
            park = frng.random() < cfg.features.park_blocks
            if park:
                parks.append(quad)
            for cell, fp, levels, front in _block_buildings(block, quad, cfg, rng):
                if park:
                    continue
                if fp is not None and keep_out.intersects(fp):
                    fp = None
                if fp is not None:
                    tags = {"building": "yes", "building:levels": str(levels)}
                    buildings.append(Building(bid, fp, cfg.storey_m * levels, tags))
                    bid += 1
                lots.append(Lot(cell, fp, front, i * ny_ + j))
    features = place_features(roads, buildings, lots, parks, cfg.features, frng, wcfg)
    return roads, buildings, features


def _block_buildings(
    block: shapely.Polygon, quad: shapely.Polygon, cfg: ProceduralConfig, rng: np.random.Generator
) -> list[tuple[shapely.Polygon, shapely.Polygon | None, int, tuple[float, float] | None]]:
    """(lot, footprint or None, storeys, front) of one block: its bounding box cut into lots, a building
    on most of them. A lot reaches out to the street (the edge of ``quad``, the block between the
    streets' centrelines) where it lies on the block's edge; ``front`` points from a lot to its street
    (None for an inner lot)."""
    x0, y0, x1, y1 = block.bounds
    qx0, qy0, qx1, qy1 = quad.bounds
    long_x = (x1 - x0) >= (y1 - y0)
    if cfg.lot_rows is None:
        nlx = max(1, round((x1 - x0) / rng.uniform(*cfg.lot_size)))
        nly = max(1, round((y1 - y0) / rng.uniform(*cfg.lot_size)))
    else:
        n_long = max(1, round(max(x1 - x0, y1 - y0) / rng.uniform(*cfg.lot_size)))
        nlx, nly = (n_long, cfg.lot_rows) if long_x else (cfg.lot_rows, n_long)
    lx, ly = np.linspace(x0, x1, nlx + 1), np.linspace(y0, y1, nly + 1)
    out = []
    for a in range(nlx):
        for b in range(nly):
            cell = shapely.intersection(
                shapely.box(
                    qx0 if a == 0 else lx[a],
                    qy0 if b == 0 else ly[b],
                    qx1 if a == nlx - 1 else lx[a + 1],
                    qy1 if b == nly - 1 else ly[b + 1],
                ),
                quad,
            )
            sides = [
                f
                for f, on in (
                    ((0.0, -1.0), b == 0),
                    ((0.0, 1.0), b == nly - 1),
                    ((-1.0, 0.0), a == 0),
                    ((1.0, 0.0), a == nlx - 1),
                )
                if on
            ]
            if cfg.house_depth is not None:  # a house faces the street on its lot's outer side
                if long_x:
                    sides = [(0.0, -1.0) if b == 0 else (0.0, 1.0)]
                else:
                    sides = [(-1.0, 0.0) if a == 0 else (1.0, 0.0)]
            front = sides[0] if sides else None
            if rng.random() < cfg.empty_lot_fraction:
                out.append((cell, None, 0, front))
                continue
            gap = rng.uniform(*cfg.lot_gap, 4)
            bx0, by0, bx1, by1 = lx[a] + gap[0], ly[b] + gap[1], lx[a + 1] - gap[2], ly[b + 1] - gap[3]
            if cfg.house_depth is not None:
                # A house faces the street on its lot's outer side and leaves the back yard empty.
                d = cfg.house_depth
                if long_x:
                    by0, by1 = (by0, min(by1, by0 + d)) if b == 0 else (max(by0, by1 - d), by1)
                else:
                    bx0, bx1 = (bx0, min(bx1, bx0 + d)) if a == 0 else (max(bx0, bx1 - d), bx1)
            fp = shapely.intersection(shapely.box(bx0, by0, bx1, by1), block)
            if fp.geom_type != "Polygon" or fp.area < 30:
                out.append((cell, None, 0, front))
                continue
            out.append((cell, fp, int(rng.integers(cfg.levels[0], cfg.levels[1] + 1)), front))
    return out
