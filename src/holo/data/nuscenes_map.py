"""Opening any location (nuScenes or holo synthetic) with the nuScenes devkit's map API.

``NuScenesMap`` accepts only the four nuScenes map names and ``get_map_mask`` looks up a hard-coded
map size per name. ``open_map`` registers the extra location name with the devkit and supplies the
map size from the file's ``canvas_edge`` for the one case that needs it (a mask of the whole map).
"""

from __future__ import annotations

from pathlib import Path

from nuscenes.map_expansion import map_api

from holo.errors import InputError


class _Explorer(map_api.NuScenesMapExplorer):
    def get_map_mask(self, patch_box, patch_angle, layer_names=None, canvas_size=(100, 100)):
        if patch_box is None:
            w, h = self.map_api.canvas_edge
            patch_box = [w / 2, h / 2, h, w]
        if canvas_size is None:
            canvas_size = (round(patch_box[2] * 10), round(patch_box[3] * 10))
        if layer_names is None:
            layer_names = self.map_api.non_geometric_layers
        geom = self.get_map_geom(patch_box, patch_angle, layer_names)
        return self.map_geom_to_mask(geom, (0.0, 0.0, patch_box[2], patch_box[3]), canvas_size)


def open_map(dataroot: str | Path, location: str) -> map_api.NuScenesMap:
    """``NuScenesMap`` of ``dataroot/maps/expansion/<location>.json``, for nuScenes and holo locations."""
    path = Path(dataroot) / "maps" / "expansion" / f"{location}.json"
    if not path.is_file():
        raise InputError(f"no map expansion for location '{location}': {path} does not exist")
    if location not in map_api.locations:
        map_api.locations.append(location)
    nmap = map_api.NuScenesMap(dataroot=str(dataroot), map_name=location)
    if location not in (
        "singapore-onenorth",
        "singapore-hollandvillage",
        "singapore-queenstown",
        "boston-seaport",
    ):
        nmap.explorer = _Explorer(nmap)
    return nmap
