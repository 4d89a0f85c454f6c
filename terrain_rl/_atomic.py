"""Atomic writes: every file terrain_rl writes appears complete or not at all.

A writer gets a temporary file in the destination's own folder (so the final ``os.replace`` is a rename on one
file system), fsyncs it, renames it over the destination and fsyncs the folder. A crash or an exception at any
point leaves the previous file, or none, and no temporary behind. Writing through a file object also means
numpy writes exactly the named file (``np.savez`` appends ``.npz`` to a bare path without it).
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import InputError


def check_writable(path, *, what: str = "output") -> Path:
    """Refuse, before any work, a ``path`` that names a folder or lies under a file; returns it as a Path.

    Missing parent folders are fine (writers create them): the nearest existing ancestor must be a writable
    folder.
    """
    path = Path(path)
    if str(path) in ("", "."):
        raise InputError(f"the {what} path is empty; name a file")
    if path.is_dir():
        raise InputError(f"{what} {path} is a folder; name a file inside it (e.g. {path / 'out.npz'})")
    ancestor = path.parent
    while not ancestor.exists():
        if ancestor.parent == ancestor:
            break
        ancestor = ancestor.parent
    if ancestor.exists() and not ancestor.is_dir():
        raise InputError(f"cannot write {what} {path}: {ancestor} is a file, not a folder")
    if ancestor.exists() and not os.access(ancestor, os.W_OK | os.X_OK):
        raise InputError(f"cannot write {what} {path}: no write permission in {ancestor}")
    return path


@contextmanager
def atomic_file(path, mode: str = "wb", *, encoding: str | None = None):
    """Yield a file object whose contents replace ``path`` only when the ``with`` block completes."""
    with atomic_path(path) as temporary, open(temporary, mode, encoding=encoding) as handle:
        yield handle


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path`` (same suffix, for writers that want a name: matplotlib, laspy);
    it replaces ``path`` once the ``with`` block completes, and is removed if the block fails."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path} is a folder; name a file to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    permissions = path.stat().st_mode & 0o777 if path.exists() else 0o644
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix or ".tmp")
    os.close(fd)
    try:
        yield Path(temporary)
        with open(temporary, "rb+") as handle:
            os.fsync(handle.fileno())
        os.chmod(temporary, permissions)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    _sync_folder(path.parent)


def _sync_folder(folder: Path) -> None:
    """fsync the folder so the rename itself survives a power cut (not possible on every platform)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_bytes_atomic(path, data: bytes) -> Path:
    with atomic_file(path, "wb") as handle:
        handle.write(data)
    return Path(path)


def write_text_atomic(path, text: str) -> Path:
    with atomic_file(path, "w", encoding="utf-8") as handle:
        handle.write(text)
    return Path(path)


def save_npz_atomic(path, arrays: dict, *, compressed: bool = True) -> Path:
    """``np.savez(_compressed)`` of ``arrays`` to exactly ``path``, atomically."""
    save = np.savez_compressed if compressed else np.savez
    with atomic_file(path, "wb") as handle:
        save(handle, **arrays)
    return Path(path)


def save_figure(fig, path, **savefig_kwargs) -> Path:
    """``fig.savefig`` to exactly ``path`` (format from its extension), atomically."""
    path = Path(path)
    with atomic_path(path) as temporary:
        fig.savefig(temporary, format=path.suffix.lstrip(".").lower() or None, **savefig_kwargs)
    return path
