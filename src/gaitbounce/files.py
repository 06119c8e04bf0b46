"""Writing files: atomic writes, the text of JSON and CSV outputs, and file hashes.

Atomic writes: every output file is complete or absent, never half-written.

Each writer creates a temporary file in the destination's folder, writes and fsyncs it, gives it
the usual permissions (0666 minus the umask; `tempfile.mkstemp` would leave 0600), and renames it
over the destination with `os.replace`, which is atomic on POSIX file systems. A crash or SIGKILL
at any moment leaves either the old file or the new one, plus at worst a stray `.NAME.*.tmp`.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import BinaryIO

from gaitbounce.errors import GaitbounceError

__all__ = [
    "csv_text",
    "file_sha256",
    "json_text",
    "number_text",
    "write_bytes",
    "write_or_raise",
    "write_text",
    "write_with",
]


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


def write_or_raise(
    path: str | Path,
    data: str | bytes | Callable[[BinaryIO], object],
    error: type[GaitbounceError] = GaitbounceError,
) -> Path:
    """Atomically write text (UTF-8), bytes or `write(handle)` output to `path`.

    Raises:
        GaitbounceError: (`error`) the folder cannot be created or the file written; the
            message names the path and the reason (the destination is left untouched).

    """
    try:
        if isinstance(data, str):
            return write_text(path, data)
        if isinstance(data, bytes):
            return write_bytes(path, data)
        return write_with(path, data)
    except OSError as err:
        raise error(f"cannot write {path}: {err}") from err


def json_text(data: object) -> str:
    """Indented JSON text with a final newline; NaN and infinity are refused (not JSON)."""
    return json.dumps(data, indent=2, sort_keys=False, allow_nan=False) + "\n"


def non_finite_as_none(value: object) -> object:
    """`value` with every NaN or infinite float, at any depth of dicts and lists, as None.

    JSON has no NaN or infinity (`json_text` refuses them); an undefined statistic (an sd of
    one value, a p-value of ties) or a missing measurement is written as null instead.
    """
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: non_finite_as_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [non_finite_as_none(v) for v in value]
    return value


def csv_text(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """CSV text: the header row, then the rows (Unix line ends)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def file_sha256(path: str | Path) -> str:
    """SHA-256 hex digest of a file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def number_text(fmt: str, value: float) -> str:
    """`fmt.format(value)` without the sign of a value that rounds to zero ("-0.0" -> "0.0")."""
    text = fmt.format(value)
    return text[1:] if text.startswith("-") and not text.strip("-0.e+") else text
