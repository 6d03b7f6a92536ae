"""Ray-cast rendering of the six cameras with Intel Embree (embreex): RGB images and semantic sidecars.

Walls, cars and what map features stand on the ground (trees, poles, barriers) are triangle meshes in
Embree scenes; the flat ground z = 0 is intersected analytically and classified through a top-down
raster of the true surfaces (road, marking, sidewalk, terrain, and the features' grass, parking lots
and bays, footways and zebra crossings). Every step is vectorised over all rays of all cameras at once.
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
import shapely
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from holo.synth.features import GROUND_FEATURES
from holo.synth.lighting import Lighting
from holo.synth.rig import Camera
from holo.synth.world import CAR_BOXES, CLASSES, World

_GROUND_ALBEDO = {  # linear RGB per ground class
    CLASSES["road"]: (0.09, 0.09, 0.095),
    CLASSES["lane_marking"]: (0.65, 0.65, 0.62),
    CLASSES["sidewalk"]: (0.28, 0.27, 0.25),
    CLASSES["terrain"]: (0.1, 0.16, 0.05),
    CLASSES["grass"]: (0.07, 0.22, 0.04),
    CLASSES["parking"]: (0.12, 0.12, 0.125),
    CLASSES["crossing"]: (0.7, 0.7, 0.67),
}
#: Ground classes that stay matt in the rain.
_MATT = (CLASSES["terrain"], CLASSES["grass"])
#: Emission of a street lamp's head after dark (linear RGB).
_LAMP_GLOW = (1.6, 1.3, 0.8)
_FACADES = np.array(
    [
        [0.5, 0.45, 0.38],
        [0.6, 0.58, 0.52],
        [0.45, 0.22, 0.15],
        [0.35, 0.35, 0.37],
        [0.65, 0.55, 0.35],
        [0.25, 0.27, 0.3],
        [0.55, 0.5, 0.45],
    ]
)
_CAR_PAINT = np.array(
    [
        [0.7, 0.7, 0.72],
        [0.05, 0.05, 0.05],
        [0.4, 0.05, 0.04],
        [0.05, 0.1, 0.3],
        [0.3, 0.3, 0.32],
        [0.8, 0.8, 0.8],
    ]
)
_FAR = 1e4
_FACES_PER_CAR = 12 * len(CAR_BOXES)


@functools.cache
def _pool(workers: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(workers, thread_name_prefix="holo-render")


def fractal_noise(size: int, rng: np.random.Generator, beta: float = 2.0) -> np.ndarray:
    """Tileable [size, size] 1/f^beta noise in [0, 1] (spectral synthesis, so it wraps seamlessly)."""
    f = np.fft.fftfreq(size)
    r = np.hypot(*np.meshgrid(f, f))
    r[0, 0] = 1.0
    spec = np.fft.fft2(rng.standard_normal((size, size))) / r ** (beta / 2)
    spec[0, 0] = 0.0
    n = np.real(np.fft.ifft2(spec))
    return ((n - n.min()) / (n.max() - n.min())).astype(np.float32)


@dataclass
class GroundRaster:
    """Top-down class raster of the ground over a box: row 0 at ``y1``, column 0 at ``x0``."""

    classes: np.ndarray  # [H, W] uint8
    x0: float
    y1: float
    mpp: float

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        c = np.floor((x - self.x0) / self.mpp).astype(np.int64)
        r = np.floor((self.y1 - y) / self.mpp).astype(np.int64)
        h, w = self.classes.shape
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        out = np.full(x.shape, CLASSES["terrain"], np.uint8)
        out[inside] = self.classes[r[inside], c[inside]]
        return out


def fill_geometry(
    img: np.ndarray, geom: shapely.Geometry, value: int, x0: float, y1: float, mpp: float
) -> None:
    """Fill the polygons of ``geom`` into a north-up raster whose top-left corner is (x0, y1) metres."""
    polys = [g for g in getattr(geom, "geoms", [geom]) if g.geom_type == "Polygon" and not g.is_empty]
    rings = [r for p in polys for r in (p.exterior, *p.interiors)]
    if not rings:
        return
    shift = 4
    pts = [
        np.round(((np.asarray(r.coords)[:, :2] - [x0, y1]) * [1, -1] / mpp - 0.5) * (1 << shift)).astype(
            np.int32
        )
        for r in rings
    ]
    cv2.fillPoly(img, pts, int(value), lineType=cv2.LINE_8, shift=shift)


def ground_raster(world: World, bbox: tuple[float, float, float, float], mpp: float = 0.1) -> GroundRaster:
    """Rasterise the true ground classes over ``bbox`` (xmin, ymin, xmax, ymax): terrain, the features'
    grass, parking lots, bay lines and footways, then sidewalks, roads, lane markings and crossings."""
    x0, y0, x1, y1 = bbox
    w, h = int(np.ceil((x1 - x0) / mpp)), int(np.ceil((y1 - y0) / mpp))
    img = np.full((h, w), CLASSES["terrain"], np.uint8)
    feats = world.ground_features
    layers = [(feats.get(k), GROUND_FEATURES[k]) for k in ("grass", "parking", "parking_bays", "footway")]
    layers += [(world.sidewalk, "sidewalk"), (world.drivable, "road"), (world.markings, "lane_marking")]
    layers += [(feats.get("crossing"), GROUND_FEATURES["crossing"])]
    for geom, cls in layers:
        if geom is not None and not geom.is_empty:
            fill_geometry(img, shapely.clip_by_rect(geom, x0, y0, x1, y1), CLASSES[cls], x0, y1, mpp)
    return GroundRaster(img, x0, y1, mpp)


@functools.cache
def _car_template() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    verts, faces, part = [], [], []
    for k, (ln, wd, ht, z0) in enumerate(CAR_BOXES):
        b = trimesh.creation.box(extents=(ln, wd, ht))
        verts.append(b.vertices + np.array([0.0, 0.0, z0 + ht / 2]))
        faces.append(b.faces + sum(len(v) for v in verts[:-1]))
        part.append(np.full(len(b.faces), k))
    return np.concatenate(verts), np.concatenate(faces), np.concatenate(part)


def car_mesh(cars: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Box meshes of cars at [N, 3] (x, y, yaw): vertices, faces and the box index (0 body, 1 cabin) per face."""
    tv, tf, tp = _car_template()
    c, s = np.cos(cars[:, 2]), np.sin(cars[:, 2])
    rot = np.zeros((len(cars), 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    v = tv[None] @ rot.transpose(0, 2, 1) + np.c_[cars[:, :2], np.zeros(len(cars))][:, None]
    f = tf[None] + (len(tv) * np.arange(len(cars)))[:, None, None]
    return v.reshape(-1, 3), f.reshape(-1, 3).astype(np.int32), np.tile(tp, len(cars))


def _c32(a: np.ndarray) -> np.ndarray:
    """C-contiguous float32 view of ``a``, copying only when needed."""
    return np.ascontiguousarray(a, dtype=np.float32)


class _Scene:
    """An Embree scene over one or more meshes; face ids run on across the meshes in order."""

    def __init__(self, meshes: list[tuple[np.ndarray, np.ndarray]]) -> None:
        meshes = [(v, f) for v, f in meshes if len(f)]
        self.n_faces = sum(len(f) for _, f in meshes)
        self.offsets = np.cumsum([0] + [len(f) for _, f in meshes])[:-1]
        self.scene = rtcore_scene.EmbreeScene()
        for v, f in meshes:
            TriangleMesh(self.scene, v.astype(np.float32), f.astype(np.int32))
        if self.n_faces:  # the first query commits the scene: do it here, before threads share it
            self.scene.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32))

    def hit(self, o: np.ndarray, d: np.ndarray, far: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First hit within ``far``: distance (inf if none), face id (-1) and geometric normal."""
        n = len(d)
        if not self.n_faces or n == 0:
            return np.full(n, np.inf, np.float32), np.full(n, -1, np.int64), np.zeros((n, 3), np.float32)
        f32 = np.float32
        # dists is overwritten by Embree with the hit distances: hand it a private copy.
        res = self.scene.run(_c32(o), _c32(d), dists=np.array(far, dtype=f32), output=1)
        prim = res["primID"].astype(np.int64)
        hit = prim >= 0
        prim[hit] += self.offsets[res["geomID"][hit]]
        t = np.where(hit, res["tfar"], f32(np.inf))
        return t, prim, _c32(res["Ng"])

    def occluded(self, o: np.ndarray, d: np.ndarray, far: float) -> np.ndarray:
        """Whether anything lies within ``far`` along each ray (any-hit query)."""
        if not self.n_faces or len(d) == 0:
            return np.zeros(len(d), bool)
        dists = np.full(len(d), far, np.float32)
        return self.scene.run(_c32(o), _c32(d), dists=dists, query="OCCLUDED") >= 0


@dataclass
class RenderedFrame:
    """One sample rendered by every camera: RGB [C, H, W, 3] uint8, classes [C, H, W] uint8 and car ids.

    ``car`` [C, H, W] int32 is -1 off cars, k for parked car k and ``n_parked + j`` for moving car j.
    """

    rgb: np.ndarray
    semantic: np.ndarray
    car: np.ndarray


class _Surfaces(NamedTuple):
    """Per ray: class, car id (-1 off cars), linear albedo [n, 3], glossiness and emission [n, 3]."""

    sem: np.ndarray
    car: np.ndarray
    albedo: np.ndarray
    spec: np.ndarray
    emissive: np.ndarray


class Renderer:
    """Renders a world through a camera rig; static meshes are built once, traffic per frame."""

    def __init__(self, world: World, cameras: list[Camera], parked_cars: np.ndarray, seed: int) -> None:
        rng = np.random.default_rng(seed)
        self.world, self.cameras = world, cameras
        walls, props = world.walls, world.props
        cv, cf, cp = (
            car_mesh(parked_cars) if len(parked_cars) else (np.zeros((0, 3)), np.zeros((0, 3), int), [])
        )
        # Face ids: walls, then parked cars, then the features' props, then (per frame) the traffic.
        self.n_wall_faces = len(walls.faces)
        self.n_car_end = self.n_wall_faces + len(cf)
        self.static_mesh = (
            np.concatenate([walls.vertices, cv, props.vertices]).astype(np.float32),
            np.concatenate(
                [walls.faces, cf + len(walls.vertices), props.faces + len(walls.vertices) + len(cv)]
            ).astype(np.int32),
        )
        self.n_static_faces = len(self.static_mesh[1])
        self.prop_class = props.face_class
        self.prop_albedo = props.face_albedo
        self.prop_glow = props.face_glow
        self.static = _Scene([self.static_mesh])
        nb = max(len(world.buildings), 1)
        self.facade = _FACADES[rng.integers(len(_FACADES), size=nb)] * rng.uniform(0.8, 1.2, (nb, 1))
        self.facade_f32 = self.facade.astype(np.float32)
        self.window_seed = rng.integers(1 << 30, size=nb)
        # float32 copies: the per-pixel facade maths must not upcast two million hits to float64.
        self.face_s0 = walls.face_s0.astype(np.float32)
        self.face_p0 = walls.face_p0.astype(np.float32)
        self.face_dir = walls.face_dir.astype(np.float32)
        self.parked_part = np.asarray(cp, int)
        self.n_parked = len(parked_cars)
        self.parked_paint = _CAR_PAINT[rng.integers(len(_CAR_PAINT), size=len(parked_cars))]
        self.noise_fine = fractal_noise(512, rng, 1.2)
        h0, w0 = cameras[0].height, cameras[0].width
        self.sensor_noise = rng.standard_normal((h0 + h0 // 2, w0 + w0 // 2, 3), dtype=np.float32)
        self.noise_coarse = fractal_noise(512, rng, 2.2)
        self.workers = max(1, min(len(os.sched_getaffinity(0)), 4))
        self.rays = np.concatenate([c.pixel_rays().reshape(-1, 3) for c in cameras]).astype(np.float32)
        self.origins = np.concatenate(
            [np.broadcast_to(c.translation, (c.width * c.height, 3)) for c in cameras]
        ).astype(np.float32)

    def _tex(self, tex: np.ndarray, a: np.ndarray, b: np.ndarray, scale: float) -> np.ndarray:
        n = tex.shape[0]
        return tex[(np.floor(a / scale).astype(np.int64) % n), (np.floor(b / scale).astype(np.int64) % n)]

    def _sky(self, d: np.ndarray, light: Lighting) -> np.ndarray:
        f32 = np.float32
        m = (1 - np.clip(d[:, 2], 0.0, 1.0)[:, None]) ** 2
        sky = light.sky_horizon.astype(f32) * m + light.sky_zenith.astype(f32) * (1 - m)
        glow = np.clip(d @ light.sun_dir.astype(f32), 0.0, 1.0)[:, None]
        for _ in range(6):  # glow ** 64 by squaring
            glow = glow * glow
        return sky + glow * light.sun_rgb.astype(f32) * 0.5

    def render(
        self,
        pose: np.ndarray,
        traffic: np.ndarray,
        traffic_paint: np.ndarray,
        light: Lighting,
        ground: GroundRaster,
        rng: np.random.Generator,
    ) -> RenderedFrame:
        """Render at ego ``pose`` (x, y, yaw) with moving cars ``traffic`` [K, 3] (world) painted by index."""
        f32 = np.float32
        c, s = np.cos(pose[2]), np.sin(pose[2])
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], f32)
        d = self.rays @ rot.T
        o = self.origins @ rot.T + np.array([pose[0], pose[1], 0.0], f32)
        dyn_v, dyn_f, dyn_p = (
            car_mesh(traffic) if len(traffic) else (np.zeros((0, 3)), np.zeros((0, 3), int), [])
        )
        # One scene per frame with the traffic: rebuilding the BVH (tens of ms) is cheaper than a second pass.
        scene = _Scene([self.static_mesh, (dyn_v, dyn_f)]) if len(traffic) else self.static
        paint = _CAR_PAINT[np.asarray(traffic_paint, int) % len(_CAR_PAINT)]
        # numpy releases the GIL in its kernels, so shading chunks of rays in threads uses every core.
        bounds = np.linspace(0, len(d), self.workers + 1).astype(int)
        parts = list(
            _pool(self.workers).map(
                lambda k: self._shade(
                    o[bounds[k] : bounds[k + 1]],
                    d[bounds[k] : bounds[k + 1]],
                    scene,
                    np.asarray(dyn_p, int),
                    paint,
                    pose,
                    light,
                    ground,
                ),
                range(self.workers),
            )
        )
        col = np.concatenate([c for c, _, _ in parts])
        sem = np.concatenate([m for _, m, _ in parts])
        car = np.concatenate([k for _, _, k in parts])
        return self._develop(col, sem, car, light, rng)

    def _shade(
        self,
        o: np.ndarray,
        d: np.ndarray,
        scene: _Scene,
        dyn_p: np.ndarray,
        traffic_paint: np.ndarray,
        pose: np.ndarray,
        light: Lighting,
        ground: GroundRaster,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Trace and shade rays (world origins ``o`` and directions ``d``): linear RGB, class and car id per ray."""
        f32 = np.float32
        down = d[:, 2] < -1e-6
        t_ground = np.full(len(d), np.inf, f32)
        t_ground[down] = -o[down, 2] / d[down, 2]
        far = np.minimum(t_ground, f32(_FAR))
        t_m, f_m, n_m = scene.hit(o, d, far)
        t = np.minimum(t_m, t_ground)
        kind = np.select([t == np.inf, t == t_ground], [0, 1], 2).astype(np.uint8)  # sky, ground, mesh
        t0 = np.where(kind > 0, t, f32(0))
        p = o + d * t0[:, None]
        surf = self._surfaces(p, kind, f_m, dyn_p, traffic_paint, light, ground)
        col = self._light(d, p, t0, kind, n_m, surf, scene, pose, light)
        return col, surf.sem, surf.car

    def _surfaces(
        self,
        p: np.ndarray,
        kind: np.ndarray,
        f_m: np.ndarray,
        dyn_p: np.ndarray,
        traffic_paint: np.ndarray,
        light: Lighting,
        ground: GroundRaster,
    ) -> _Surfaces:
        """Class, car id and material of each ray's hit point ``p`` (``kind``: 0 sky, 1 ground, 2 mesh)."""
        f32 = np.float32
        n = len(p)
        sem = np.zeros(n, np.uint8)
        car = np.full(n, -1, np.int32)
        albedo = np.zeros((n, 3), f32)
        spec = np.zeros(n, f32)
        emissive = np.zeros((n, 3), f32)

        # Ground: class from the raster, albedo modulated by two scales of world-anchored noise.
        g = np.flatnonzero(kind == 1)
        gx, gy = p[g, 0], p[g, 1]
        gc = ground.lookup(gx, gy)
        sem[g] = gc
        lut = np.zeros((256, 3), f32)
        for k, v in _GROUND_ALBEDO.items():
            lut[k] = v
        grain = 0.84 + 0.72 * self._tex(self.noise_fine, gx, gy, 0.05) * self._tex(
            self.noise_coarse, gx, gy, 0.5
        )
        albedo[g] = lut[gc] * grain[:, None]
        spec[g] = f32(light.wet) * np.where(np.isin(gc, _MATT), f32(0.1), f32(1.0))

        # Walls: facade colour per building, a window grid in facade coordinates (along-wall u, height z).
        ws = np.flatnonzero((kind == 2) & (f_m < self.n_wall_faces))
        fw = f_m[ws]
        sem[ws] = CLASSES["building"]
        b = self.world.walls.face_building[fw]
        u = self.face_s0[fw] + np.einsum("ij,ij->i", p[ws, :2] - self.face_p0[fw], self.face_dir[fw])
        z = p[ws, 2]
        fh = np.float32(self.world.config.floor_height)
        um, zm = np.mod(u, 3.2), np.mod(z, fh)
        win = (um > 0.9) & (um < 2.3) & (zm > 0.9) & (zm < 2.3) & (z > fh)
        alb = self.facade_f32[b] * (0.75 + 0.5 * self._tex(self.noise_fine, u, z, 0.03))[:, None]
        alb[win] = (0.05, 0.06, 0.08)
        albedo[ws] = alb
        spec[ws] = np.where(win, f32(0.6), f32(0.0))
        if light.lit_windows > 0:
            cell = np.floor(u / 3.2).astype(np.int64) * 7919 + np.floor(z / fh).astype(np.int64) * 104729
            lit = win & (((cell + self.window_seed[b]) * 2654435761) % 1000 < light.lit_windows * 1000)
            emissive[ws[lit]] = (0.9, 0.7, 0.4)

        # Props of the map features: per-face class and albedo, a little world-anchored grain; lamp
        # heads glow after dark.
        mesh = kind == 2
        pm = np.flatnonzero(mesh & (f_m >= self.n_car_end) & (f_m < self.n_static_faces))
        if len(pm):
            fp = f_m[pm] - self.n_car_end
            sem[pm] = self.prop_class[fp]
            q = p[pm]
            grain = 0.8 + 0.4 * self._tex(self.noise_fine, q[:, 0] + q[:, 1], q[:, 2], 0.04)
            albedo[pm] = self.prop_albedo[fp] * grain[:, None]
            if light.lit_windows > 0:
                emissive[pm[self.prop_glow[fp]]] = _LAMP_GLOW

        # Cars: paint on the body, dark glass on the cabin.
        for mask, part, paint, base, first_id in (
            (
                mesh & (f_m >= self.n_wall_faces) & (f_m < self.n_car_end),
                self.parked_part,
                self.parked_paint,
                self.n_wall_faces,
                0,
            ),
            (mesh & (f_m >= self.n_static_faces), dyn_p, traffic_paint, self.n_static_faces, self.n_parked),
        ):
            if not mask.any():
                continue
            fi = f_m[mask] - base
            cabin = part[fi] == 1
            albedo[mask] = np.where(cabin[:, None], f32([0.04, 0.05, 0.06]), paint[fi // _FACES_PER_CAR])
            spec[mask] = np.where(cabin, f32(0.7), f32(0.3))
            sem[mask] = CLASSES["car"]
            car[mask] = first_id + fi // _FACES_PER_CAR
        return _Surfaces(sem, car, albedo, spec, emissive)

    def _light(
        self,
        d: np.ndarray,
        p: np.ndarray,
        t0: np.ndarray,
        kind: np.ndarray,
        n_m: np.ndarray,
        surf: _Surfaces,
        scene: _Scene,
        pose: np.ndarray,
        light: Lighting,
    ) -> np.ndarray:
        """Linear RGB of each ray: sun (with shadow rays) and ambient light, headlights, glossy
        reflections of the sky, emission, fog, and the sky where nothing was hit."""
        f32 = np.float32
        hit = kind > 0
        albedo, spec = surf.albedo, surf.spec
        # Normals: up on the ground, the geometric normal facing the camera on meshes.
        normal = np.zeros((len(d), 3), f32)
        normal[kind == 1] = (0.0, 0.0, 1.0)
        mi = np.flatnonzero(kind == 2)
        nm = n_m[mi]
        nm *= (-np.sign(np.einsum("ij,ij->i", nm, d[mi])) / np.maximum(np.linalg.norm(nm, axis=1), 1e-9))[
            :, None
        ]
        normal[mi] = nm

        sun = light.sun_dir.astype(f32)
        lam = np.clip(normal @ sun, 0.0, 1.0) * hit
        li = np.flatnonzero(lam > 0)
        if len(li) and light.shadows:  # shadow rays towards the sun, any-hit
            so = p[li] + normal[li] * f32(0.02)
            sd = np.ascontiguousarray(np.broadcast_to(sun, so.shape))
            lam[li[scene.occluded(so, sd, 500.0)]] = 0.0
        col = albedo * (light.ambient_rgb.astype(f32) + lam[:, None] * light.sun_rgb.astype(f32))
        if light.headlights:
            c, s = np.cos(pose[2]), np.sin(pose[2])
            lo = np.array([pose[0] + 3.5 * c, pose[1] + 3.5 * s, 0.7], f32)
            v = p - lo
            dist = np.maximum(np.linalg.norm(v, axis=1), f32(0.5))
            cone = np.clip(((v[:, 0] * f32(c) + v[:, 1] * f32(s)) / dist - f32(0.85)) / f32(0.15), 0.0, 1.0)
            col += albedo * (cone * f32(40.0) / dist**2)[:, None] * f32([1.0, 0.95, 0.85])
        sp = np.flatnonzero(spec > 0)
        if len(sp):  # glossy surfaces (wet road, glass) mirror the sky
            col[sp] += spec[sp, None] * f32(0.25) * self._sky(d[sp] * f32([1, 1, -1]), light)
        col += surf.emissive
        fog = np.exp(-f32(light.fog_density) * t0)[:, None]
        col = col * fog + light.sky_horizon.astype(f32) * (1 - fog)
        sky = np.flatnonzero(~hit)
        col[sky] = self._sky(d[sky], light)
        return col

    def _develop(
        self, colour: np.ndarray, sem: np.ndarray, car: np.ndarray, light: Lighting, rng: np.random.Generator
    ) -> RenderedFrame:
        """Tone-map, add rain streaks and sensor noise, and split the rays back into camera images."""
        cam = self.cameras[0]
        shape = (len(self.cameras), cam.height, cam.width)
        img = np.sqrt(
            1.0 - np.exp(-np.float32(light.exposure) * colour.reshape(*shape, 3))
        )  # tone map, ~gamma 2
        if light.rain_streaks > 0:
            drops = (rng.random(shape) < 0.002 * light.rain_streaks).astype(np.float32)
            k = np.zeros((15, 15), np.float32)
            cv2.line(k, (5, 0), (9, 14), 1.0, 1)
            for i in range(shape[0]):
                img[i] += 0.25 * cv2.filter2D(drops[i], -1, k / k.sum() * 4)[..., None]
        # Sensor noise: a random window of a pre-drawn noise field per camera (drawing 6.5 M normals per
        # frame would cost more than the shading).
        oy = rng.integers(0, self.sensor_noise.shape[0] - shape[1] + 1, shape[0])
        ox = rng.integers(0, self.sensor_noise.shape[1] - shape[2] + 1, shape[0])
        noise = np.stack(
            [self.sensor_noise[y : y + shape[1], x : x + shape[2]] for y, x in zip(oy, ox, strict=True)]
        )
        img = img * 255.0 + noise * np.float32(light.noise_sigma)
        rgb = np.clip(img, 0, 255).astype(np.uint8)
        return RenderedFrame(rgb, sem.reshape(shape), car.reshape(shape))
