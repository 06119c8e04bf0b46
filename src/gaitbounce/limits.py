"""Resource bounds on every input that sizes an allocation, and bounded file reading.

A bad input must fail with a clear error where it enters, never as a silent 50 GB allocation:
a population of 10^9 gaits, a joint speed of 10^-6 rad/s (a cycle of hours sampled at 10 kHz)
or a multi-gigabyte "URDF" would otherwise run the machine out of memory. The limits below are
far above anything the paper's experiment needs (40 gaits x ~500 samples x 6 soils) and far below
what would exhaust a 24 GB machine; each check raises `ConfigError` naming the limit.

=========================  =============  ===================================================
limit                      value          checked in
=========================  =============  ===================================================
`MAX_FILE_BYTES`           10 MiB         URDF, SRDF, gait JSON, soil TOML/CSV (`read_text`)
`MAX_POPULATION`           100,000        `Evaluator.evaluate` (gaits per call)
`MAX_SAMPLES_PER_GAIT`     100,000        `Evaluator.evaluate` (f x cycle duration + 1)
`MAX_BATCH_SAMPLES`        50,000,000     `Evaluator.evaluate` (P x S, padded; intermediates)
`MAX_SOIL_BATCH_SAMPLES`   200,000,000    `Evaluator.evaluate` (T x P x S with intermediates;
                                          T x P x 128 spectra always)
`MAX_SOILS`                256            `Evaluator` (T), `load_soils` (soils in one file)
`MAX_GENE_ABS_DEG`         3,600          `validate_genomes`, `Gait.from_dict` (|gene|, deg)
`MAX_URDF_NUMBER`          1e6            `Robot.from_urdf_string` (|number| in the URDF, SI)
=========================  =============  ===================================================

At the batch limits the evaluator's largest arrays, made only when it keeps the intermediates,
are (P x S x 3) float64 joint angles, 1.2 GB, and one (T x P x S) float64 bounce array, 1.6 GB;
without them the compiled loop works gait by gait (buffers of one gait's samples per soil) and
the largest array is the (T x P x 128) spectra.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from gaitbounce.errors import ConfigError, GaitbounceError

__all__ = [
    "MAX_BATCH_SAMPLES",
    "MAX_FILE_BYTES",
    "MAX_GENE_ABS_DEG",
    "MAX_POPULATION",
    "MAX_SAMPLES_PER_GAIT",
    "MAX_SOILS",
    "MAX_SOIL_BATCH_SAMPLES",
    "MAX_URDF_NUMBER",
    "check_population",
    "check_soil_batch",
    "check_soil_count",
    "read_text",
]

MAX_FILE_BYTES = 10 * 1024 * 1024
"""Largest URDF, SRDF, gait or soil file read, bytes (10 MiB; the shipped URDF is 9 kB)."""

MAX_POPULATION = 100_000
"""Most gaits in one `Evaluator.evaluate` call (the GA's population limit too)."""

MAX_SAMPLES_PER_GAIT = 100_000
"""Most samples in one gait cycle, floor(T f) + 1: 2000 s at the default 50 Hz."""

MAX_BATCH_SAMPLES = 50_000_000
"""Most samples in one batch evaluated with its intermediates, P x S (S = the longest gait's
samples; rows are padded)."""

MAX_SOIL_BATCH_SAMPLES = 200_000_000
"""Most soil values of one evaluated batch: T x P x S with the intermediates (the padded bounce
and sinkage arrays), and T x P x 128 (the spectra) always."""

MAX_SOILS = 256
"""Most soils an evaluator compares (T), and most soils in one user soil file."""

MAX_GENE_ABS_DEG = 3600
"""Largest |gene| in a genome, deg (ten turns; every joint range spans at most one)."""

MAX_URDF_NUMBER = 1.0e6
"""Largest |value| of any number in a URDF (m, rad, kg, kg m^2, N m, rad/s)."""


def read_text(
    path: str | Path,
    what: str,
    error: type[GaitbounceError],
    max_bytes: int = MAX_FILE_BYTES,
) -> str:
    """Read a UTF-8 text file of bounded size.

    Only regular files are read (not a FIFO or a device such as /dev/zero, which never ends),
    and never more than `max_bytes` + 1 bytes, whatever the file claims its size is.

    Args:
        path: the file.
        what: what the file is, for messages ("URDF", "gait file").
        error: the error raised when the file is missing, unreadable or not UTF-8.
        max_bytes: size limit, bytes.

    Returns:
        The file's text.

    Raises:
        ConfigError: the file is larger than `max_bytes`.
        GaitbounceError: (`error`) the file is missing, not a regular file, unreadable or
            not valid UTF-8.

    """
    path = Path(path)
    try:
        info = path.stat()
    except (OSError, ValueError) as err:
        raise error(f"cannot read {what} {path}: not found ({err})") from err
    if not stat.S_ISREG(info.st_mode):
        raise error(f"cannot read {what} {path}: not a regular file")
    if info.st_size > max_bytes:
        raise ConfigError(_too_large(what, path, info.st_size, max_bytes))
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except OSError as err:
        raise error(f"cannot read {what} {path}: {err}") from err
    if len(data) > max_bytes:
        raise ConfigError(_too_large(what, path, len(data), max_bytes))
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"cannot read {what} {path}: not valid UTF-8 text: {err}") from err


def _too_large(what: str, path: Path, size: int, max_bytes: int) -> str:
    return (
        f"{what} {path} is too large ({size} bytes or more); the limit is {max_bytes} bytes "
        f"(gaitbounce.limits.MAX_FILE_BYTES)"
    )


def check_population(count: int) -> None:
    """Raise `ConfigError` when `count` gaits exceed `MAX_POPULATION`."""
    if count > MAX_POPULATION:
        raise ConfigError(
            f"{count} gaits in one batch exceed the limit of {MAX_POPULATION} "
            f"(gaitbounce.limits.MAX_POPULATION); evaluate them in smaller batches"
        )


def check_soil_batch(count: int, what: str) -> None:
    """Raise `ConfigError` when `count` values of a soil batch (`what`) exceed the limit."""
    if count > MAX_SOIL_BATCH_SAMPLES:
        raise ConfigError(
            f"{what}: {count} values exceed the limit of {MAX_SOIL_BATCH_SAMPLES} "
            f"(gaitbounce.limits.MAX_SOIL_BATCH_SAMPLES); evaluate smaller batches or fewer soils"
        )


def check_soil_count(count: int, where: str = "the evaluator") -> None:
    """Raise `ConfigError` when `count` soils exceed `MAX_SOILS`."""
    if count > MAX_SOILS:
        raise ConfigError(
            f"{where}: {count} soils exceed the limit of {MAX_SOILS} (gaitbounce.limits.MAX_SOILS)"
        )
