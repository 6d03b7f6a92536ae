"""holo: homography-guided fine-grained visual localization on OpenStreetMap (HOLO, CVPR 2026)."""

__version__ = "0.1.0"

__all__ = ["Localizer", "Prediction", "__version__"]


def __getattr__(name: str):
    # The API pulls in torch and the model; import it only when asked for.
    if name in ("Localizer", "Prediction"):
        from holo import api

        return getattr(api, name)
    raise AttributeError(f"module 'holo' has no attribute {name!r}")
