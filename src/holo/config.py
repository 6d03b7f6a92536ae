"""Experiment configuration: OmegaConf YAML files with dotted ``key=value`` overrides.

Configs are loaded in struct mode, so a misspelt key in an override is an error that suggests the
nearest existing key instead of silently adding a new one.
"""

from __future__ import annotations

import difflib
from pathlib import Path

import yaml
from omegaconf import DictConfig, OmegaConf

from holo.errors import InputError
from holo.geometry import GridSpec

#: Keys every config has, with the value it gets where its file is silent (docs/data.md, docs/training.md),
#: so any config accepts them on the command line, e.g. ``holo train configs/holo_nuscenes.yaml
#: data.dataroot=/data/nuscenes``.
COMMON_DEFAULTS: dict = {
    "seed": 0,
    "data": {
        "dataset": "nuscenes",
        "dataroot": None,  # must be given (config or command line) to read data
        "version": None,  # null: the one v1.0-* table folder of the dataroot
        "osm_dir": None,  # real nuScenes: <location>.osm.pbf files (docs/nuscenes.md); AV2: <CITY>.osm.pbf
        "cameras": None,  # null: the dataset's cameras (nuScenes CAM_* x 6, AV2 ring cameras x 7)
        "keyframe_hz": 2.0,  # AV2 only: keyframe rate picked from the 20 Hz images (null: every image)
        "cache_dir": None,  # null: DATAROOT/holo/cache, or a user cache when the dataroot is read-only
        "train_split": "train",
        "val_split": "val",
        "train_cameras": 5,
        "road_width_m": 5.0,
        "sdmap_drift": "corrected",
        "bev_buildings": "auto",
        "on_error": "raise",
        "augment": {
            "resize_lim": [0.877, 1.023],
            "bot_pct_lim": [0.0, 0.22],
            "rot_lim_deg": [-5.4, 5.4],
            "flip": True,
        },
    },
    "train": {
        "num_workers": 0,
        "val_every": 1000,
        "limit_val_batches": 1.0,
        "ckpt_every": 1000,
        "log_every": 10,
        "accelerator": "auto",
        "devices": 1,
        "num_nodes": 1,
        "precision": "32-true",
        "accumulate": 1,
        "threads": None,
        "init_checkpoint": None,
        "init_modules": None,
        "stage": "full",  # bev: train camera BEV segmentation only (map encoder, estimator untouched)
    },
}


def _all_keys(cfg: DictConfig, prefix: str = "") -> list[str]:
    keys = []
    for k, v in cfg.items():
        full = f"{prefix}{k}"
        keys.append(full)
        if isinstance(v, DictConfig):
            keys.extend(_all_keys(v, full + "."))
    return keys


def _parse_value(text: str):
    """YAML value of an override; numbers like ``1e-3`` (not floats in YAML 1.1) are floats too."""
    try:
        return float(text) if any(c in text for c in ".eE") and not text.isalpha() else int(text)
    except ValueError:
        return yaml.safe_load(text) if text else None


def apply_overrides(cfg: DictConfig, overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """Apply ``a.b=value`` overrides; unknown keys raise ``InputError`` naming the closest known key."""
    known = _all_keys(cfg)
    for item in overrides:
        if "=" not in item:
            raise InputError(f"override {item!r} is not of the form key=value")
        key, value = item.split("=", 1)
        key = key.strip()
        if key not in known:
            near = difflib.get_close_matches(key, known, n=1)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            raise InputError(f"unknown config key '{key}'{hint}")
        OmegaConf.update(cfg, key, _parse_value(value), merge=False)
    return cfg


def _load_raw(path: Path) -> DictConfig:
    if not path.is_file():
        raise InputError(f"config file {path} does not exist")
    raw = OmegaConf.load(path)
    bases = raw.pop("defaults", []) if isinstance(raw, DictConfig) else []
    return OmegaConf.merge(*[_load_raw(path.parent / b) for b in bases], raw) if bases else raw


def load_config(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """Load a YAML config (a ``defaults: [base.yaml, ...]`` list names files it extends), then overrides."""
    cfg = OmegaConf.merge(COMMON_DEFAULTS, _load_raw(Path(path)))
    OmegaConf.set_struct(cfg, True)
    return apply_overrides(cfg, overrides)


def grids(cfg: DictConfig) -> tuple[GridSpec, GridSpec]:
    """(BEV grid, map grid) from ``grid.bev`` and ``grid.map`` ({height_m, width_m, mpp})."""
    out = []
    for name in ("bev", "map"):
        g = OmegaConf.select(cfg, f"grid.{name}", throw_on_missing=False)
        if g is None:
            raise InputError(f"config field 'grid.{name}' is missing")
        try:
            out.append(GridSpec.from_extent(float(g.height_m), float(g.width_m), float(g.mpp)))
        except (ValueError, AttributeError, TypeError) as exc:
            raise InputError(f"config field 'grid.{name}' is invalid: {exc}") from exc
    return out[0], out[1]
