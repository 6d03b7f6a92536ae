"""``holo osm fetch`` against a local HTTP server that answers like Overpass with the real Helsinki
extract (as OSM XML), including server errors, a slow reply and a truncated body."""

from __future__ import annotations

import threading
import time
import urllib.parse
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import osmium
import pytest

from holo.assets import helsinki_osm
from holo.cli.main import main
from holo.errors import InputError
from holo.osm import read_osm
from holo.osm.fetch import BBox, fetch_osm, known_area, overpass_query


@pytest.fixture(scope="module")
def helsinki_xml(tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("xml") / "helsinki.osm"
    writer = osmium.SimpleWriter(str(path))

    class Copy(osmium.SimpleHandler):
        def node(self, n):
            writer.add_node(n)

        def way(self, w):
            writer.add_way(w)

        def relation(self, r):
            writer.add_relation(r)

    Copy().apply_file(str(helsinki_osm()))
    writer.close()
    return path.read_bytes()


class Overpass:
    """A local server replaying a script of replies: 'ok', 'slow', 'truncated', or an HTTP status."""

    def __init__(self, body: bytes) -> None:
        self.body, self.script, self.queries = body, [], []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_POST(self):
                form = urllib.parse.parse_qs(self.rfile.read(int(self.headers["Content-Length"])).decode())
                server.queries.append(form["data"][0])
                mode = server.script.pop(0) if server.script else "ok"
                if isinstance(mode, int):
                    self.send_response(mode)
                    self.end_headers()
                    return
                if mode == "slow":
                    time.sleep(1.5)
                self.send_response(200)
                self.send_header("Content-Type", "application/osm3s+xml")
                self.send_header("Content-Length", str(len(server.body)))
                self.end_headers()
                data = server.body[: len(server.body) // 3] if mode == "truncated" else server.body
                try:
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up on a slow reply

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_port}/api/interpreter"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def overpass(helsinki_xml):
    server = Overpass(helsinki_xml)
    yield server
    server.close()


BOX = BBox(60.16, 24.93, 60.175, 24.95)


def test_the_query_asks_for_holos_roads_and_buildings():
    q = overpass_query(BOX, 60)
    assert q.startswith("[out:xml][timeout:60];") and '"highway"~"^(trunk|trunk_link|primary' in q
    assert 'way["building"](60.1600000,24.9300000,60.1750000,24.9500000)' in q and "(._;>;);out body;" in q


def test_fetch_survives_a_server_error_a_slow_and_a_truncated_reply(overpass, helsinki_xml, tmp_path):
    overpass.script = [503, "slow", "truncated", "ok"]
    waits, lines = [], []
    out = fetch_osm(
        BOX,
        tmp_path / "h.osm",
        url=overpass.url,
        timeout_s=0.5,
        retries=3,
        sleep=waits.append,
        log=lines.append,
    )
    assert out.read_bytes() == helsinki_xml and waits == [5.0, 10.0, 20.0]
    assert "HTTP 503" in lines[0] and "timed out" in lines[1].lower() and "truncated reply" in lines[2]
    osm = read_osm(out, "60.1699,24.9384", progress=False)  # the written file is a usable extract
    assert len(osm.roads) > 500 and len(osm.buildings) > 300
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.osm"]


def test_failures_are_one_line_and_leave_nothing(overpass, tmp_path, capsys):
    out = tmp_path / "h.osm"
    overpass.script = ["truncated", "truncated"]
    with pytest.raises(InputError, match=r"giving up after 2 attempts: truncated reply"):
        fetch_osm(BOX, out, url=overpass.url, retries=1, sleep=lambda s: None, log=lambda m: None)
    overpass.script = [400]
    with pytest.raises(InputError, match="HTTP 400"):  # a bad query is not retried
        fetch_osm(BOX, out, url=overpass.url, retries=3, sleep=lambda s: None, log=lambda m: None)
    with pytest.raises(InputError, match="over the size limit"):
        fetch_osm(BOX, out, url=overpass.url, max_bytes=1000)
    with pytest.raises(InputError, match="more than the 100 km² allowed"):
        fetch_osm(BBox(60.0, 24.0, 61.0, 25.0), out, url=overpass.url)
    assert list(tmp_path.iterdir()) == []
    overpass.script = [503]
    assert (
        main(
            [
                "osm",
                "fetch",
                "--bbox",
                "60.16,24.93,60.175,24.95",
                "--out",
                str(out),
                "--url",
                overpass.url,
                "--retries",
                "0",
            ]
        )
        == 1
    )
    assert (
        capsys.readouterr().err.strip().endswith("giving up after 1 attempts: HTTP 503 Service Unavailable")
    )
    assert (
        main(["osm", "fetch", "--bbox", "60.16,24.93,60.175,24.95", "--out", str(out), "--url", overpass.url])
        == 0
    )
    assert out.stat().st_size > 1_000_000 and "wrote" in capsys.readouterr().err


def test_known_areas_hold_the_nuscenes_maps():
    box = known_area("boston-seaport")
    # 2979.5 m east x 2118.1 m north from the reference origin, plus 200 m all round.
    assert box.south < 42.336849169438615 < box.north and box.west < -71.05785369873047 < box.east
    assert box.area_km2() == pytest.approx((2979.5 + 400) * (2118.1 + 400) / 1e6, rel=0.01)
    with pytest.raises(InputError, match="unknown location 'boston'"):
        known_area("boston")
    with pytest.raises(InputError, match="S < N"):
        BBox.parse("60.2,24.9,60.1,25.0")


def test_an_argoverse_city_area_comes_from_its_logs(av2_root, overpass, tmp_path, capsys):
    """--location PIT --av2-root DIR: the box holds every ego pose of the root's Pittsburgh logs, 200 m out."""
    import numpy as np

    from holo.data.av2 import POSES_FILE, AV2Adapter, read_table
    from holo.osm.align import resolve_origin

    adapter = AV2Adapter(av2_root)
    box = adapter.city_area("PIT")
    xy = np.concatenate(
        [
            np.stack([(t := read_table(p / POSES_FILE, ("tx_m", "ty_m")))["tx_m"], t["ty_m"]], -1)
            for p in adapter.split_logs("all")
        ]
    )
    lon, lat = resolve_origin("PIT").unproject(xy).T
    assert (
        (box.south < lat).all()
        and (lat < box.north).all()
        and (box.west < lon).all()
        and (lon < box.east).all()
    )
    metres_per_deg = 6_378_137.0 * np.pi / 180
    assert (box.north - lat.max()) * metres_per_deg == pytest.approx(200.0, abs=5.0)
    assert (lat.min() - box.south) * metres_per_deg == pytest.approx(200.0, abs=5.0)
    with pytest.raises(InputError, match="has no logs in 'MIA'"):
        adapter.city_area("MIA")

    out = tmp_path / "pit.osm"
    args = ["osm", "fetch", "--location", "pit", "--out", str(out), "--url", overpass.url]
    assert main([*args, "--av2-root", str(av2_root)]) == 0
    assert f"{box.south:.5f},{box.west:.5f}" in capsys.readouterr().err and out.stat().st_size > 1_000_000
    query = overpass.queries[-1]
    assert f"({box.south:.7f},{box.west:.7f},{box.north:.7f},{box.east:.7f})" in query
    assert main(args) == 1
    assert "pass --av2-root DIR" in capsys.readouterr().err
