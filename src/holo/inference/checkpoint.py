"""Checkpoints for inference, without Lightning: read one safely, recover its config, build its model
(or a config's model with the BEV network it names), slim it for shipping."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from torch import nn

from holo.config import grids
from holo.errors import InputError
from holo.files import atomic_path, read_checkpoint
from holo.geometry import GridSpec
from holo.models import build_model
from holo.models.bev import BEVPerception, build_bev
from holo.models.kinds import LocalizationModel

#: Config sections that must match between a checkpoint and the evaluation config. The grids and data
#: settings may differ (e.g. the BEV resolution of the cross-resolution table): the weights do not
#: depend on them, the homography does.
ARCH_SECTIONS = ("model",)


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out |= _flatten(v, f"{prefix}{k}.")
        else:
            out[f"{prefix}{k}"] = v
    return out


#: Keys listed first when a checkpoint and a config differ: they say which model it is at all.
KEY_FIELDS = ("model.name", "model.bev_input", "model.feature_dim", "model.estimator.head")
#: Model keys that change inference but not the weights: they may differ between checkpoint and config.
RUNTIME_MODEL_KEYS = ("model.coarse.",)


#: Config keys that name the weights a new model starts from (a file, a download): a checkpoint's own
#: weights replace them, so loading one reads none of them.
INITIAL_WEIGHTS = ("model.image_backbone.weights", "model.map_encoder.weights")


def without_initial_weights(cfg: DictConfig) -> DictConfig:
    """``cfg`` with ``INITIAL_WEIGHTS`` unset, to build a model whose weights come from a checkpoint."""
    cfg = cfg.copy()
    for key in INITIAL_WEIGHTS:
        if OmegaConf.select(cfg, key) is not None:
            OmegaConf.update(cfg, key, None)
    return cfg


def checkpoint_config(path: str | Path) -> DictConfig:
    """The full config a checkpoint was trained with (struct mode, so overrides are checked), for
    evaluating it on another dataroot without its YAML: ``holo eval --checkpoint CKPT data.dataroot=DIR``.
    Keys the checkpoint predates get the schema's defaults."""
    return read_checkpoint(path)[1]


def load_model(
    path: str | Path, cfg: DictConfig | None = None, map_location: str = "cpu"
) -> tuple[nn.Module, DictConfig]:
    """(the model of a checkpoint, in eval mode; the config it is built with). With ``cfg``: refuse a
    checkpoint whose ``model`` section differs (naming the keys) and build it for ``cfg``'s grids and
    data settings. No Lightning: this is all inference needs."""
    path = Path(path)
    ckpt, saved = read_checkpoint(path, map_location)
    # The pose decoder's depth follows the BEV grid in pixels: another grid is another set of weights.
    grid_hint = (
        " (the pose decoder's depth follows the BEV grid size in pixels: train a model for this grid, e.g. "
        "holo train CONFIG grid.bev.mpp=...)"
        if cfg is not None and OmegaConf.to_container(cfg.grid) != OmegaConf.to_container(saved.grid)
        else ""
    )
    if cfg is not None:
        a = _flatten({s: OmegaConf.to_container(saved[s]) for s in ARCH_SECTIONS if s in saved})
        # A value that follows a data setting (an interpolation) is the checkpoint's: its model is built
        # with the value it was trained with, so a config at another prior range still matches.
        b = _flatten({s: OmegaConf.to_container(cfg[s]) for s in ARCH_SECTIONS if s in cfg})
        b = {k: v for k, v in b.items() if not (isinstance(v, str) and v.startswith("${"))}
        diff = sorted(
            (
                k
                for k in b
                if a.get(k) != b[k]
                and not k.endswith(".weights")
                and not any(k.startswith(p) for p in RUNTIME_MODEL_KEYS)
            ),
            key=lambda k: (k not in KEY_FIELDS, k),  # what names the model first
        )
        if diff:
            shown = ", ".join(f"{k} (checkpoint {a.get(k)!r}, config {b.get(k)!r})" for k in diff[:6])
            more = f", and {len(diff) - 6} more" if len(diff) > 6 else ""
            raise InputError(f"checkpoint {path} was trained with another config: {shown}{more}")
        saved = OmegaConf.merge(saved, {"grid": cfg.grid, "data": cfg.data})
        saved = OmegaConf.merge(saved, {"model": {"coarse": cfg.model.coarse}})
    model = build_model(without_initial_weights(saved))
    state = {k[len("model.") :]: v for k, v in ckpt["state_dict"].items() if k.startswith("model.")}
    if not state:
        raise InputError(f"checkpoint {path} holds no model weights")
    # A NaN weight gives a blank BEV and a finite estimate tens of metres off, with nothing to see.
    bad = next((k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()), None)
    if bad is not None:
        raise InputError(f"checkpoint {path}: weight {bad} holds NaN or infinite values")
    expected = model.state_dict()
    missing, extra = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    if missing or extra:
        what = [f"lacks {len(missing)} weight(s) of this model, e.g. {missing[0]}"] if missing else []
        what += (
            [f"holds {len(extra)} weight(s) this model has no place for, e.g. {extra[0]}"] if extra else []
        )
        raise InputError(f"checkpoint {path} {' and '.join(what)}{grid_hint}")
    try:
        model.load_state_dict({k: v.float() if v.dtype == torch.float16 else v for k, v in state.items()})
    except RuntimeError as exc:
        raise InputError(
            f"checkpoint {path} does not fit this configuration (the pose decoder's depth follows the BEV grid "
            "size in pixels): train a model for this grid, e.g. holo train CONFIG grid.bev.mpp=..."
        ) from exc
    return model.eval(), saved


