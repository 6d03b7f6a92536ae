import math
from pathlib import Path

import pytest
from omegaconf import DictConfig, ListConfig, OmegaConf

from holo.config import apply_overrides, from_container, grids, load_config, schema, yaml_chain
from holo.errors import InputError
from holo.models.class_model import DEFAULT_ROAD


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
    # the right name in the wrong section: every key with that name, not the nearest spelling
    with pytest.raises(InputError, match=r"unknown config key 'train\.seed'; did you mean 'seed'\?"):
        load_config(cfg_file, ["train.seed=1"])
    with pytest.raises(InputError, match=r"did you mean 'grid\.bev\.mpp' or 'grid\.map\.mpp'\?"):
        load_config(cfg_file, ["data.mpp=1"])
    with pytest.raises(InputError, match="key=value"):
        apply_overrides(load_config(cfg_file), ["train.lr"])
    with pytest.raises(InputError, match="does not exist"):
        load_config(cfg_file.parent / "nope.yaml")


CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _leaves(cfg: DictConfig, prefix: str = ""):
    for k, v in cfg.items_ex(resolve=False):
        if isinstance(v, DictConfig) and len(v):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


@pytest.mark.parametrize("path", sorted(CONFIGS.rglob("*.yaml")), ids=lambda p: str(p.relative_to(CONFIGS)))
def test_configs_state_only_deltas(path):
    """Each default is stated once, in the schema: a YAML sets only values its bases do not already give
    (naming the dataset is allowed for the reader)."""
    chain = yaml_chain(path)
    base = schema()
    for _, raw in chain[:-1]:
        base = OmegaConf.merge(base, raw)
    restated = []
    for key, value in _leaves(chain[-1][1]):
        was = OmegaConf.select(base, key)
        plain = OmegaConf.to_container(value) if isinstance(value, (DictConfig, ListConfig)) else value
        was = OmegaConf.to_container(was) if isinstance(was, (DictConfig, ListConfig)) else was
        if plain == was and key != "data.dataset":
            restated.append(key)
    assert not restated, f"{path.name} restates its base: {restated}"


def test_schema_defaults_are_the_paper_recipe():
    """Known values of HOLO-paper.tex Sec. 4.2 and the authors' public config (facts.md)."""
    c = schema()
    assert (c.grid.bev.mpp, c.grid.map.mpp, c.grid.bev.height_m, c.grid.map.height_m) == (0.25, 0.5, 64, 128)
    assert list(c.data.image_size) == [128, 352] and c.data.n_cameras == 6
    assert (c.data.noise_m, c.data.noise_deg) == (30.0, 30.0)
    assert list(c.model.lift.depth) == [4.0, 27.0, 1.0] and c.model.estimator.iterations == 6
    assert (c.loss.lambda_sem, c.loss.lambda_trans, c.loss.lambda_ori, c.loss.gamma) == (1000, 1, 10, 0.85)
    assert (c.train.batch_size, c.train.steps, c.train.lr, c.train.weight_decay) == (16, 180000, 3.5e-4, 5e-4)
    assert c.loss.lambda_corner == 0.0 and c.train.cycle_momentum is False


def test_values_follow_the_prior_range_until_saved(cfg_file):
    cfg = load_config(cfg_file, ["data.noise_m=40", "data.noise_deg=10"])
    assert cfg.model.estimator.translation_scale_m == 40.0
    assert cfg.model.estimator.yaw_scale_rad == pytest.approx(math.radians(10))
    saved = from_container(OmegaConf.to_container(cfg, resolve=True), "a checkpoint")
    saved.data.noise_m = 5.0  # evaluated at another prior range: the model keeps its trained units
    assert saved.model.estimator.translation_scale_m == 40.0


def test_wrong_types_and_unknown_keys_name_the_file_and_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("model:\n  estimator: {iterations: many}\n")
    with pytest.raises(InputError, match=r"bad\.yaml: config key 'model\.estimator\.iterations'"):
        load_config(bad)
    bad.write_text("data:\n  noise_deg: 30\n  nois_m: 3\n")
    with pytest.raises(
        InputError, match=r"bad\.yaml: unknown config key 'data\.nois_m'; did you mean 'data\.noise_m'"
    ):
        load_config(bad)
    with pytest.raises(InputError, match=r"override 'train\.steps=1\.5'"):
        load_config(CONFIGS / "holo_nuscenes.yaml", ["train.steps=1.5"])
    bad.write_text("- a list\n")
    with pytest.raises(InputError, match="mapping"):
        load_config(bad)
    bad.write_text("defaults: [bad.yaml]\n")
    with pytest.raises(InputError, match="cycle"):
        load_config(bad)


def test_stored_configs_get_the_defaults_they_predate():
    old = {"model": {"name": "holo", "feature_dim": 32}, "train": {"steps": 5}}  # no coarse section yet
    cfg = from_container(old, "checkpoint old.ckpt")
    assert cfg.model.feature_dim == 32 and cfg.model.coarse.enabled is False
    assert list(cfg.model.coarse.road.bands_m) == list(DEFAULT_ROAD.bands_m)
    with pytest.raises(InputError, match=r"checkpoint new\.ckpt: unknown config key 'model\.flux'"):
        from_container({"model": {"flux": 1}}, "checkpoint new.ckpt")


def test_map_classes_set_the_model_channels_and_are_checked():
    from holo.config import map_classes

    cfg = apply_overrides(schema(), ["map.classes=[road,building,tree,pole]"])
    assert map_classes(cfg) == ("road", "building", "tree", "pole") and cfg.model.n_classes == 4
    assert map_classes(schema()) == ("road", "building") and schema().model.n_classes == 2
    for classes, message in (
        ("[building,road]", "must start with road, building"),
        ("[road,building,tree,tree]", "each class once"),
        ("[road,building,lamp]", r"unknown classes \['lamp'\]"),
    ):
        with pytest.raises(InputError, match=message):
            map_classes(apply_overrides(schema(), [f"map.classes={classes}"]))
    with pytest.raises(InputError, match=r"model\.n_classes is 3 but map\.classes names 2"):
        map_classes(apply_overrides(schema(), ["model.n_classes=3"]))
