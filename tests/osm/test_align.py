import math

import numpy as np
import pymap3d
import pytest
from pyproj import Geod

from holo.errors import InputError
from holo.osm import KNOWN_ORIGINS, Alignment, resolve_origin
from holo.osm.align import AV2_ORIGINS, NUSCENES_DRIFT_DEG, NUSCENES_ORIGINS


@pytest.mark.parametrize("name", list(NUSCENES_ORIGINS))
def test_nuscenes_origin_applies_the_drift_before_enu(name):
    a = resolve_origin(name.upper())
    assert a.name == name and a.utm_zone is None
    lat0, lon0 = NUSCENES_ORIGINS[name]
    dlat, dlon = NUSCENES_DRIFT_DEG[name]
    lat, lon = np.array([lat0, lat0 + 0.003]), np.array([lon0, lon0 - 0.002])
    got = a.project(lon, lat)
    e, n, _ = pymap3d.geodetic2enu(lat + dlat, lon + dlon, 0.0, lat0, lon0, 0.0)
    np.testing.assert_allclose(got, np.stack([e, n], -1), atol=1e-6)
    # The drift moves the origin itself by metres, as the authors tuned it.
    assert 0.5 < np.hypot(*got[0]) < 15


@pytest.mark.parametrize("city", list(AV2_ORIGINS))
def test_av2_city_frame_is_utm_minus_origin(city):
    a = resolve_origin(city.lower())
    lat0, lon0 = AV2_ORIGINS[city]
    lon1, lat1 = lon0 + 0.01, lat0 + 0.005
    origin, xy = a.project(np.array([lon0, lon1]), np.array([lat0, lat1]))
    np.testing.assert_allclose(origin, [0.0, 0.0], atol=1e-6)
    # UTM is conformal with scale ~1 near the central meridian: distances match the geodesic ones.
    _, _, dist = Geod(ellps="WGS84").inv(lon0, lat0, lon1, lat1)
    assert abs(np.hypot(*xy) / dist - 1) < 2e-3
    assert xy[0] > 0 and xy[1] > 0


def test_latlon_string_tuple_and_offset():
    a = resolve_origin(" 60.17 , 24.94 ")
    b = resolve_origin((60.17, 24.94), offset_m=(3.0, -2.0))
    assert (a.lat0, a.lon0) == (60.17, 24.94)
    lon, lat = np.array([24.94, 24.93]), np.array([60.17, 60.165])
    np.testing.assert_allclose(a.project(lon, lat)[0], [0, 0], atol=1e-9)
    np.testing.assert_allclose(b.project(lon, lat) - a.project(lon, lat), [[3, -2], [3, -2]], atol=1e-9)
    assert resolve_origin(b) is b


@pytest.mark.parametrize("name", ["boston-seaport", "PIT", "1.0,2.0"])
def test_unproject_inverts_project(name):
    a = resolve_origin(name).with_offset((10.0, 5.0))
    xy = np.array([[120.0, -340.0], [-800.0, 2500.0]])
    np.testing.assert_allclose(a.project(*a.unproject(xy).T), xy, atol=1e-6)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(InputError) as err:
        resolve_origin("boston")
    msg = str(err.value)
    assert "'boston'" in msg and all(k in msg for k in KNOWN_ORIGINS)


@pytest.mark.parametrize("bad", ["91,0", "0,181", "nan,0", "1;2", (1.0,), ("a", "b")])
def test_invalid_origins(bad):
    with pytest.raises(InputError):
        resolve_origin(bad)


def test_alignment_rejects_non_finite_offset():
    with pytest.raises(InputError, match="offset"):
        Alignment("x", 1.0, 2.0, offset_m=(math.inf, 0.0))
