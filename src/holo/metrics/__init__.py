"""The paper's localization metrics (Recall@X m / deg, APE, AOE), their accumulation and comparison."""

from holo.metrics.compare import paired_difference, scene_bootstrap
from holo.metrics.localization import (
    CHANGE_BANDS_PCT,
    DRIVE_BANDS,
    THRESHOLDS_DEG,
    THRESHOLDS_M,
    LocalizationMetrics,
    PoseErrors,
    band_names,
    drive_summary,
    floor_for_coverage,
    format_table,
    localized_from,
    markdown_table,
    pose_errors,
    recall,
    stratified,
)
from holo.metrics.segmentation import (
    ALONG_HEADING_SHIFT_M,
    RANGE_BANDS_M,
    IoUAccumulator,
    RangeIoU,
    along_heading_change,
)

__all__ = [
    "ALONG_HEADING_SHIFT_M",
    "CHANGE_BANDS_PCT",
    "DRIVE_BANDS",
    "RANGE_BANDS_M",
    "THRESHOLDS_DEG",
    "THRESHOLDS_M",
    "IoUAccumulator",
    "LocalizationMetrics",
    "PoseErrors",
    "RangeIoU",
    "along_heading_change",
    "band_names",
    "drive_summary",
    "floor_for_coverage",
    "format_table",
    "localized_from",
    "markdown_table",
    "paired_difference",
    "pose_errors",
    "recall",
    "scene_bootstrap",
    "stratified",
]
