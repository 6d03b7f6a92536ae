"""Datasets: adapters (nuScenes, synthetic nuScenes, Argoverse 2), training samples, map tiles, loaders,
and the batch contract (``holo.data.batch``).

The names below load on first use, so that ``holo.data.batch`` (imported by the models) does not pull
in the OSM and dataset stack.
"""

from holo.lazy import lazy_exports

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


__getattr__ = lazy_exports(__name__, _EXPORTS)
