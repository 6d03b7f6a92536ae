"""Reading the model-related parts of an OmegaConf config with errors that name the field."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf

from holo.errors import InputError
from holo.geometry import GridSpec


def require(cfg: DictConfig, key: str) -> Any:
    """``cfg.<key>`` or an InputError naming the missing field."""
    value = OmegaConf.select(cfg, key, throw_on_missing=False)
    if value is None:
        raise InputError(f"config field {key!r} is missing")
    return value


def grids_from_config(cfg: DictConfig) -> tuple[GridSpec, GridSpec]:
    """(BEV grid, map grid) from ``grid.bev`` and ``grid.map`` ({height_m, width_m, mpp})."""
    out = []
    for name in ("bev", "map"):
        g = require(cfg, f"grid.{name}")
        try:
            out.append(GridSpec.from_extent(float(g.height_m), float(g.width_m), float(g.mpp)))
        except (ValueError, AttributeError, TypeError) as exc:
            raise InputError(f"config field 'grid.{name}' is invalid: {exc}") from exc
    return out[0], out[1]
