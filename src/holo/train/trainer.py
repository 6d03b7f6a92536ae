"""Trainer set-up (Lightning): checkpoints every N steps + ``last`` (atomic), TensorBoard + CSV logs,
progress bar, validation every K steps, DDP across devices and nodes, mixed precision, resume."""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.fabric.plugins.environments import SLURMEnvironment, TorchElasticEnvironment
from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint, TQDMProgressBar
from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger
from lightning.pytorch.plugins.io import TorchCheckpointIO
from lightning.pytorch.utilities.exceptions import SIGTERMException
from omegaconf import DictConfig

from holo.data.datamodule import HoloDataModule, require_dataroot
from holo.errors import InputError, Interrupted
from holo.files import atomic_path, exclusive_lock, read_checkpoint
from holo.log import progress_enabled
from holo.train.module import BEV_STAGES, HoloModule, submodule

log = logging.getLogger(__name__)


class AtomicCheckpointIO(TorchCheckpointIO):
    """Writes a checkpoint to a temporary name in the same folder, then renames it into place."""

    def save_checkpoint(self, checkpoint, path, storage_options=None) -> None:
        with atomic_path(path) as tmp:
            super().save_checkpoint(checkpoint, tmp, storage_options)


class SaveOnStop(L.Callback):
    """Saves ``last.ckpt`` at the end of the step during which a SIGTERM (Lightning stops the run right
    after it) or the first Ctrl-C arrived (this callback stops it), in the same loop state as the
    periodic checkpoints, so ``--resume`` continues. A second Ctrl-C stops at once, unsaved."""

    def __init__(self, last: Path) -> None:
        self.last = last
        self.interrupted = False
        self._previous: Any = None

    def _on_sigint(self, signum: int, frame: object) -> None:
        if self.interrupted:
            raise KeyboardInterrupt
        self.interrupted = True

    def on_train_start(self, trainer: L.Trainer, *args: object) -> None:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)

    def on_train_batch_end(self, trainer: L.Trainer, *args: object) -> None:
        if trainer.received_sigterm or self.interrupted:
            trainer.save_checkpoint(self.last)
        if self.interrupted:
            trainer.should_stop = True

    def teardown(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


def _strategy(cfg: DictConfig, multi: bool) -> str:
    s = cfg.train.strategy
    if s == "auto" and multi:
        s = "ddp"
    if s == "ddp" and cfg.train.stage in BEV_STAGES:
        # The BEV and search stages leave the map encoder and estimator without gradients, which plain DDP refuses.
        s = "ddp_find_unused_parameters_true"
    return s


def build_trainer(cfg: DictConfig, run_dir: Path) -> L.Trainer:
    t = cfg.train
    devices = t.devices
    num_nodes = t.num_nodes
    multi = num_nodes > 1 or (devices not in (1, "1", "auto") and devices != [0])
    ckpt = ModelCheckpoint(
        dirpath=run_dir / "checkpoints",
        filename="step{step:07d}",
        auto_insert_metric_name=False,
        every_n_train_steps=t.ckpt_every,
        save_top_k=-1,
        save_last=True,
        # check_run_dir refuses a second training in a run dir, so an existing last.ckpt (saved by
        # SaveOnStop, or by the run being resumed) is this run's own: overwrite it, never "last-v1".
        enable_version_counter=False,
    )
    return L.Trainer(
        default_root_dir=run_dir,
        max_steps=t.steps,
        accelerator=t.accelerator,
        devices=devices,
        num_nodes=num_nodes,
        strategy=_strategy(cfg, multi),
        precision=t.precision,
        gradient_clip_val=t.grad_clip,
        accumulate_grad_batches=t.accumulate,
        val_check_interval=t.val_every,
        check_val_every_n_epoch=None,
        limit_val_batches=t.limit_val_batches,
        log_every_n_steps=t.log_every,
        num_sanity_val_steps=0,
        reload_dataloaders_every_n_epochs=1,
        use_distributed_sampler=False,  # EpochSampler splits by rank itself and stays resumable
        deterministic=t.deterministic,
        # A bar on a terminal; in a log file one line per log_every steps instead of carriage returns.
        enable_progress_bar=progress_enabled(),
        callbacks=[
            ckpt,
            SaveOnStop(run_dir / "checkpoints" / "last.ckpt"),
            LearningRateMonitor("step"),
            TQDMProgressBar(refresh_rate=t.log_every)
            if progress_enabled()
            else StepLog(t.log_every, t.steps),
        ],
        logger=[
            # One log version per launch: a resumed run adds a version instead of overwriting the logs.
            TensorBoardLogger(run_dir, name="tb"),
            CSVLogger(run_dir, name="csv"),
        ],
        plugins=[AtomicCheckpointIO()],
    )


class StepLog(L.Callback):
    """Training progress as log lines (``holo`` logger, INFO): every ``every`` steps the step, the
    loss and the time per step, for a terminal-less run."""

    def __init__(self, every: int, steps: int) -> None:
        self.every, self.steps, self._t0, self._step0 = max(1, int(every)), int(steps), None, 0

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        step = trainer.global_step
        if self._t0 is None:
            self._t0, self._step0 = time.perf_counter(), step
            return
        if step % self.every:
            return
        loss = trainer.callback_metrics.get("train/loss")
        per_step = (time.perf_counter() - self._t0) / max(step - self._step0, 1)
        loss_text = "" if loss is None else f", loss {float(loss):.4g}"
        log.info(f"step {step}/{self.steps}{loss_text}, {per_step:.2f} s/step")

    def on_validation_end(self, trainer, pl_module) -> None:
        if trainer.sanity_checking:
            return
        shown = {k: float(v) for k, v in trainer.callback_metrics.items() if k in ("val/R@2m", "val/ape_m")}
        if shown:
            log.info(
                f"step {trainer.global_step} validation: "
                + ", ".join(f"{k} {v:.3g}" for k, v in shown.items())
            )


def check_train_section(t: DictConfig) -> None:
    """Refuse, by key, the ``train`` values that would fail later with a traceback or train on NaN."""
    ranges = {
        "lr": (t.lr, 0.0, math.inf, True),
        "weight_decay": (t.weight_decay, 0.0, math.inf, False),
        "grad_clip": (t.grad_clip, 0.0, math.inf, False),
        "pct_start": (t.pct_start, 0.0, 1.0, True),
        "batch_size": (t.batch_size, 1, math.inf, False),
        "accumulate": (t.accumulate, 1, math.inf, False),
        "num_workers": (t.num_workers, 0, math.inf, False),
        "threads": (1 if t.threads is None else t.threads, 1, math.inf, False),
    }
    for key, (value, low, high, open_low) in ranges.items():
        ok = math.isfinite(value) and (value > low if open_low else value >= low) and value <= high
        if not ok:
            bound = f"> {low:g}" if open_low else f">= {low:g}"
            bound += f" and <= {high:g}" if high < math.inf else ""
            raise InputError(f"train.{key} must be a finite number {bound}, got {value}")


def check_run_dir(run_dir: Path, resume: bool) -> None:
    """Refuse what would silently mix two trainings in one run directory."""
    last = run_dir / "checkpoints" / "last.ckpt"
    if resume and not last.is_file():
        raise InputError(f"--resume: {last} does not exist (drop --resume to start a new training)")
    if not resume and any((run_dir / "checkpoints").glob("*.ckpt")):
        raise InputError(
            f"{run_dir} already holds a training: continue it with --resume, or choose another --run-dir"
        )


def resume_checkpoint(run_dir: Path) -> tuple[Path, DictConfig]:
    """What ``--resume`` continues from, with the config stored in it: ``last.ckpt`` or, where that
    cannot be read as a checkpoint (damaged, or a pickle that could run code), the newest step
    checkpoint that can, with a warning."""
    ckpts = run_dir / "checkpoints"
    try:
        return ckpts / "last.ckpt", read_checkpoint(ckpts / "last.ckpt")[1]
    except InputError as exc:
        problem = str(exc)
    for step in sorted(ckpts.glob("step*.ckpt"), reverse=True):
        try:
            saved = read_checkpoint(step)[1]
        except InputError:
            continue
        log.warning(f"holo train: {problem}; resuming from {step}")
        return step, saved
    raise InputError(f"--resume: {problem}, and no step checkpoint in {ckpts} can be read either")


@contextmanager
def run_dir_lock(run_dir: Path) -> Iterator[None]:
    """An exclusive lock on ``run_dir`` for the process that trains there (released when it exits)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(run_dir / ".lock", f"another training is running in {run_dir}"):
        yield


def load_init_weights(
    module: HoloModule, path: str, modules: list[str] | None = None, new: list[str] = ()
) -> None:
    """Fine-tuning: start from another run's weights (not its optimizer or schedule).

    ``modules`` (``train.init_modules``, e.g. ``[bev, map_encoder]``) takes only those sub-modules of the
    model, each of which must fit exactly, so a matcher can start from a HOLO run's perception; None
    loads the whole model. ``new`` (``train.init_new``) names prefixes of the model's weights, relative
    to the model (e.g. ``bev.backbone.fine``), that the checkpoint may lack: a branch added to a trained
    model keeps its own initialisation. A weight under those prefixes that the model holds larger (more
    map classes appended to ``map.classes``: the segmentation heads, the map embedding) takes the
    checkpoint's values in its leading block (``_grown``: zero on new inputs, its own initialisation on
    new outputs). Every other weight must be there and fit.
    """
    state = {
        k: v.float() if v.dtype == torch.float16 else v
        for k, v in read_checkpoint(path)[0]["state_dict"].items()
    }
    try:
        if modules is None:
            state = _grown(state, module.state_dict(), new)
            missing, unexpected = module.load_state_dict(state, strict=not new)
            if unexpected:
                raise RuntimeError(f"unexpected weights {sorted(unexpected)[:5]}")
            lacking = [k for k in missing if not any(k.startswith(f"model.{p}") for p in new)]
            if lacking:
                raise RuntimeError(f"missing weights {lacking[:5]} (not under train.init_new)")
            return
        for name in modules:
            sub = submodule(module.model, name, "train.init_modules")
            prefix = f"model.{name}."
            part = {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}
            if not part:
                raise InputError(f"train.init_checkpoint {path} has no weights of {name!r}")
            sub.load_state_dict(part)
    except RuntimeError as exc:
        # torch lists every mismatch on its own line; the first names the problem.
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        detail = lines[1] if len(lines) > 1 and "Error(s) in loading" in lines[0] else lines[0]
        raise InputError(f"train.init_checkpoint {path} does not fit this model: {detail}") from exc


def _grown(state: dict, own: dict, new: list[str] | tuple[str, ...]) -> dict:
    """``state`` with each weight under a ``new`` prefix that ``own`` holds larger in every dimension
    written into a copy of ``own``'s tensor (leading block); other weights as they are. A weight grown
    along its input dimension (dim 1 of a convolution or linear weight: new map classes entering the
    map encoder) is zero on the new inputs, so the grown layer computes what the checkpoint's did and the
    new inputs start to matter only as they are trained; new outputs keep their fresh initialization."""
    out = dict(state)
    for k, v in state.items():
        mine = own.get(k)
        if (
            mine is None
            or mine.shape == v.shape
            or not any(k.startswith(f"model.{p}") for p in new)
            or mine.dim() != v.dim()
            or any(a > b for a, b in zip(v.shape, mine.shape, strict=True))
        ):
            continue
        grown = mine.detach().clone()
        if v.dim() >= 2 and mine.shape[1] > v.shape[1]:
            grown[:, v.shape[1] :] = 0
        grown[tuple(slice(0, n) for n in v.shape)] = v
        out[k] = grown
    return out


def launch_rank() -> int:
    """This process's global rank in a multi-process launch, read the way Lightning's cluster
    environments read it: SLURM's ``srun`` (``SLURM_PROCID``), ``torchrun`` (``RANK``), or the workers
    that Lightning's DDP launcher starts (``LOCAL_RANK`` / ``NODE_RANK``, or ``RANK``); 0 alone."""
    if TorchElasticEnvironment.detect():
        return TorchElasticEnvironment().global_rank()
    if SLURMEnvironment.detect():
        return SLURMEnvironment().global_rank()
    ranks = [int(os.environ.get(k, "0") or 0) for k in ("RANK", "LOCAL_RANK", "NODE_RANK")]
    return next((r for r in ranks if r != 0), 0)


