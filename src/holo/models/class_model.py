"""The search's class models: P(BEV class | map) by distance to the map's pixels of that class.

A class model is read from and written to a config section (``model.template.road``, ...);
``holo.models.fit_search`` fits them to the BEV a model sees at the true pose (``holo fit-coarse``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from omegaconf import DictConfig

from holo.config.schema import ClassModelSection, SearchSection
from holo.errors import InputError


@dataclass(frozen=True)
class ClassModel:
    """P(BEV class | map) as a step function of the distance to the map's pixels of that class.

    ``probs[k]`` holds where the distance to the nearest map pixel is at most ``bands_m[k]`` (and more
    than the previous band); ``probs[-1]`` beyond the last band. ``marginal`` is π, the null model.
    """

    bands_m: tuple[float, ...]
    probs: tuple[float, ...]
    marginal: float

    def as_config(self) -> dict:
        """The config section (``model.template.road`` etc.) that ``class_model_from_config`` reads back."""
        return {"bands_m": list(self.bands_m), "probs": list(self.probs), "marginal": self.marginal}

    def __post_init__(self) -> None:
        if len(self.probs) != len(self.bands_m) + 1:
            raise InputError(
                f"template class model: {len(self.bands_m)} bands need {len(self.bands_m) + 1} probs"
            )
        if any(b < 0 for b in self.bands_m) or list(self.bands_m) != sorted(self.bands_m):
            raise InputError(f"template class model: bands_m must be increasing and >= 0, got {self.bands_m}")
        if not all(0.0 < p < 1.0 for p in (*self.probs, self.marginal)):
            raise InputError("template class model: probs and marginal must lie in (0, 1)")


def _schema_model(section: ClassModelSection) -> ClassModel:
    return ClassModel(tuple(section.bands_m), tuple(section.probs), float(section.marginal))


#: The schema's class models (``holo.config.schema.SearchSection``), for the Python API's defaults.
DEFAULT_ROAD = _schema_model(SearchSection().road)
DEFAULT_BUILDING = _schema_model(SearchSection().building)


def class_model_from_config(section: DictConfig) -> ClassModel | tuple[ClassModel, ...]:
    """A class model, or one per range ring where ``probs`` holds a row per ring (``marginal`` a list)."""
    bands = tuple(float(v) for v in section.bands_m)
    probs, marginal = section.probs, section.marginal
    if len(probs) and isinstance(probs[0], Iterable):
        if not isinstance(marginal, Iterable) or len(marginal) != len(probs):
            raise InputError("template class model: per-ring probs need one marginal per ring")
        return tuple(
            ClassModel(bands, tuple(float(v) for v in row), float(m))
            for row, m in zip(probs, marginal, strict=True)
        )
    return ClassModel(bands, tuple(float(v) for v in probs), float(marginal))


def class_models_config(models: tuple[ClassModel, ...]) -> dict:
    """The config section of per-ring class models (one model: its plain ``as_config``)."""
    if len(models) == 1:
        return models[0].as_config()
    return {
        "bands_m": list(models[0].bands_m),
        "probs": [list(m.probs) for m in models],
        "marginal": [m.marginal for m in models],
    }
