"""Atomic file writes: a killed run leaves the old file or none, never half of a new one."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from springmesh.errors import ParameterError

NAME_MAX = 255  # bytes in one file name, on every common file system


def check_writable(
    path: str | os.PathLike, suffixes: tuple[str, ...] = (), name: str = "out"
) -> Path:
    """Check an output file before a long run: its suffix (one of ``suffixes``, if given),
    its name, and a folder that exists and can be written; a ParameterError says which."""
    p = Path(path)
    if suffixes and p.suffix.lower() not in suffixes:
        raise ParameterError(name, str(p), "suffix must be one of " + ", ".join(suffixes))
    if len(os.fsencode(p.name)) > NAME_MAX:
        raise ParameterError(name, str(p)[:60] + "...", f"file name longer than {NAME_MAX} bytes")
    if p.is_dir():
        raise ParameterError(name, str(p), "is a folder: give a file name")
    folder = p.parent
    if not folder.exists():
        raise ParameterError(name, str(p), f"folder {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise ParameterError(name, str(p), f"{str(folder)!r} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ParameterError(name, str(p), f"folder {str(folder)!r} cannot be written")
    return p


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success it replaces ``path`` in one rename.
    The folder must exist (nothing is created behind the caller's back)."""
    path = check_writable(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as e:  # /proc, a full disk, a read-only mount ...
        raise ParameterError("out", str(path), f"cannot be written: {e.strerror}") from None
    try:
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_open(path, "w") as f:
        f.write(text)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_open(path, "wb") as f:
        f.write(data)
