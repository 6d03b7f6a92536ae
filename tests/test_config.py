import pytest

from holo.config import apply_overrides, grids, load_config
from holo.errors import InputError


@pytest.fixture
def cfg_file(tmp_path):
    (tmp_path / "base.yaml").write_text(
        "grid:\n  bev: {height_m: 64, width_m: 64, mpp: 0.25}\n  map: {height_m: 128, width_m: 128, mpp: 0.5}\n"
        "train: {lr: 0.00035, batch_size: 16}\n"
    )
    (tmp_path / "exp.yaml").write_text("defaults: [base.yaml]\ntrain: {batch_size: 4}\n")
    return tmp_path / "exp.yaml"


def test_load_with_defaults_and_overrides(cfg_file):
    cfg = load_config(cfg_file, ["grid.bev.mpp=0.5", "train.lr=1e-3"])
    assert cfg.train.batch_size == 4
    assert cfg.train.lr == pytest.approx(1e-3)
    bev, tile = grids(cfg)
    assert (bev.height, bev.mpp, tile.height) == (128, 0.5, 256)


def test_unknown_override_suggests_nearest(cfg_file):
    with pytest.raises(
        InputError, match=r"unknown config key 'train\.bach_size'; did you mean 'train\.batch_size'"
    ):
        load_config(cfg_file, ["train.bach_size=8"])
    with pytest.raises(InputError, match="key=value"):
        apply_overrides(load_config(cfg_file), ["train.lr"])
    with pytest.raises(InputError, match="does not exist"):
        load_config(cfg_file.parent / "nope.yaml")
