"""The sidecar files of a holo synthetic dataset, in one place: ``holo synth`` writes them through
these names and the adapters read them back through these readers.

    DATAROOT/holo/meta.json                      generator, layout version, settings; per location its
                                                 origin, SD map, true world and SD-map errors
    DATAROOT/holo/splits.json                    {"train": [scene names], "val": [...]}
    DATAROOT/holo/sdmap/<location>.osm           the SD map a localizer is given (with the errors)
    DATAROOT/holo/truth/<location>.osm           the true world, error-free (oracle BEV, building targets)
    DATAROOT/holo/semantic/<channel>/<token>.png per-pixel classes of every camera image

The nuScenes tables, images and map expansion around them follow nuScenes' own layout. A dataset
written for a real nuScenes location (``holo synth --nuscenes-location``) has only ``meta.json`` (not
read: it reads as real data). One in the Argoverse 2 layout has ``meta.json`` (``layout: av2``, its
city's SD-map errors and ``truth``) and ``truth/<CITY>.osm``; its SD map is in ``DATAROOT/osm``.
"""

from __future__ import annotations

import json
from pathlib import Path

from holo.errors import InputError

SIDECAR_DIR = Path("holo")
META = SIDECAR_DIR / "meta.json"
SPLITS = SIDECAR_DIR / "splits.json"
#: ``meta.json``'s ``generator``.
GENERATOR = "holo.synth"
#: Format of the layout, recorded in ``meta.json`` (``layout_version``); readers refuse newer ones.
LAYOUT_VERSION = 1


def sdmap_path(location: str) -> Path:
    """The SD map of a location, relative to the dataroot."""
    return SIDECAR_DIR / "sdmap" / f"{location}.osm"


def truth_path(location: str) -> Path:
    """The true world's roads and buildings of a location, relative to the dataroot."""
    return SIDECAR_DIR / "truth" / f"{location}.osm"


def drift_offset(entry: dict, sdmap_drift: str) -> tuple[float, float]:
    """The map offset (m) that removes the constant drift recorded in a location's (or AV2 city's)
    ``error_model`` when ``sdmap_drift`` is ``corrected``; (0, 0) when ``uncorrected``."""
    if sdmap_drift != "corrected":
        return (0.0, 0.0)
    dx, dy = (entry.get("error_model") or {}).get("drift_m", (0.0, 0.0))
    return (-float(dx), -float(dy))


def semantic_path(channel: str, token: str) -> Path:
    """The class image of one camera image (``sample_data`` token), relative to the dataroot."""
    return SIDECAR_DIR / "semantic" / channel / f"{token}.png"


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise InputError(f"{path} must hold a JSON object")
    return data


def read_meta(dataroot: Path) -> dict | None:
    """``meta.json`` of a synthetic dataroot, or None for real data (no file)."""
    path = Path(dataroot) / META
    if not path.is_file():
        return None
    meta = _read_json(path)
    version = meta.get("layout_version", LAYOUT_VERSION)
    if not isinstance(version, int) or version > LAYOUT_VERSION:
        raise InputError(
            f"{path}: layout_version {version!r} is newer than this holo reads ({LAYOUT_VERSION}): upgrade holo"
        )
    return meta


def read_splits(dataroot: Path) -> dict[str, list[str]]:
    """``splits.json`` of a synthetic dataroot: split name -> scene names."""
    path = Path(dataroot) / SPLITS
    if not path.is_file():
        raise InputError(f"{path} is missing: a holo synthetic dataset names its splits there")
    splits = _read_json(path)
    if not all(isinstance(v, list) for v in splits.values()):
        raise InputError(f"{path}: every split must be a list of scene names")
    return splits
