"""Lightning DataModule: adapters, datasets and loaders built from a config's ``data`` section."""

from __future__ import annotations

import hashlib
import os
import signal
from pathlib import Path

import lightning as L
import torch
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import ConcatDataset, DataLoader

from holo.config import grids, map_classes
from holo.data.augment import AugmentConfig
from holo.data.dataset import LocalizationDataset, SampleConfig, collate
from holo.data.frames import DatasetAdapter
from holo.data.maps import MapProvider
from holo.data.sampling import EpochSampler, ResumableDataLoader
from holo.errors import InputError


def require_dataroot(data: DictConfig) -> None:
    if data.dataroot is None:
        raise InputError("data.dataroot is not set: pass data.dataroot=DIR (a nuScenes-format dataset)")


def build_adapter(data: DictConfig) -> DatasetAdapter:
    """The dataset adapter named by ``data.dataset``."""
    require_dataroot(data)
    cameras = data.cameras
    if data.dataset == "nuscenes":
        from holo.data.nuscenes import CAMERAS, NuScenesAdapter

        return NuScenesAdapter(
            data.dataroot,
            version=data.version,
            osm_dir=data.osm_dir,
            cameras=tuple(cameras) if cameras else CAMERAS,
            sdmap_drift=data.sdmap_drift,
        )
    if data.dataset == "av2":
        from holo.data.av2 import RING_CAMERAS, AV2Adapter

        return AV2Adapter(
            data.dataroot,
            osm_dir=data.osm_dir,
            cameras=tuple(cameras) if cameras else RING_CAMERAS,
            keyframe_hz=data.keyframe_hz,
            sdmap_drift=data.sdmap_drift,
        )
    raise InputError(f"unknown data.dataset {data.dataset!r}; known: nuscenes, av2")


def cache_dir(data: DictConfig) -> Path:
    """Where map rasters are cached: ``data.cache_dir``, else DATAROOT/holo/cache where the dataroot is
    writable, else a folder of the user cache (``$XDG_CACHE_HOME/holo``) named after the dataroot."""
    if data.cache_dir:
        return Path(data.cache_dir)
    root = Path(data.dataroot).absolute()
    inside = root / "holo" / "cache"
    nearest = next(p for p in (inside, inside.parent, root) if p.exists())
    if os.access(nearest, os.W_OK):
        return inside
    digest = hashlib.sha1(str(root).encode()).hexdigest()[:12]
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "holo" / f"{root.name}-{digest}"


def sample_config(data: DictConfig, seed: int = 0) -> SampleConfig:
    aug = data.augment
    return SampleConfig(
        image_size=tuple(data.image_size),
        noise_m=float(data.noise_m),
        noise_deg=float(data.noise_deg),
        prior_scope=str(data.prior_scope),
        train_cameras=data.train_cameras,
        bev_target=str(data.bev_target),
        bev_buildings=data.bev_buildings,
        augment=AugmentConfig(
            resize_lim=tuple(aug.resize_lim),
            bot_pct_lim=tuple(aug.bot_pct_lim),
            rot_lim_deg=tuple(aug.rot_lim_deg),
            flip=aug.flip,
        ),
        seed=seed,
        on_error=data.on_error,
    )


def build_dataset(
    cfg: DictConfig,
    split: str,
    train: bool,
    adapter: DatasetAdapter | None = None,
    maps: MapProvider | None = None,
) -> LocalizationDataset:
    """A split's dataset from a full config (sections ``grid``, ``map`` and ``data``)."""
    adapter = adapter or build_adapter(cfg.data)
    bev, map_grid = grids(cfg)
    maps = maps or MapProvider(
        adapter, cache_dir(cfg.data), road_width_m=cfg.data.road_width_m, classes=map_classes(cfg)
    )
    return LocalizationDataset(adapter, split, sample_config(cfg.data, cfg.seed), bev, map_grid, maps, train)


class TrainingSet(ConcatDataset):
    """The training split of ``data.dataroot`` followed by those of ``data.extra_train_roots``."""

    datasets: list[LocalizationDataset]

    def set_epoch(self, epoch: int) -> None:
        for ds in self.datasets:
            ds.set_epoch(epoch)

    @property
    def maps(self) -> MapProvider:
        """The first dataroot's maps (validation reads that dataroot)."""
        return self.datasets[0].maps


