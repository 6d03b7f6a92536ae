"""Drives along the drivable graph: routes, a curvature-limited speed profile and 2 Hz keyframes."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.ndimage import gaussian_filter1d

from holo.errors import InputError
from holo.synth.world import SPEED_LIMIT, World


@dataclass(frozen=True)
class DriveConfig:
    """Driving behaviour (SI units)."""

    duration_s: float = 20.0
    keyframe_hz: float = 2.0
    lateral_accel: float = 2.0
    accel: float = 1.5
    decel: float = 2.5
    speed_factor: tuple[float, float] = (0.65, 1.0)
    max_turn_rad: float = 2.2
    smooth_sigma_m: float = 3.0
    step_m: float = 0.25
    max_tries: int = 200


@dataclass
class Trajectory:
    """Poses of one vehicle at the keyframes: times (s), positions [N, 2] (ENU m), yaw [N] (rad)."""

    t: np.ndarray
    xy: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray

    @property
    def poses(self) -> np.ndarray:
        """[N, 3] (x, y, yaw)."""
        return np.c_[self.xy, self.yaw]


def _allowed(world: World, a: tuple, b: tuple) -> bool:
    src = world.graph.edges[a, b]["oneway_from"]
    return src is None or src == a


def _route(world: World, start: tuple, nxt: tuple, length: float, rng: np.random.Generator) -> list[tuple]:
    """Random walk from edge (start, nxt) preferring small turns, until ``length`` metres or a dead end."""
    path, total = [start, nxt], float(np.hypot(nxt[0] - start[0], nxt[1] - start[1]))
    while total < length:
        p, n = np.array(path[-2]), np.array(path[-1])
        heading = np.arctan2(*(n - p)[::-1])
        cands, turns = [], []
        for m in world.graph.neighbors(path[-1]):
            if m == path[-2] or not _allowed(world, path[-1], m):
                continue
            d = np.array(m) - n
            turn = np.angle(np.exp(1j * (np.arctan2(d[1], d[0]) - heading)))
            if abs(turn) <= 2.2:
                cands.append(m)
                turns.append(abs(turn))
        if not cands:
            break
        w = np.exp(-1.5 * np.array(turns))
        m = cands[rng.choice(len(cands), p=w / w.sum())]
        total += float(np.hypot(m[0] - n[0], m[1] - n[1]))
        path.append(m)
    return path


def _speed_profile(kappa: np.ndarray, ds: float, v_cruise: float, cfg: DriveConfig) -> np.ndarray:
    v = np.minimum(v_cruise, np.sqrt(cfg.lateral_accel / np.maximum(np.abs(kappa), 1e-6)))
    for i in range(1, len(v)):  # acceleration limit forwards, braking limit backwards
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + 2 * cfg.accel * ds))
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * cfg.decel * ds))
    return np.maximum(v, 0.5)


def drive(
    world: World,
    rng: np.random.Generator,
    cfg: DriveConfig | None = None,
    near: np.ndarray | None = None,
    near_radius: float = 150.0,
    region: shapely.Geometry | None = None,
) -> Trajectory:
    """One drive of ``cfg.duration_s`` along the graph, in the right-hand lane, poses on the drivable area.

    ``near`` restricts the start to graph nodes within ``near_radius`` metres of a point (for traffic);
    ``region`` keeps every keyframe inside a polygon (for train and validation areas that do not overlap).
    """
    cfg = cfg or DriveConfig()
    g = world.graph
    nodes = list(g.nodes)
    if near is not None:
        xy = np.array(nodes)
        nodes = [nodes[i] for i in np.flatnonzero(np.hypot(*(xy - near).T) < near_radius)] or nodes
    if region is not None:
        xy = np.array(nodes)
        nodes = [nodes[i] for i in np.flatnonzero(shapely.contains_xy(region, xy[:, 0], xy[:, 1]))]
        if not nodes:
            raise InputError(f"no road of the world lies inside the drive region {region.bounds}")
    n_key = round(cfg.duration_s * cfg.keyframe_hz) + 1
    inner = world.drivable.buffer(-0.5)
    if region is not None:
        inner = inner.intersection(region)
    shapely.prepare(inner)
    for _ in range(cfg.max_tries):
        a = nodes[rng.integers(len(nodes))]
        nbrs = [b for b in g.neighbors(a) if _allowed(world, a, b)]
        if not nbrs:
            continue
        b = nbrs[rng.integers(len(nbrs))]
        road = world.roads[g.edges[a, b]["road"]]
        v_cruise = SPEED_LIMIT.get(road.highway.removesuffix("_link"), 8.3) * rng.uniform(*cfg.speed_factor)
        length = v_cruise * cfg.duration_s + 30.0
        path = _route(world, a, b, length, rng)
        edges = [g.edges[p, q] for p, q in itertools.pairwise(path)]
        if any(e["oneway_from"] is not None for e in edges):
            offset = 0.0
        else:
            offset = min(world.road_width[e["road"]] for e in edges) / 4
        line = shapely.LineString(path)
        if offset > 0:
            line = shapely.offset_curve(line, -offset, join_style="round")
            if line.geom_type != "LineString":
                continue
        if line.length < length - 20.0:
            continue
        s = np.arange(0.0, line.length, cfg.step_m)
        pts = shapely.get_coordinates(shapely.line_interpolate_point(line, s))
        pts = gaussian_filter1d(pts, cfg.smooth_sigma_m / cfg.step_m, axis=0, mode="nearest")
        d = np.gradient(pts, cfg.step_m, axis=0)
        heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        kappa = np.gradient(heading, cfg.step_m)
        v = _speed_profile(kappa, cfg.step_m, v_cruise, cfg)
        t_at = np.concatenate([[0.0], np.cumsum(cfg.step_m / v[:-1])])
        tk = np.arange(n_key) / cfg.keyframe_hz
        if t_at[-1] < tk[-1]:
            continue
        xy = np.stack([np.interp(tk, t_at, pts[:, 0]), np.interp(tk, t_at, pts[:, 1])], -1)
        yaw = np.angle(np.exp(1j * np.interp(tk, t_at, heading)))
        if not shapely.contains_xy(inner, xy[:, 0], xy[:, 1]).all():
            continue
        return Trajectory(tk, xy, yaw, np.interp(tk, t_at, v))
    raise InputError(
        f"could not find a {cfg.duration_s:g} s drive on the road network after {cfg.max_tries} tries "
        "(the drivable roads are too short or disconnected)"
    )
