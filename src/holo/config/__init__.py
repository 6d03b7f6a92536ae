"""Experiment configuration: YAML files of deltas on the typed schema (``holo.config.schema``), with
dotted ``key=value`` overrides.

A config is the schema's defaults (the paper's recipe), then the YAML's ``defaults`` bases, then the
YAML, then the overrides. Every key exists in the schema, so a misspelt key is an error that suggests
the nearest existing one, and a value of the wrong type is an error naming the key, never a silently
added key or a crash later.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException, ValidationError

from holo.config.schema import HoloConfig
from holo.errors import InputError
from holo.geometry import GridSpec


def schema() -> DictConfig:
    """A config holding every default (struct mode: unknown keys are refused)."""
    return OmegaConf.structured(HoloConfig)


def _all_keys(cfg: DictConfig, prefix: str = "") -> list[str]:
    keys = []
    for k, v in cfg.items_ex(resolve=False):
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


def _unknown_key(key: str, known: list[str], source: str = "") -> InputError:
    # A right name in the wrong section (train.seed for seed) is a likelier slip than a misspelling.
    leaf = key.rsplit(".", 1)[-1]
    near = [k for k in known if k.rsplit(".", 1)[-1] == leaf][:3]
    near = near or difflib.get_close_matches(key, known, n=1)
    hint = f"; did you mean {' or '.join(repr(k) for k in near)}?" if near else ""
    return InputError(f"{source}unknown config key '{key}'{hint}")


def _error(exc: OmegaConfBaseException, known: list[str], source: str) -> InputError:
    """An OmegaConf error as one line naming the key (and the nearest known key for an unknown one)."""
    key = getattr(exc, "full_key", None) or ""
    if isinstance(exc, ConfigKeyError):
        return _unknown_key(key, known, source)
    if isinstance(exc, ValidationError):
        return InputError(f"{source}config key '{key}': {str(exc).splitlines()[0]}")
    return InputError(f"{source}{str(exc).splitlines()[0]}")


def apply_overrides(cfg: DictConfig, overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """Apply ``a.b=value`` overrides; an unknown key or a value of the wrong type raises ``InputError``."""
    known = _all_keys(cfg)
    for item in overrides:
        if "=" not in item:
            raise InputError(f"override {item!r} is not of the form key=value")
        key, value = item.split("=", 1)
        key = key.strip()
        if key not in known:
            raise _unknown_key(key, known)
        try:
            OmegaConf.update(cfg, key, _parse_value(value), merge=True)
        except OmegaConfBaseException as exc:
            raise _error(exc, known, f"override {item!r}: ") from exc
    return cfg


def yaml_chain(path: Path, seen: tuple[Path, ...] = ()) -> list[tuple[Path, DictConfig]]:
    """(file, its keys) for a YAML and its ``defaults`` bases, bases first."""
    if not path.is_file():
        raise InputError(f"config file {path} does not exist")
    if path.resolve() in seen:
        raise InputError(f"config file {path} is its own base (defaults: cycle)")
    try:
        raw = OmegaConf.load(path)
    except (yaml.YAMLError, OmegaConfBaseException) as exc:
        raise InputError(f"{path}: not a readable YAML config: {str(exc).splitlines()[0]}") from exc
    if not isinstance(raw, DictConfig):
        raise InputError(f"{path}: a config is a mapping of sections, not a {type(raw).__name__}")
    bases = raw.pop("defaults", [])
    chain = [c for b in bases for c in yaml_chain(path.parent / str(b), (*seen, path.resolve()))]
    return [*chain, (path, raw)]


def load_config(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """Load a YAML config (a ``defaults: [base.yaml, ...]`` list names files it extends), then overrides."""
    cfg = schema()
    for file, raw in yaml_chain(Path(path)):
        try:
            cfg = OmegaConf.merge(cfg, raw)
        except OmegaConfBaseException as exc:
            raise _error(exc, _all_keys(cfg), f"{file}: ") from exc
    return apply_overrides(cfg, overrides)


def from_container(saved: Any, source: str) -> DictConfig:
    """A stored config (a checkpoint's, an ONNX file's) on the schema: keys it predates get their
    defaults; a key the schema does not know (a newer holo's) is an error naming ``source``."""
    cfg = schema()
    try:
        return OmegaConf.merge(cfg, saved)
    except OmegaConfBaseException as exc:
        raise _error(exc, _all_keys(cfg), f"{source}: ") from exc


def check_prior_noise(noise_m: float, noise_deg: float) -> None:
    """``data.noise_m`` (>= 0) and ``data.noise_deg`` (in [0, 180]): the priors' range, which also sizes
    the searches; NaN and inf are refused by name."""
    if not (math.isfinite(noise_m) and noise_m >= 0 and math.isfinite(noise_deg) and 0 <= noise_deg <= 180):
        raise InputError(
            f"data.noise_m must be a finite number >= 0 and data.noise_deg in [0, 180], got {noise_m}, {noise_deg}"
        )


def grids(cfg: DictConfig) -> tuple[GridSpec, GridSpec]:
    """(BEV grid, map grid) from ``grid.bev`` and ``grid.map`` ({height_m, width_m, mpp})."""
    out = []
    for name in ("bev", "map"):
        g = cfg.grid[name]
        try:
            out.append(GridSpec.from_extent(float(g.height_m), float(g.width_m), float(g.mpp)))
        except (ValueError, AttributeError, TypeError) as exc:
            raise InputError(f"config field 'grid.{name}' is invalid: {exc}") from exc
    return out[0], out[1]


def map_classes(cfg: DictConfig) -> tuple[str, ...]:
    """``map.classes`` checked: the paper's ``road, building`` first, then distinct feature classes of
    ``holo.osm.classes``, one model channel each (``model.n_classes``)."""
    from holo.osm.classes import FEATURE_CLASSES

    classes = tuple(str(c) for c in cfg.map.classes)
    extra = classes[2:]
    if classes[:2] != ("road", "building") or len(set(classes)) != len(classes):
        raise InputError(
            f"map.classes {list(classes)}: must start with road, building (the paper's map), each class once"
        )
    unknown = [c for c in extra if c not in FEATURE_CLASSES]
    if unknown:
        raise InputError(f"map.classes: unknown classes {unknown}; choose from {', '.join(FEATURE_CLASSES)}")
    if int(cfg.model.n_classes) != len(classes):
        raise InputError(
            f"model.n_classes is {cfg.model.n_classes} but map.classes names {len(classes)} classes: leave "
            "model.n_classes unset (it follows map.classes)"
        )
    return classes