def load_bev(path: str, bev_grid: GridSpec, image_size: tuple[int, ...]) -> BEVPerception:
    """The BEV perception part of a trained camera checkpoint, checked against this config's grid.

    Only the ``model.bev.*`` weights are loaded (into the BEV module built from the checkpoint's own
    config), so checkpoints whose pose estimator differs from today's code still serve.
    """
    if not Path(path).is_file():
        raise InputError(f"model.template.bev_checkpoint {path} does not exist")
    try:
        ckpt, saved = read_checkpoint(path)
    except InputError as exc:
        raise InputError(f"model.template.bev_checkpoint: {exc}") from exc
    state = ckpt["state_dict"]
    if saved.model.name == "template" or saved.model.bev_input != "camera":
        raise InputError(f"model.template.bev_checkpoint {path}: not a camera-BEV holo checkpoint")
    if grids(saved)[0] != bev_grid:
        raise InputError(
            f"model.template.bev_checkpoint {path}: BEV grid {grids(saved)[0]} differs from {bev_grid}"
        )
    bev = build_bev(without_initial_weights(saved))
    if tuple(bev.image_size) != tuple(image_size):
        raise InputError(
            f"model.template.bev_checkpoint {path}: image size {bev.image_size} differs from data.image_size {image_size}"
        )
    prefix = "model.bev."
    weights = {
        k[len(prefix) :]: v.float() if v.dtype == torch.float16 else v
        for k, v in state.items()
        if k.startswith(prefix)
    }
    try:
        bev.load_state_dict(weights)
    except RuntimeError as exc:
        raise InputError(f"model.template.bev_checkpoint {path}: BEV weights do not fit: {exc}") from exc
    for p in bev.parameters():
        p.requires_grad_(False)
    return bev.eval()


def build_from_config(cfg: DictConfig) -> LocalizationModel:
    """The untrained model of ``cfg``; a template matcher on a camera BEV gets the BEV network of its
    ``model.template.bev_checkpoint``."""
    bev = None
    if cfg.model.name == "template" and cfg.model.template.bev_checkpoint:
        if cfg.model.bev_input != "camera":
            raise InputError("model.template.bev_checkpoint is a camera BEV: it needs model.bev_input=camera")
        bev = load_bev(str(cfg.model.template.bev_checkpoint), grids(cfg)[0], tuple(cfg.data.image_size))
    return build_model(cfg, template_bev=bev)


def slim_checkpoint(src: str | Path, dst: str | Path, half: bool = True) -> Path:
    """An inference checkpoint: weights (float16 by default: half the size) and config, no optimizer
    state. It loads like a training checkpoint (weights are cast back to float32 on load)."""
    ckpt, _ = read_checkpoint(src)
    state = {k: (v.half() if half and v.is_floating_point() else v) for k, v in ckpt["state_dict"].items()}
    slim = {
        "state_dict": state,
        "hyper_parameters": ckpt["hyper_parameters"],
        "global_step": ckpt.get("global_step"),
        "holo_slim": True,
    }
    dst = Path(dst)
    with atomic_path(dst) as tmp:
        torch.save(slim, tmp)
    return dst
