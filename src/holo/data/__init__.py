"""Datasets: adapters (nuScenes, synthetic nuScenes), training samples, map tiles, loaders."""

from holo.data.augment import AugmentConfig
from holo.data.dataset import LocalizationDataset, SampleConfig, collate
from holo.data.frames import CameraFrame, DatasetAdapter, Frame, LocationMaps
from holo.data.priors import sample_prior, token_rng

__all__ = [
    "AugmentConfig",
    "CameraFrame",
    "DatasetAdapter",
    "Frame",
    "LocalizationDataset",
    "LocationMaps",
    "SampleConfig",
    "collate",
    "sample_prior",
    "token_rng",
]
