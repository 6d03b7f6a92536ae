"""The paper's localization metrics (Recall@X m / deg, APE, AOE), their accumulation and comparison."""

from holo.metrics.compare import paired_difference, scene_bootstrap
from holo.metrics.localization import (
    BUILDING_BANDS_PCT,
    THRESHOLDS_DEG,
    THRESHOLDS_M,
    LocalizationMetrics,
    PoseErrors,
    band_names,
    format_table,
    markdown_table,
    pose_errors,
    recall,
    stratified,
)
from holo.metrics.segmentation import RANGE_BANDS_M, IoUAccumulator, RangeIoU

__all__ = [
    "BUILDING_BANDS_PCT",
    "RANGE_BANDS_M",
    "THRESHOLDS_DEG",
    "THRESHOLDS_M",
    "IoUAccumulator",
    "LocalizationMetrics",
    "PoseErrors",
    "RangeIoU",
    "band_names",
    "format_table",
    "markdown_table",
    "paired_difference",
    "pose_errors",
    "recall",
    "scene_bootstrap",
    "stratified",
]
