"""The synthetic dataset's sidecar layout: what ``holo synth`` writes is where the readers look."""

import json
import shutil

import pytest

from holo.data import synth_layout
from holo.data.nuscenes import NuScenesAdapter
from holo.errors import InputError


def test_the_generator_writes_what_the_layout_names(synth_root):
    meta = synth_layout.read_meta(synth_root)
    assert (
        meta["generator"] == synth_layout.GENERATOR and meta["layout_version"] == synth_layout.LAYOUT_VERSION
    )
    ((location, entry),) = meta["locations"].items()
    assert entry["sdmap"] == synth_layout.sdmap_path(location).as_posix()
    assert entry["truth"] == synth_layout.truth_path(location).as_posix()
    assert (synth_root / entry["sdmap"]).is_file() and (synth_root / entry["truth"]).is_file()
    splits = synth_layout.read_splits(synth_root)
    assert set(splits) == {"train", "val"} and all(splits.values())
    nusc = NuScenesAdapter(synth_root, version="v1.0-holo").nusc
    for sd in nusc.sample_data[:: max(1, len(nusc.sample_data) // 20)]:
        sensor = nusc.get(
            "sensor", nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])["sensor_token"]
        )
        assert (synth_root / synth_layout.semantic_path(sensor["channel"], sd["token"])).is_file()


def test_newer_or_broken_sidecars_are_refused(synth_root, tmp_path):
    root = tmp_path / "root"
    (root / synth_layout.SIDECAR_DIR).mkdir(parents=True)
    assert synth_layout.read_meta(root) is None  # real data: no meta.json
    shutil.copy(synth_root / synth_layout.META, root / synth_layout.META)
    meta = json.loads((root / synth_layout.META).read_text())
    (root / synth_layout.META).write_text(
        json.dumps({**meta, "layout_version": synth_layout.LAYOUT_VERSION + 1})
    )
    with pytest.raises(InputError, match="newer than this holo reads"):
        synth_layout.read_meta(root)
    with pytest.raises(InputError, match=r"splits\.json is missing"):
        synth_layout.read_splits(root)
    (root / synth_layout.SPLITS).write_text("{not json")
    with pytest.raises(InputError, match=r"cannot read .*splits\.json"):
        synth_layout.read_splits(root)
