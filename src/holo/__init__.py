"""holo: homography-guided fine-grained visual localization on OpenStreetMap (HOLO, CVPR 2026)."""

__version__ = "0.1.0"

__all__ = ["__version__"]
