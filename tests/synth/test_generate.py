"""Reproducibility, bad input and interrupted runs of dataset generation and the ``holo synth`` CLI."""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np
import osmium
import pytest

from conftest import SMALL_CITY, small_config
from holo.cli.main import main
from holo.errors import InputError
from holo.synth import generate as gen_mod
from holo.synth.generate import SynthConfig, generate
from holo.synth.sources import procedural
from holo.synth.trajectory import DriveConfig


def _tree(root) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _tiny(seed: int) -> SynthConfig:
    return small_config(scenes=1, seed=seed, resolution=(96, 54), drive=DriveConfig(duration_s=2.0))


@pytest.fixture(scope="module")
def city():
    return procedural(11, SMALL_CITY)


def test_same_seed_same_bytes_different_seed_different_scenes(tmp_path, city):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for out, seed in ((a, 1), (b, 1), (c, 2)):
        generate(out, city.world, city.origin, city.location, _tiny(seed), progress=False)
    ta, tb, tc = _tree(a), _tree(b), _tree(c)
    assert ta == tb
    poses = [json.loads((d / "v1.0-holo" / "ego_pose.json").read_text()) for d in (a, c)]
    xa = np.array([p["translation"] for p in poses[0]])
    xc = np.array([p["translation"] for p in poses[1]])
    assert not np.allclose(xa, xc)
    assert ta.keys() != tc.keys()


def test_existing_output_is_refused_unless_overwrite(tmp_path, city):
    out = tmp_path / "ds"
    out.mkdir()
    generate(out, city.world, city.origin, city.location, _tiny(1), overwrite=True, progress=False)  # empty
    (out / "keep.txt").write_text("x")
    with pytest.raises(InputError, match="already exists"):
        generate(out, city.world, city.origin, city.location, _tiny(1), progress=False)
    assert (out / "keep.txt").exists()
    generate(out, city.world, city.origin, city.location, _tiny(1), overwrite=True, progress=False)
    assert not (out / "keep.txt").exists() and (out / "holo" / "meta.json").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_overwrite_replaces_only_a_holo_dataset(tmp_path, city):
    precious = tmp_path / "photos"
    precious.mkdir()
    (precious / "a.jpg").write_bytes(b"x")
    with pytest.raises(InputError, match=r"photos is not a holo dataset \(no holo/meta.json\)"):
        generate(precious, city.world, city.origin, city.location, _tiny(1), overwrite=True, progress=False)
    assert (precious / "a.jpg").read_bytes() == b"x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photos"]


def test_a_folder_made_at_the_output_during_the_run_is_kept(tmp_path, city):
    from holo.synth.nuscenes_writer import staged_directory

    out = tmp_path / "ds"
    with pytest.raises(InputError, match=r"ds \(made while this run rendered; nothing was written\) already"):
        with staged_directory(out, overwrite=False) as stage:
            (stage / "x").write_text("rendered")
            out.mkdir()
            (out / "mine.txt").write_text("user")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
    # --overwrite replaces a dataset, not what a user put there while the run rendered.
    other = tmp_path / "other"
    with pytest.raises(InputError, match=r"other .made while this run rendered.*not a holo dataset"):
        with staged_directory(other, overwrite=True):
            other.mkdir()
            (other / "mine.txt").write_text("user")
    assert [p.name for p in other.iterdir()] == ["mine.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "other"]


def test_two_runs_into_one_output_the_second_is_refused(tmp_path, city):
    from holo.synth.nuscenes_writer import staged_directory

    out = tmp_path / "ds"
    with staged_directory(out, overwrite=False):
        with pytest.raises(InputError, match=r"another holo synth is writing .*ds \(lock .*\.ds\.lock\)"):
            generate(out, city.world, city.origin, city.location, _tiny(1), progress=False)
    assert not out.exists() or not any(out.iterdir())
    assert not (tmp_path / ".ds.lock").exists()  # the lock file goes with the run


def test_a_symbolic_link_as_output_is_refused_and_left_alone(tmp_path, city):
    real = tmp_path / "real"
    generate(real, city.world, city.origin, city.location, _tiny(1), progress=False)
    before = _tree(real)
    link = tmp_path / "link"
    link.symlink_to(real)
    with pytest.raises(InputError, match=r"link is a symbolic link \(to .*real\): give the folder itself"):
        generate(link, city.world, city.origin, city.location, _tiny(2), overwrite=True, progress=False)
    assert link.is_symlink() and _tree(real) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]