#: Seed offset of each further training root: its samples draw priors and augmentations of their own
#: instead of repeating those of the same index in the first root.
EXTRA_ROOT_SEED_STEP = 1_000_003


def _check_training_area(base: Path, extra: Path, k: int) -> None:
    """A synthetic dataroot with a held-out validation area (``holo synth --val-area``) takes extra
    training drives of the same world only from its own training area: others could drive through its
    validation area. Drives of another world (no location in common: another city, a procedural preset)
    share no map with it and are taken whole."""
    from holo.data.synth_layout import read_meta

    base_meta, extra_meta = read_meta(base) or {}, read_meta(extra) or {}
    held_out = (base_meta.get("areas") or {}).get("train")
    if held_out is None:
        return
    if extra_meta.get("locations") and base_meta.get("locations"):
        if not set(extra_meta["locations"]) & set(base_meta["locations"]):
            return
    theirs = (extra_meta.get("areas") or {}).get("train")
    if (
        theirs is None
        or len(theirs) != len(held_out)
        or any(abs(a - b) > 1e-6 for a, b in zip(theirs, held_out, strict=True))
    ):
        raise InputError(
            f"data.extra_train_roots[{k}]: {extra} has training area {theirs}, data.dataroot {base} has "
            f"{held_out}: render it with the same --val-area and --area-gap, so that no drive enters "
            "the validation area"
        )


def build_training_set(
    cfg: DictConfig, adapter: DatasetAdapter | None = None
) -> LocalizationDataset | TrainingSet:
    """The training split of ``data.dataroot``, with those of ``data.extra_train_roots`` appended."""
    data = cfg.data
    first = build_dataset(cfg, data.train_split, True, adapter)
    if not data.extra_train_roots:
        return first
    parts = [first]
    for k, root in enumerate(data.extra_train_roots):
        if not Path(root).is_dir():
            raise InputError(f"data.extra_train_roots[{k}]: {root} is not a directory")
        if Path(root).resolve() == Path(data.dataroot).resolve():
            raise InputError(f"data.extra_train_roots[{k}]: {root} is data.dataroot itself")
        _check_training_area(Path(data.dataroot), Path(root), k)
        seed = int(cfg.seed) + (k + 1) * EXTRA_ROOT_SEED_STEP
        other = OmegaConf.merge(cfg, {"data": {"dataroot": str(root)}, "seed": seed})
        parts.append(build_dataset(other, data.train_split, True))
    return TrainingSet(parts)


def _ignore_stop_signals(worker_id: int) -> None:
    """Loader workers ignore SIGTERM and SIGINT: a batch scheduler (or Ctrl-C in a terminal) signals
    the whole process group, and a worker that died of it would crash the training before it saves
    ``last.ckpt`` (the main process stops them once it has)."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class HoloDataModule(L.LightningDataModule):
    """Train and validation loaders of a config (``data.train_split`` / ``data.val_split``)."""

    def __init__(self, cfg: DictConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.train_set: LocalizationDataset | TrainingSet | None = None
        self.val_set: LocalizationDataset | None = None

    def setup(self, stage: str | None = None) -> None:
        data = self.cfg.data
        adapter = build_adapter(data)
        maps = None
        if stage in (None, "fit") and self.train_set is None:
            self.train_set = build_training_set(self.cfg, adapter)
            maps = self.train_set.maps
        if self.val_set is None:
            self.val_set = build_dataset(self.cfg, data.val_split, False, adapter, maps)

    def _loader(self, ds: LocalizationDataset | TrainingSet, shuffle: bool, epoch: int = 0) -> DataLoader:
        t = self.cfg.train
        workers = t.num_workers
        sampler = EpochSampler(len(ds), self.cfg.seed, epoch, shuffle=shuffle)
        return ResumableDataLoader(
            ds,
            batch_size=int(t.batch_size),
            sampler=sampler,
            num_workers=workers,
            collate_fn=collate,
            pin_memory=torch.cuda.is_available(),
            drop_last=shuffle,
            persistent_workers=False,
            worker_init_fn=_ignore_stop_signals,
        )

    def train_dataloader(self) -> DataLoader:
        epoch = self.trainer.current_epoch if self.trainer else 0
        self.train_set.set_epoch(epoch)
        return self._loader(self.train_set, shuffle=True, epoch=epoch)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.val_set, shuffle=False)
