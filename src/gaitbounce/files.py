"""Atomic file writes: every output file is complete or absent, never half-written.

Each writer creates a temporary file in the destination's folder, writes and fsyncs it, gives it
the usual permissions (0666 minus the umask; `tempfile.mkstemp` would leave 0600), and renames it
over the destination with `os.replace`, which is atomic on POSIX file systems. A crash or SIGKILL
at any moment leaves either the old file or the new one, plus at worst a stray `.NAME.*.tmp`.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

__all__ = ["write_bytes", "write_text", "write_with"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_with(path: str | Path, write: Callable[[BinaryIO], object]) -> Path:
    """Atomically create `path` from `write(binary_file)`; returns the path.

    Raises:
        OSError: the folder cannot be created or written (the destination is left untouched).

    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Atomically write `data` to `path`."""
    return write_with(path, lambda handle: handle.write(data))


def write_text(path: str | Path, text: str) -> Path:
    """Atomically write `text` to `path` as UTF-8 (newlines kept as given)."""
    return write_bytes(path, text.encode("utf-8"))
