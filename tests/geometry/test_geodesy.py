import numpy as np
import pytest
from pyproj import Transformer

from holo.geometry import LocalENU

BOSTON = (42.336849169438615, -71.05785369873047)  # nuScenes boston-seaport map origin (facts.md)


def _independent_enu(lat0, lon0, h0, lat, lon, h):
    """ENU from pyproj's ECEF and the textbook ECEF->ENU rotation (a separate path from holo's)."""
    to_ecef = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    x0 = np.array(to_ecef.transform(lon0, lat0, h0))
    x = np.stack(to_ecef.transform(lon, lat, h), -1)
    phi, lam = np.radians(lat0), np.radians(lon0)
    r = np.array(
        [
            [-np.sin(lam), np.cos(lam), 0.0],
            [-np.sin(phi) * np.cos(lam), -np.sin(phi) * np.sin(lam), np.cos(phi)],
            [np.cos(phi) * np.cos(lam), np.cos(phi) * np.sin(lam), np.sin(phi)],
        ]
    )
    return (x - x0) @ r.T


def test_origin_maps_to_zero():
    enu = LocalENU(*BOSTON)
    np.testing.assert_allclose(enu.to_enu(*BOSTON), 0.0, atol=1e-6)


def test_agrees_with_ecef_enu_at_20km_to_the_mm():
    enu = LocalENU(*BOSTON, 10.0)
    rng = np.random.default_rng(0)
    ang = rng.uniform(0, 2 * np.pi, 64)
    # About 20 km away in every direction (1 deg lat ~ 111 km).
    lat = BOSTON[0] + 0.18 * np.sin(ang)
    lon = BOSTON[1] + 0.18 / np.cos(np.radians(BOSTON[0])) * np.cos(ang)
    h = rng.uniform(-20, 50, 64)
    ours = enu.to_enu(lat, lon, h)
    ref = _independent_enu(*BOSTON, 10.0, lat, lon, h)
    assert np.linalg.norm(ours[:, :2], axis=1).min() > 19_000
    np.testing.assert_allclose(ours, ref, atol=1e-3)


def test_agrees_with_pymap3d():
    pymap3d = pytest.importorskip("pymap3d")
    enu = LocalENU(1.2882100868743724, 103.78475189208984)
    lat, lon = 1.30, 103.80
    e, n, u = pymap3d.geodetic2enu(lat, lon, 0.0, enu.lat0, enu.lon0, 0.0)
    np.testing.assert_allclose(enu.to_enu(lat, lon), [e, n, u], atol=1e-3)


def test_round_trip():
    enu = LocalENU(60.17, 24.94)
    pts = np.array([[0.0, 0.0, 0.0], [1500.0, -800.0, 3.0], [-20_000.0, 20_000.0, -5.0]])
    geo = enu.to_geodetic(pts[:, 0], pts[:, 1], pts[:, 2])
    back = enu.to_enu(geo[:, 0], geo[:, 1], geo[:, 2])
    np.testing.assert_allclose(back, pts, atol=1e-6)


def test_east_is_x_north_is_y():
    enu = LocalENU(*BOSTON)
    e = enu.to_enu_2d(BOSTON[0], BOSTON[1] + 0.001)
    n = enu.to_enu_2d(BOSTON[0] + 0.001, BOSTON[1])
    assert e[0] > 80 and abs(e[1]) < 0.1
    assert n[1] > 110 and abs(n[0]) < 0.1


def test_invalid_origin():
    with pytest.raises(ValueError, match="latitude"):
        LocalENU(95.0, 0.0)
