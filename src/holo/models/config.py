"""Reading the model-related parts of an OmegaConf config with errors that name the field."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf

from holo.errors import InputError


def require(cfg: DictConfig, key: str) -> Any:
    """``cfg.<key>`` or an InputError naming the missing field."""
    value = OmegaConf.select(cfg, key, throw_on_missing=False)
    if value is None:
        raise InputError(f"config field {key!r} is missing")
    return value
