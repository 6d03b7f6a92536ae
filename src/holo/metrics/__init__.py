"""The paper's localization metrics (Recall@X m / deg, APE, AOE), their accumulation and comparison."""

from holo.metrics.compare import paired_difference, scene_bootstrap
from holo.metrics.localization import (
    THRESHOLDS_DEG,
    THRESHOLDS_M,
    LocalizationMetrics,
    PoseErrors,
    format_table,
    markdown_table,
    pose_errors,
    recall,
)
from holo.metrics.segmentation import RANGE_BANDS_M, IoUAccumulator, RangeIoU

__all__ = [
    "RANGE_BANDS_M",
    "THRESHOLDS_DEG",
    "THRESHOLDS_M",
    "IoUAccumulator",
    "LocalizationMetrics",
    "PoseErrors",
    "RangeIoU",
    "format_table",
    "markdown_table",
    "paired_difference",
    "pose_errors",
    "recall",
    "scene_bootstrap",
]
