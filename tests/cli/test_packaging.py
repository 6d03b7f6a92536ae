"""holo as a user installs it: a wheel with its packaged files, the optional ``synth`` extra."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from holo.assets import helsinki_osm, shipped_checkpoint
from holo.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
OPTIONAL = ("trimesh", "embreex", "networkx", "holo.synth", "nuscenes")


def test_core_imports_do_not_load_the_renderer():
    """`import holo`, the API and the CLI parser (`holo --help`) work without the `synth` and `nuscenes` extras."""
    code = (
        "import sys, holo, holo.api, holo.assets, holo.cli.main\n"
        "holo.cli.main.build_parser()\n"
        f"print(sorted(m for m in {OPTIONAL!r} if m in sys.modules))\n"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("command", ["synth", "demo"])
def test_rendering_without_the_synth_extra_is_one_line(command, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "embreex", None)  # `import embreex` now raises ImportError
    argv = {
        "synth": ["synth", "--osm", str(helsinki_osm()), "--out", str(tmp_path / "ds")],
        "demo": ["demo", "--data", str(tmp_path / "ds"), "--out", str(tmp_path / "out")],
    }[command]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "embreex" in err and "pip install 'holo[synth]'" in err
    assert not (tmp_path / "ds").exists()


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    """Size and mtime of every file under ``root`` outside __pycache__."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in root.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    }


@pytest.mark.slow
def test_demo_runs_from_an_installed_wheel(tmp_path):
    """Build the wheel offline, install it with --target, run `holo demo` from another directory."""
    import shutil

    proj = tmp_path / "proj"  # a copy, so the build writes no build/ or egg-info into the checkout
    proj.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, proj / name)
    shutil.copytree(ROOT / "src", proj / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONDONTWRITEBYTECODE")
    }
    env |= {"PIP_NO_INDEX": "1", "PIP_DISABLE_PIP_VERSION_CHECK": "1", "OMP_NUM_THREADS": "1"}
    pip = [sys.executable, "-m", "pip", "-q"]
    wheels = tmp_path / "wheels"
    subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(proj)],
        env=env,
        check=True,
    )
    (wheel,) = wheels.glob("holo-*.whl")
    with zipfile.ZipFile(wheel) as z:
        sizes = {i.filename: i.file_size for i in z.infolist()}
    assert sizes["holo/assets/holo_synth_helsinki.ckpt"] == shipped_checkpoint().stat().st_size
    assert sizes["holo/assets/helsinki.osm.pbf"] == helsinki_osm().stat().st_size
    site = tmp_path / "site"
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], env=env, check=True)
    before = _tree(site)

    cwd = tmp_path / "elsewhere"
    cwd.mkdir()
    env["PYTHONPATH"] = str(site)
    where = subprocess.run(
        [sys.executable, "-c", "import holo.assets; print(holo.assets.shipped_checkpoint())"],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert Path(where.stdout.strip()).is_relative_to(site)  # the installed copy, not src/
    demo = ["demo", "--scenes", "1", "--duration", "2", "--limit", "3", "--figures", "1"]
    run = subprocess.run(
        [sys.executable, "-m", "holo.cli.main", *demo], cwd=cwd, env=env, capture_output=True, text=True
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    assert f"model: {site}" in run.stderr and "shipped model (camera BEV" in run.stdout
    assert (cwd / "holo-demo" / "outputs" / "metrics.json").is_file()
    assert (cwd / "holo-demo" / "outputs" / "localization_000.png").is_file()
    assert (cwd / "holo-demo" / "data" / "holo" / "demo.json").is_file()
    assert _tree(site) == before  # nothing written into the installed package