def train(cfg: DictConfig, run_dir: str | Path, resume: bool = False) -> Path:
    """Train (or resume from ``run_dir/checkpoints/last.ckpt``); returns the path of ``last.ckpt``."""
    run_dir = Path(run_dir)
    if cfg.seed < 0:
        raise InputError(f"seed must be >= 0, got {cfg.seed}")
    steps = cfg.train.steps
    if steps < 1 or (cfg.train.scheduler == "onecycle" and steps < 3):
        raise InputError(f"train.steps must be >= 3 with the OneCycle schedule (>= 1 without), got {steps}")
    check_train_section(cfg.train)
    require_dataroot(cfg.data)  # before Lightning starts: one line, not a log
    # Every process but the first of a launch (srun, torchrun, or Lightning's own DDP workers) shares
    # the run directory that the first one checks and locks.
    if launch_rank() != 0:
        return _train(cfg, run_dir, resume)
    check_run_dir(run_dir, resume)
    with run_dir_lock(run_dir):
        return _train(cfg, run_dir, resume)


def _train(cfg: DictConfig, run_dir: Path, resume: bool) -> Path:
    if cfg.train.threads:
        # On a shared CPU, fewer intra-op threads avoid spin-waiting when cores are oversubscribed.
        torch.set_num_threads(int(cfg.train.threads))
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    trainer = build_trainer(cfg, run_dir)
    last = run_dir / "checkpoints" / "last.ckpt"
    module = HoloModule(cfg)
    init = cfg.train.init_checkpoint
    start, saved = resume_checkpoint(run_dir) if resume and last.is_file() else (None, None)
    if saved is not None and cfg.train.scheduler == "onecycle":
        before = saved.train.steps
        if before != cfg.train.steps:
            raise InputError(
                f"--resume: train.steps={cfg.train.steps}, but {start} was trained for {before} under the "
                "OneCycle schedule, whose length is fixed (resume with the same steps)"
            )
    if init and start is None:
        load_init_weights(module, init, cfg.train.init_modules, list(cfg.train.init_new))
    if launch_rank() == 0:
        log.info(
            f"holo train: run directory {run_dir} (checkpoints {run_dir / 'checkpoints'}, logs "
            f"{run_dir / 'tb'} and {run_dir / 'csv'}){f', resuming from {start}' if start else ''}"
        )
    try:
        with warnings.catch_warnings():
            if cfg.train.freeze:  # the frozen modules' eval mode is intended (HoloModule.train)
                warnings.filterwarnings("ignore", message=r"Found \d+ module\(s\) in eval mode")
            trainer.fit(
                module,
                datamodule=HoloDataModule(cfg),
                ckpt_path=None if start is None else str(start),
            )
    except SIGTERMException as exc:
        # Lightning's SIGTERMException is a SystemExit with code 0: a killed run must not look finished.
        raise Interrupted(
            f"stopped by SIGTERM at step {trainer.global_step}; {last} saved, continue with --resume",
            exit_code=128 + 15,
        ) from exc
    stop = next(c for c in trainer.callbacks if isinstance(c, SaveOnStop))
    if stop.interrupted:
        raise Interrupted(
            f"interrupted at step {trainer.global_step}; {last} saved, continue with --resume",
            exit_code=128 + 2,
        )
    return last
