"""data.extra_train_roots: training splits of several dataroots read as one training set."""

import json
import shutil

import pytest
import torch
from omegaconf import OmegaConf

from holo.data.datamodule import HoloDataModule, TrainingSet, _check_training_area
from holo.errors import InputError
from holo_testing import synth_config


def _module(root, extra):
    cfg = synth_config(root)
    OmegaConf.update(cfg, "data.extra_train_roots", [str(p) for p in extra])
    dm = HoloDataModule(cfg)
    dm.setup("fit")
    return dm


def test_extra_roots_join_the_training_split_with_priors_of_their_own(synth_root, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(synth_root, copy, ignore=shutil.ignore_patterns("cache"))
    alone = _module(synth_root, [])
    both = _module(synth_root, [copy])
    assert isinstance(both.train_set, TrainingSet)
    n = len(alone.train_set)
    assert len(both.train_set) == 2 * n and len(both.val_set) == len(alone.val_set)
    assert [f.token for f in both.train_set.datasets[1].frames] == [f.token for f in alone.train_set.frames]
    first, again, other = alone.train_set[0], both.train_set[0], both.train_set[n]
    # the first root's samples are unchanged; the same keyframe in the copy gets another prior
    assert torch.equal(first["pose_gt_tile"], again["pose_gt_tile"])
    assert not torch.allclose(first["pose_gt_tile"], other["pose_gt_tile"])
    both.train_set.set_epoch(3)
    assert {ds.epoch for ds in both.train_set.datasets} == {3}


@pytest.mark.parametrize("which", ["missing", "itself"])
def test_extra_root_errors_name_the_entry(synth_root, tmp_path, which):
    root = tmp_path / "nowhere" if which == "missing" else synth_root
    with pytest.raises(InputError, match=r"data.extra_train_roots\[0\]"):
        _module(synth_root, [root])


def test_extra_root_must_share_a_held_out_datasets_training_area(synth_root, tmp_path):
    base, extra = tmp_path / "base", tmp_path / "extra"
    for p in (base, extra):
        shutil.copytree(synth_root, p, ignore=shutil.ignore_patterns("cache"))

    def set_areas(root, train):
        meta = json.loads((root / "holo" / "meta.json").read_text())
        meta["areas"] = {"train": train, "val": [0.0, 500.0, 300.0, 800.0]}
        (root / "holo" / "meta.json").write_text(json.dumps(meta))

    set_areas(base, [0.0, 0.0, 300.0, 200.0])
    with pytest.raises(InputError, match=r"extra_train_roots\[0\].*training area None"):
        _module(base, [extra])  # drawn anywhere: its drives may cross the validation area
    set_areas(extra, [0.0, 0.0, 300.0, 400.0])
    with pytest.raises(InputError, match="same --val-area"):
        _module(base, [extra])
    set_areas(extra, [0.0, 0.0, 300.0, 200.0])
    assert len(_module(base, [extra]).train_set.datasets) == 2
    # another world (no location in common) shares no map with the validation area: taken whole
    other = tmp_path / "other" / "holo"
    other.mkdir(parents=True)
    meta = json.loads((extra / "holo" / "meta.json").read_text())
    meta.pop("areas")
    meta["locations"] = {f"other-{name}": v for name, v in meta["locations"].items()}
    (other / "meta.json").write_text(json.dumps(meta))
    _check_training_area(base, other.parent, 0)
    meta["locations"].update(json.loads((base / "holo" / "meta.json").read_text())["locations"])
    (other / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match="training area None"):
        _check_training_area(base, other.parent, 0)  # one world in common: its area must match
