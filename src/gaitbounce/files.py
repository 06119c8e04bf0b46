"""Writing files: atomic writes, one writer per folder, the text of outputs, and hashes.

Atomic writes: every output file is complete or absent, never half-written.

Each writer creates a temporary file in the destination's folder, writes and fsyncs it, gives it
the usual permissions (0666 minus the umask; `tempfile.mkstemp` would leave 0600), and renames it
over the destination with `os.replace`, which is atomic on POSIX file systems. A crash or SIGKILL
at any moment leaves either the old file or the new one, plus at worst a stray `.NAME.*.tmp`.

One writer per folder: `folder_lock` holds an advisory lock (`fcntl.flock`) on `LOCK_FILE`
inside a results folder for as long as a command writes it; a second process asking for it gets
`FolderInUseError` at once, before it has changed anything. The lock is the kernel's, so it
goes with its process however that process ends (a SIGKILL included): no stale lock is left.
The lock file itself stays (removing it would let a third process lock a new file while the
second still holds the old one); it holds the holder's pid, for the refusal's message.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import functools
import hashlib
import inspect
import io
import json
import math
import os
import re
import stat
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import BinaryIO, ParamSpec, TypeVar

from gaitbounce.errors import FolderInUseError, GaitbounceError

__all__ = [
    "LOCK_FILE",
    "csv_text",
    "document_sha256",
    "file_sha256",
    "folder_lock",
    "holds_folder_lock",
    "is_empty_folder",
    "json_text",
    "number_text",
    "printable",
    "write_bytes",
    "write_or_raise",
    "write_text",
    "write_with",
    "written_files",
]

LOCK_FILE = ".gaitbounce.lock"
"""The lock file `folder_lock` creates in a results folder (hidden; never an output)."""

_P = ParamSpec("_P")
_R = TypeVar("_R")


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


def document_sha256(doc: object) -> str:
    """SHA-256 hex digest of `json_text(doc)`: the hash a JSON document records of itself."""
    return hashlib.sha256(json_text(doc).encode("utf-8")).hexdigest()


def printable(text: object) -> str:
    r"""`text` safe to print on a terminal: unprintable characters written as escapes.

    Every character that is not printable (control characters such as ESC, lone surrogates,
    bidirectional overrides, line separators) is written as its Python escape (`\x1b`,
    `\ud800`, `\u202e`); newlines and tabs are kept.
    """
    out = []
    for char in str(text):
        if char.isprintable() or char in "\n\t":
            out.append(char)
        else:
            out.append(char.encode("unicode_escape", "backslashreplace").decode("ascii"))
    return "".join(out)


# ------------------------------------------------------------------------------ folder lock
_held: dict[tuple[int, int], tuple[int, int, int]] = {}  # (dev, ino) -> (thread, depth, fd)
_held_guard = threading.Lock()


@contextlib.contextmanager
def folder_lock(folder: str | Path) -> Iterator[Path]:
    """Hold the results folder's lock (created, with the folder, if missing) while inside.

    Re-entrant in the thread that holds it (a sweep holds its folder while a run inside it
    holds the run's); any other holder, another process above all, is refused at once. A folder
    the lock created is removed again when the body fails before writing anything into it.

    Raises:
        FolderInUseError: another process (or thread) holds the lock; the message names its
            pid. Nothing in the folder has been changed.
        GaitbounceError: the folder or its lock file cannot be created or locked (a read-only
            folder, a file system without locks).

    """
    folder = Path(folder)
    path = folder / LOCK_FILE
    if folder.exists() and not folder.is_dir():
        raise GaitbounceError(f"--out {folder} exists and is not a folder")
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as err:
        raise GaitbounceError(f"cannot lock {folder}: {err}") from err
    info = os.fstat(fd)
    key = (info.st_dev, info.st_ino)
    me = threading.get_ident()
    with _held_guard:
        held = _held.get(key)
        if held is not None and held[0] == me:
            _held[key] = (me, held[1] + 1, held[2])
            os.close(fd)
            fd = -1
    if fd == -1:
        try:
            yield folder
        finally:
            with _held_guard:
                thread, depth, kept = _held[key]
                _held[key] = (thread, depth - 1, kept)
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as err:
        holder = _lock_holder(fd)
        os.close(fd)
        if isinstance(err, BlockingIOError) or holder:
            raise FolderInUseError(
                f"{folder} is in use by another gaitbounce command ({holder or 'pid unknown'}); "
                "wait for it to finish or stop it, or choose another folder"
            ) from None
        raise GaitbounceError(f"cannot lock {folder}: {err}") from err
    failed = True
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        with _held_guard:
            _held[key] = (me, 1, fd)
        yield folder
        failed = False
    finally:
        with _held_guard:
            _held.pop(key, None)
        if created and failed:  # a command that failed at once leaves no folder behind
            with contextlib.suppress(OSError):
                if [item.name for item in folder.iterdir()] == [LOCK_FILE]:
                    path.unlink()
                    folder.rmdir()
        os.close(fd)  # releases the lock


def _lock_holder(fd: int) -> str:
    """'pid N' as the holder wrote it into the lock file, or '' when unreadable."""
    try:
        text = os.pread(fd, 32, 0).decode("ascii").strip()
    except (OSError, UnicodeDecodeError):
        return ""
    return f"pid {text}" if text.isdigit() else ""


def holds_folder_lock(param: str) -> Callable[[Callable[_P, _R]], Callable[_P, _R]]:
    """Decorator: run the function holding `folder_lock` on its folder argument `param`."""

    def decorate(func: Callable[_P, _R]) -> Callable[_P, _R]:
        signature = inspect.signature(func)

        @functools.wraps(func)
        def locked(*args: _P.args, **kwargs: _P.kwargs) -> _R:
            folder = signature.bind(*args, **kwargs).arguments[param]
            with folder_lock(Path(folder)):
                return func(*args, **kwargs)

        return locked

    return decorate


def is_empty_folder(folder: str | Path) -> bool:
    """True when `folder` is missing or holds nothing but its `LOCK_FILE`."""
    folder = Path(folder)
    if not folder.is_dir():
        return True
    return all(item.name == LOCK_FILE for item in folder.iterdir())


def written_files(
    folder: str | Path, names: Sequence[str] = (), pattern: re.Pattern[str] | None = None
) -> list[Path]:
    """The entries of `folder` named `names` or matching `pattern`: what `--force` may remove.

    A symbolic link is listed as itself (`Path.unlink` removes the link, never its target);
    nothing is followed. `folder` itself must not be a link (then nothing is listed).

    Raises:
        GaitbounceError: such an entry is a folder or another non-file (the user's: kept).

    """
    folder = Path(folder)
    try:
        if not stat.S_ISDIR(os.lstat(folder).st_mode):
            return []
        entries = sorted(os.listdir(folder))
    except FileNotFoundError:
        return []
    found = []
    for name in entries:
        if name not in names and not (pattern is not None and pattern.fullmatch(name)):
            continue
        path = folder / name
        mode = os.lstat(path).st_mode
        if not (stat.S_ISREG(mode) or stat.S_ISLNK(mode)):
            raise GaitbounceError(
                f"{path} is not a file (a folder of yours?); gaitbounce writes a file there: "
                "move it away or choose another folder"
            )
        found.append(path)
    return found
