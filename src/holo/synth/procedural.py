"""Procedural worlds: a jittered grid road network with building blocks, as OSM-like elements."""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np
import shapely

from holo.osm.types import Building, Road


@dataclass(frozen=True)
class ProceduralConfig:
    """Layout of a procedural city (metres)."""

    blocks: tuple[int, int] = (5, 5)
    block_size: tuple[float, float] = (70.0, 130.0)
    jitter: float = 6.0
    drop_fraction: float = 0.12
    arterial_every: int = 3
    lot_size: tuple[float, float] = (14.0, 30.0)
    setback: float = 5.5
    empty_lot_fraction: float = 0.15
    margin: float = 60.0


def procedural_city(seed: int, cfg: ProceduralConfig | None = None) -> tuple[list[Road], list[Building]]:
    """Roads (one per grid edge, sharing the junction vertices) and buildings (lots of each block)."""
    cfg = cfg or ProceduralConfig()
    rng = np.random.default_rng(seed)
    nx_, ny_ = cfg.blocks[0] + 1, cfg.blocks[1] + 1
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(*cfg.block_size, nx_ - 1))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(*cfg.block_size, ny_ - 1))])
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
                lanes=4 if arterial and rng.random() < 0.5 else None,
                oneway=bool(not arterial and rng.random() < 0.15),
                tags={"name": f"Street {line_id}"},
            )
        )

    buildings = []
    bid = 1
    for i in range(nx_ - 1):
        for j in range(ny_ - 1):
            quad = shapely.Polygon([nodes[i, j], nodes[i + 1, j], nodes[i + 1, j + 1], nodes[i, j + 1]])
            block = quad.buffer(-cfg.setback - 6.0, join_style="mitre")
            if block.is_empty or block.area < 200:
                continue
            x0, y0, x1, y1 = block.bounds
            nlx = max(1, round((x1 - x0) / rng.uniform(*cfg.lot_size)))
            nly = max(1, round((y1 - y0) / rng.uniform(*cfg.lot_size)))
            lx, ly = np.linspace(x0, x1, nlx + 1), np.linspace(y0, y1, nly + 1)
            for a in range(nlx):
                for b in range(nly):
                    if rng.random() < cfg.empty_lot_fraction:
                        continue
                    gap = rng.uniform(0.0, 2.5, 4)
                    lot = shapely.box(lx[a] + gap[0], ly[b] + gap[1], lx[a + 1] - gap[2], ly[b + 1] - gap[3])
                    fp = shapely.intersection(lot, block)
                    if fp.geom_type != "Polygon" or fp.area < 30:
                        continue
                    levels = int(rng.integers(2, 9))
                    buildings.append(
                        Building(bid, fp, 3.0 * levels, {"building": "yes", "building:levels": str(levels)})
                    )
                    bid += 1
    return roads, buildings
