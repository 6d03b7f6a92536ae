"""Session fixtures: a synthetic dataset and checkpoints made inside the tests (nothing is downloaded)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from holo_testing import CONFIGS, save_checkpoint


def _offline_imagenet_b0() -> None:
    """The paper configs start EfficientNet-B0 from its ImageNet release (``weights: imagenet``), which
    a test must not download: torch's hub cache (TORCH_HOME, inherited by subprocesses) holds a file of
    that name with B0's shapes, random values, made once per test run."""
    import tempfile

    import efficientnet_pytorch.utils
    import torch
    from efficientnet_pytorch import EfficientNet

    home = Path(tempfile.mkdtemp(prefix="holo-torch-home-"))
    name = Path(efficientnet_pytorch.utils.url_map["efficientnet-b0"]).name
    (home / "hub" / "checkpoints").mkdir(parents=True)
    with torch.random.fork_rng():  # the tests' random state stays what it was without this file
        torch.manual_seed(0)
        torch.save(
            EfficientNet.from_name("efficientnet-b0").state_dict(), home / "hub" / "checkpoints" / name
        )
    os.environ["TORCH_HOME"] = str(home)


def pytest_configure(config: pytest.Config) -> None:
    _offline_imagenet_b0()
    # `make test` runs one pytest-xdist worker per core: a worker's torch keeps to one thread, or the
    # workers' thread pools would oversubscribe the cores.
    if os.environ.get("PYTEST_XDIST_WORKER"):
        import torch

        torch.set_num_threads(1)


@pytest.fixture
def oracle_checkpoint(tmp_path):
    from holo.config import load_config

    cfg = load_config(CONFIGS / "holo_synth_oracle.yaml")
    return save_checkpoint(cfg, tmp_path / "oracle.ckpt"), cfg


@pytest.fixture(scope="session")
def synth_root(tmp_path_factory) -> Path:
    """A tiny synthetic nuScenes-format dataset (procedural city, 3 short scenes, 160x90 images)."""
    from holo.synth.generate import SynthConfig, generate
    from holo.synth.procedural import ProceduralConfig
    from holo.synth.sources import procedural
    from holo.synth.trajectory import DriveConfig

    src = procedural(3, ProceduralConfig(blocks=(3, 3)))
    cfg = SynthConfig(
        scenes=3, seed=0, resolution=(160, 90), drive=DriveConfig(duration_s=4.0), val_fraction=0.34
    )
    out = tmp_path_factory.mktemp("synth") / "root"
    return generate(out, src.world, src.origin, src.location, cfg, world_info=src.info, progress=False)


@pytest.fixture(scope="session")
def camera_checkpoint(synth_root, tmp_path_factory):
    """A freshly initialised camera model (configs/holo_synth_cpu.yaml) pointed at the synthetic data."""
    from holo_testing import synth_config

    cfg = synth_config(synth_root)
    return save_checkpoint(cfg, tmp_path_factory.mktemp("ckpt") / "camera.ckpt"), cfg


@pytest.fixture(scope="session")
def av2_synth(tmp_path_factory):
    """A tiny synthetic Argoverse 2 sensor-dataset root (``holo synth --format av2``: procedural city in
    Pittsburgh's frame, 2 logs of 2.5 s at 2 Hz, 128x96 ring images, an error-free SD map), with the world
    and the drives the writer was given: ``(root, world, drives)``."""
    from holo.synth import av2_writer
    from holo.synth.av2_writer import AV2Layout
    from holo.synth.generate import SynthConfig, generate
    from holo.synth.procedural import ProceduralConfig
    from holo.synth.sdmap import TRUE_WORLD
    from holo.synth.sources import procedural
    from holo.synth.trajectory import DriveConfig

    src = procedural(3, ProceduralConfig(blocks=(3, 3)))
    cfg = SynthConfig(
        scenes=2,
        seed=0,
        resolution=(128, 96),
        drive=DriveConfig(duration_s=2.5),
        val_fraction=0.5,
        traffic_per_scene=1,
        error_model=TRUE_WORLD,
    )
    drives = []
    write = av2_writer.write_av2

    def recording(out, world, drv, *args, **kwargs):
        drives.extend(drv)
        return write(out, world, drv, *args, **kwargs)

    out = tmp_path_factory.mktemp("av2") / "root"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(av2_writer, "write_av2", recording)
        generate(out, src.world, src.origin, src.location, cfg, progress=False, av2=AV2Layout("PIT"))
    return out, src.world, drives


@pytest.fixture(scope="session")
def av2_root(av2_synth) -> Path:
    return av2_synth[0]


@pytest.fixture
def two_torch_threads():
    """Learning tests whose fit depends on the order of float reductions run with two torch threads,
    whatever runs them (a pytest-xdist worker keeps to one)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(threads)
