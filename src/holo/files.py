"""Files holo writes and reads: atomic writes, and checkpoints read as data.

Writing: a complete file appears under its name, or nothing does.

Every file holo writes goes through ``atomic_path`` (or ``atomic_write``): the content is written to a
temporary name in the destination folder, given the permissions a normally created file gets (0666
minus the user's umask; ``mkstemp`` alone would leave 0600), and renamed into place.
"""

from __future__ import annotations

import fcntl
import os
import pickle
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

import torch
from omegaconf import DictConfig

from holo.config import from_container
from holo.errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def nearest_existing(path: str | Path) -> Path:
    """``path`` made absolute, or its nearest ancestor that exists (where a write to it would land)."""
    path = Path(path).absolute()
    return next(p for p in (path, *path.parents) if p.exists())


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix) to write to; it replaces ``path`` when the
    block completes and is removed when it raises."""
    path = Path(path)
    existing = nearest_existing(path.parent)
    if not existing.is_dir():
        raise InputError(f"cannot write {path}: {existing} is not a directory")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f"{path.suffix}", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:
        if exc.filename not in (None, tmp):
            raise
        # A full disk (or the like) while writing: name the file the user asked for, not the temporary.
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
    finally:
        Path(tmp).unlink(missing_ok=True)


def atomic_write(path: str | Path, write: Callable[[BinaryIO], object]) -> None:
    """Call ``write(file)`` on a binary file that becomes ``path`` once written and flushed to disk."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())


@contextmanager
def exclusive_lock(path: str | Path, busy: str, remove: bool = False) -> Iterator[None]:
    """Hold an exclusive lock on the file ``path`` for the block (released when the process exits, so
    a killed holder does not block the next run); another holder -> ``InputError(busy)``. ``remove``:
    delete the lock file afterwards (one that sits beside a user's folder)."""
    path = Path(path)
    with open(path, "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            raise InputError(busy) from exc
        try:
            yield
        finally:
            if remove:
                path.unlink(missing_ok=True)


def read_checkpoint(path: str | Path, map_location: str = "cpu") -> tuple[dict, DictConfig]:
    """(the checkpoint dict, its stored config). Loaded with ``weights_only=True``: a checkpoint is data,
    and a pickle that would build other objects (and so could run code) is refused."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        if "Unsupported global" not in str(exc):  # not a pickle that names code: just not a checkpoint
            raise InputError(f"{path} is not a holo checkpoint (not a readable torch file)") from exc
        raise InputError(
            f"{path} was refused: it holds objects other than tensors and plain data, and loading it could "
            f"run code ({str(exc).splitlines()[0][:200]})"
        ) from exc
    except (RuntimeError, EOFError, OSError) as exc:
        raise InputError(f"{path} is not a holo checkpoint: {exc}") from exc
    try:
        saved = from_container(ckpt["hyper_parameters"]["cfg"], f"checkpoint {path}")
        if not isinstance(ckpt["state_dict"], dict):
            raise TypeError("state_dict is not a dict")
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        raise InputError(f"{path} is not a holo checkpoint: {exc!r}") from exc
    return ckpt, saved