def test_the_disk_estimate_bounds_what_a_run_writes_and_a_full_disk_is_refused_first(
    tmp_path, city, monkeypatch, capsys
):
    import shutil
    from collections import namedtuple

    from holo.log import setup

    setup()  # as holo's command line does: the estimate is a message on stderr
    out = tmp_path / "ds"
    cfg = _tiny(1)
    generate(out, city.world, city.origin, city.location, cfg, progress=True)
    assert "holo synth: 1 scenes, about" in capsys.readouterr().err
    images = sum(p.stat().st_size for p in (out / "samples").rglob("*.jpg"))
    need = gen_mod.estimated_bytes(cfg, 6)
    assert images <= need < 4 * images  # an upper estimate, and not a wild one
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 10**9, need // 2))
    with pytest.raises(InputError, match=r"1 scenes need about [0-9.]+ MB of images, .* has [0-9.]+ MB free"):
        generate(tmp_path / "full", city.world, city.origin, city.location, cfg, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]  # refused before anything was made


def test_current_directory_as_output_is_refused(tmp_path, city, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for out in (".", tmp_path, tmp_path.parent):
        with pytest.raises(InputError, match="current directory"):
            generate(out, city.world, city.origin, city.location, _tiny(1), overwrite=True, progress=False)
    assert list(tmp_path.iterdir()) == []


def test_staging_folders_of_killed_runs_are_removed(tmp_path, city):
    import subprocess
    import sys

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    pid = int(dead.stdout)
    for name in (f".ds.partial-{pid}", f".ds.old-{pid}"):
        (tmp_path / name / "samples").mkdir(parents=True)
    alive = tmp_path / f".ds.partial-{os.getppid()}"  # a running process's stage is left alone
    alive.mkdir()
    generate(tmp_path / "ds", city.world, city.origin, city.location, _tiny(1), progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["ds", alive.name])


def test_a_failed_final_rename_leaves_no_partial_folder(tmp_path, city, monkeypatch):
    from holo.synth import nuscenes_writer

    out = tmp_path / "ds"
    generate(out, city.world, city.origin, city.location, _tiny(1), progress=False)
    before = _tree(out)
    real = os.replace

    def refuse(src, dst):
        if ".partial-" in str(src):
            raise PermissionError(13, "Permission denied")
        return real(src, dst)

    monkeypatch.setattr(nuscenes_writer.os, "replace", refuse)
    with pytest.raises(InputError, match=r"cannot write the dataset to .*ds: Permission denied"):
        generate(out, city.world, city.origin, city.location, _tiny(2), overwrite=True, progress=False)
    assert _tree(out) == before  # the previous dataset is back in place
    assert [p.name for p in tmp_path.iterdir()] == ["ds"]


def test_ctrl_c_in_the_cli_is_one_line_and_exit_130(tmp_path, monkeypatch, capsys):
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(gen_mod, "generate", interrupt)
    assert main(["synth", "--procedural", "--out", str(tmp_path / "x"), "--no-progress"]) == 130
    assert capsys.readouterr().err.strip() == "holo synth: interrupted"


def test_interrupted_run_leaves_no_dataset(tmp_path, city, monkeypatch):
    calls = {"n": 0}
    real = gen_mod.Renderer.render

    def flaky(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(gen_mod.Renderer, "render", flaky)
    out = tmp_path / "ds"
    with pytest.raises(KeyboardInterrupt):
        generate(out, city.world, city.origin, city.location, _tiny(1), progress=False)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []
    # An interrupted --overwrite keeps the previous dataset untouched.
    monkeypatch.setattr(gen_mod.Renderer, "render", real)
    generate(out, city.world, city.origin, city.location, _tiny(1), progress=False)
    before = _tree(out)
    calls["n"] = 0
    monkeypatch.setattr(gen_mod.Renderer, "render", flaky)
    with pytest.raises(KeyboardInterrupt):
        generate(out, city.world, city.origin, city.location, _tiny(2), overwrite=True, progress=False)
    assert _tree(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["ds"]


@pytest.mark.parametrize("size", [(0, 90), (160, -1)])
def test_non_positive_image_size_is_refused(size):
    with pytest.raises(InputError, match="image size"):
        SynthConfig(resolution=size)


def test_cli_rejects_bad_image_size(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["synth", "--procedural", "--out", str(tmp_path / "x"), "--image-size", "0x90"])
    assert e.value.code == 2
    assert "image size '0x90' must be positive" in capsys.readouterr().err


def test_cli_refuses_existing_output(tmp_path, capsys):
    assert main(["synth", "--procedural", "--out", str(tmp_path)]) == 1
    assert "already exists" in capsys.readouterr().err


def _write_osm(path, with_road: bool) -> None:
    with osmium.SimpleWriter(str(path)) as w:
        pts = [(24.9400, 60.1700), (24.9410, 60.1700), (24.9410, 60.1705), (24.9400, 60.1705)]
        for i, (lon, lat) in enumerate(pts, start=1):
            w.add_node(osmium.osm.mutable.Node(id=i, location=(lon, lat), version=1))
        w.add_way(osmium.osm.mutable.Way(id=1, nodes=[1, 2, 3, 4, 1], tags={"building": "yes"}, version=1))
        w.add_way(osmium.osm.mutable.Way(id=2, nodes=[1, 2], tags={"highway": "footway"}, version=1))
        if with_road:
            w.add_way(osmium.osm.mutable.Way(id=3, nodes=[2, 3], tags={"highway": "residential"}, version=1))


def test_cli_osm_without_drivable_roads(tmp_path, capsys):
    osm = tmp_path / "paths.osm"
    _write_osm(osm, with_road=False)
    out = tmp_path / "ds"
    assert main(["synth", "--osm", str(osm), "--out", str(out), "--scenes", "1", "--no-progress"]) == 1
    assert "no drivable roads" in capsys.readouterr().err
    assert not out.exists()


def test_cli_procedural_end_to_end(tmp_path, capsys):
    out = tmp_path / "ds"
    code = main(
        [
            "synth",
            "--procedural",
            "--out",
            str(out),
            "--scenes",
            "1",
            "--seed",
            "4",
            "--image-size",
            "64x36",
            "--duration",
            "1",
            "--traffic",
            "1",
            "--no-progress",
        ]
    )
    assert code == 0
    meta = json.loads((out / "holo" / "meta.json").read_text())
    assert meta["seed"] == 4 and meta["settings"]["resolution"] == [64, 36]
    assert len(list((out / "samples" / "CAM_FRONT").glob("*.jpg"))) == 3


@pytest.mark.slow
def test_sigterm_leaves_no_dataset(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "ds"
    cmd = [
        sys.executable,
        "-m",
        "holo.cli.main",
        "synth",
        "--procedural",
        "--out",
        str(out),
        "--scenes",
        "3",
        "--image-size",
        "320x180",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not any(p.name.startswith(".ds.partial") for p in tmp_path.iterdir()):
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    assert list(tmp_path.iterdir()) == []


def test_val_area_keeps_train_and_val_drives_apart(tmp_path):
    src = procedural(4, SMALL_CITY)
    cfg = small_config(
        scenes=3, seed=2, resolution=(96, 54), traffic_per_scene=0, val_area=0.4, area_gap_m=40.0
    )
    areas = gen_mod.split_areas(src.world, cfg)
    assert areas["val"].bounds[1] - areas["train"].bounds[3] == pytest.approx(40.0)
    root = generate(tmp_path / "ds", src.world, src.origin, src.location, cfg, progress=False)
    meta = json.loads((root / "holo" / "meta.json").read_text())
    assert meta["areas"]["val"] == pytest.approx(list(areas["val"].bounds))
    splits = json.loads((root / "holo" / "splits.json").read_text())
    tables = {
        n: json.loads((root / cfg.version / f"{n}.json").read_text())
        for n in ("scene", "sample", "sample_data", "ego_pose")
    }
    scene_of = {
        s["token"]: next(c["name"] for c in tables["scene"] if c["token"] == s["scene_token"])
        for s in tables["sample"]
    }
    ego = {e["token"]: e["translation"] for e in tables["ego_pose"]}
    ys = {"train": [], "val": []}
    for sd in tables["sample_data"]:
        split = "val" if scene_of[sd["sample_token"]] in splits["val"] else "train"
        ys[split].append(ego[sd["ego_pose_token"]][1])
    assert max(ys["train"]) <= areas["train"].bounds[3] and min(ys["val"]) >= areas["val"].bounds[1]


def test_val_area_that_leaves_no_room_is_refused():
    src = procedural(4, SMALL_CITY)
    with pytest.raises(InputError, match="gap"):
        gen_mod.split_areas(src.world, small_config(val_area=0.5, area_gap_m=10_000.0))
    with pytest.raises(InputError, match="validation area"):
        small_config(val_area=1.0)


def test_validation_scene_count():
    assert gen_mod.val_scenes(small_config(scenes=4)) == 1
    assert gen_mod.val_scenes(small_config(scenes=1)) == 0
    assert gen_mod.val_scenes(small_config(scenes=2, val_fraction=1.0)) == 2
    with pytest.raises(InputError, match="validation fraction"):
        small_config(val_fraction=1.5)
