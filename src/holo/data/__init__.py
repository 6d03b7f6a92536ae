"""Datasets: adapters (nuScenes, synthetic nuScenes, Argoverse 2), training samples, map tiles, loaders,
and the batch contract (``holo.data.batch``).

The names below load on first use, so that ``holo.data.batch`` (imported by the models) does not pull
in the OSM and dataset stack.
"""

from importlib import import_module

_EXPORTS = {
    "AugmentConfig": "holo.data.augment",
    "CameraFrame": "holo.data.frames",
    "DatasetAdapter": "holo.data.frames",
    "Frame": "holo.data.frames",
    "LocalizationDataset": "holo.data.dataset",
    "LocationMaps": "holo.data.frames",
    "SampleConfig": "holo.data.dataset",
    "collate": "holo.data.dataset",
    "sample_prior": "holo.data.priors",
    "token_rng": "holo.data.priors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'holo.data' has no attribute {name!r}")
