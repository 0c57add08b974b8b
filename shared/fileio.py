"""Atomic writes of local files: the one helper every cache, record and catalogue writer uses.

A reader sees either the old file or the whole new one, never a partial write: the data goes to a
temporary sibling ``.NAME.PID-XXXXXXXX.tmp`` (unique per process and thread, in the same folder so that
the rename stays on one file system) which ``os.replace`` then moves over ``NAME``. On an error the
temporary file is removed and ``NAME`` is left as it was.

Remote (fsspec/S3) writes need none of this: one PUT (``fs.pipe_file``) appears whole or not at all.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "temporary_sibling"]


def temporary_sibling(path: str | os.PathLike[str]) -> Path:
    """A fresh temporary name beside ``path``: ``.NAME.PID-XXXXXXXX.tmp`` (a dot first, .tmp last)."""
    target = Path(path)
    return target.with_name(f".{target.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, fsync: bool = False) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` atomically.

    For writers that take a file name or an open file (``np.savez`` wants a handle: it appends
    ``.npz`` to a name without it). ``fsync=True`` flushes the data to disk before the rename.
    """
    target = Path(path)
    tmp = temporary_sibling(target)
    try:
        yield tmp
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, fsync: bool = False) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`); the folder must exist."""
    with atomic_path(path, fsync=fsync) as tmp, open(tmp, "wb") as handle:
        handle.write(data)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, fsync: bool = False) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_path`); the folder must exist."""
    atomic_write_bytes(path, text.encode("utf-8"), fsync=fsync)
