"""Resource bounds on every input that sizes an allocation, and bounded file reading.

A bad input must fail with a clear error where it enters, never as a silent 50 GB allocation:
a population of 10^9 gaits, a joint speed of 10^-6 rad/s (a cycle of hours sampled at 10 kHz)
or a multi-gigabyte "URDF" would otherwise run the machine out of memory. The limits below are
far above anything the paper's experiment needs (40 gaits x ~500 samples x 6 soils) and far below
what would exhaust a 24 GB machine; each check raises `ConfigError` naming the limit.

=============================  ===========  =============================================
limit                          value        checked in
=============================  ===========  =============================================
`MAX_FILE_BYTES`               10 MiB       URDF, SRDF, gait JSON, soil TOML/CSV, config
                                            TOML, config.json (`read_text`)
`MAX_CHECKPOINT_BYTES`         64 MiB       checkpoint/state.json and its npz (`read_bytes`)
`MAX_POPULATION`               100,000      `Evaluator.evaluate` (gaits per call)
`MAX_GENERATIONS`              10,000       `RunConfig` (generations, stall, checkpoints)
`MAX_SAMPLES_PER_GAIT`         100,000      `Evaluator.evaluate` (f x cycle duration + 1)
`MAX_BATCH_SAMPLES`            50,000,000   `Evaluator.evaluate` (P x S, padded; intermediates)
`MAX_SOIL_BATCH_SAMPLES`       200,000,000  `Evaluator.evaluate` (T x P x S with intermediates;
                                            T x P x 128 spectra always)
`MAX_SOILS`                    256          `Evaluator` (T), `load_soils` (soils in one file)
`MAX_GENE_ABS_DEG`             3,600        `validate_genomes`, `Gait.from_dict` (|gene|, deg)
`MAX_URDF_NUMBER`              1e6          `Robot.from_urdf_string` (|number| in the URDF, SI)
`MAX_URDF_LINKS`               256          the URDF's `<link>` elements (joints: one fewer)
`MAX_URDF_TREE_DEPTH`          32           joints from `body` to the deepest link
`MAX_URDF_COLLISION_SHAPES`    64           `<collision>` elements (pairs grow as its square)
`MAX_URDF_VISUAL_SHAPES`       256          `<visual>` elements
`MAX_XML_DEPTH`                32           nesting of XML elements (URDF, SRDF)
=============================  ===========  =============================================

The URDF work bounds are checked on the XML before Pinocchio sees it: Pinocchio's parser
recurses along the kinematic tree (a chain of 5,000 fixed links, 530 kB, crashed it with
SIGSEGV) and the collision pairs grow as the square of the shapes (4,000 collision links, 820
kB, took 33 s). The shipped robot has 13 links, a depth of 5, 7 collision and 9 visual shapes,
and XML nesting of 5; a URDF at every bound at once loads in 0.1 s
(tests/test_urdf_bounds.py).

Physical floors, also checked before Pinocchio: `MIN_LINK_MASS_KG` (1e-6 kg: a lighter link
made Pinocchio's centre of mass wrong, at 1e-15 kg for every link by 10 mm). Settings ranges:
`MIN_SAMPLES_PER_RAD` (5, f / omega, `EvaluatorSettings`), `MAX_ENERGY_J_PER_RAD` (1e3,
`EvaluatorSettings`), `MAX_OBJECTIVE_WEIGHT` (1e6, `RunConfig.weights`).

At the batch limits the evaluator's largest arrays, made only when it keeps the intermediates,
are (P x S x 3) float64 joint angles, 1.2 GB, and one (T x P x S) float64 bounce array, 1.6 GB;
without them the compiled loop works gait by gait (buffers of one gait's samples per soil) and
the largest array is the (T x P x 128) spectra.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

from gaitbounce.errors import ConfigError, GaitbounceError

__all__ = [
    "MAX_BATCH_SAMPLES",
    "MAX_CHECKPOINT_BYTES",
    "MAX_ENERGY_J_PER_RAD",
    "MAX_FILE_BYTES",
    "MAX_GENERATIONS",
    "MAX_GENE_ABS_DEG",
    "MAX_OBJECTIVE_WEIGHT",
    "MAX_POPULATION",
    "MAX_SAMPLES_PER_GAIT",
    "MAX_SOILS",
    "MAX_SOIL_BATCH_SAMPLES",
    "MAX_URDF_COLLISION_SHAPES",
    "MAX_URDF_LINKS",
    "MAX_URDF_NUMBER",
    "MAX_URDF_TREE_DEPTH",
    "MAX_URDF_VISUAL_SHAPES",
    "MAX_XML_DEPTH",
    "MIN_LINK_MASS_KG",
    "MIN_SAMPLES_PER_RAD",
    "check_population",
    "check_soil_batch",
    "check_soil_count",
    "parse_decimal",
    "parse_integer",
    "read_bytes",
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

MAX_CHECKPOINT_BYTES = 64 * 1024 * 1024
"""Largest checkpoint file read back by `--resume`, bytes: state.json (the history, about 0.6
kB a generation: 6 MB at `MAX_GENERATIONS`) and the npz (28 MB at `MAX_POPULATION`)."""

MAX_GENERATIONS = 10_000
"""Most generations of one run (the paper's runs have 60; state.json keeps the history)."""

MAX_URDF_LINKS = 256
"""Most `<link>` elements in a URDF (a tree: at most one joint fewer)."""

MAX_URDF_TREE_DEPTH = 32
"""Most joints between the root link and any link of a URDF."""

MAX_URDF_COLLISION_SHAPES = 64
"""Most `<collision>` elements in a URDF (Pinocchio pairs every two of them)."""

MAX_URDF_VISUAL_SHAPES = 256
"""Most `<visual>` elements in a URDF."""

MAX_XML_DEPTH = 32
"""Deepest nesting of elements in a URDF or SRDF (the shipped URDF nests 5 deep)."""

MIN_LINK_MASS_KG = 1e-6
"""Lightest link mass a URDF may give, kg (the shipped robot's lightest link is 0.01 kg)."""

MIN_SAMPLES_PER_RAD = 5.0
"""Fewest bounce samples per radian of the fastest joint's motion, f / omega, 1/rad (the default
50 Hz at 1 rad/s takes 50). Coarser sampling misses the gait: at 2 Hz and 1 rad/s the swimming
gait's energy read 2.30 J instead of 3.68 J, at 0.1 Hz every objective read 0; at 5 per rad
(50 Hz, 10 rad/s) it reads 3.40 J."""

MAX_OBJECTIVE_WEIGHT = 1e6
"""Largest `[weights]` value of an evolution run (weights of 1e308 made the fitness inf)."""

MAX_ENERGY_J_PER_RAD = 1e3
"""Largest Eq. 8 energy coefficient e_n, e_c, J/rad (the defaults are 0.1 and 0.4)."""

_BOM = "\ufeff"
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_INTEGER = re.compile(r"[+-]?[0-9]+")
_MAX_NUMBER_CHARS = 64


def read_text(
    path: str | Path,
    what: str,
    error: type[GaitbounceError],
    max_bytes: int = MAX_FILE_BYTES,
    strip_bom: bool = False,
) -> str:
    """Read a UTF-8 text file of bounded size.

    Only regular files are read (not a FIFO or a device such as /dev/zero, which never ends),
    and never more than `max_bytes` + 1 bytes, whatever the file claims its size is.

    Args:
        path: the file.
        what: what the file is, for messages ("URDF", "gait file").
        error: the error raised when the file is missing, unreadable or not UTF-8.
        max_bytes: size limit, bytes.
        strip_bom: drop a leading byte-order mark (XML allows one); otherwise a file that
            starts with one is refused with a message saying so (TOML, JSON and CSV have none).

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
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"cannot read {what} {path}: not valid UTF-8 text: {err}") from err
    if strip_bom and text.startswith(_BOM):
        return text[1:]
    if text.startswith(_BOM):
        raise error(
            f"cannot read {what} {path}: it starts with a byte-order mark (U+FEFF); "
            "save it as UTF-8 without a BOM"
        )
    return text


def read_bytes(
    path: str | Path,
    what: str,
    error: type[GaitbounceError],
    max_bytes: int,
    follow_symlinks: bool = True,
) -> bytes:
    """Read a regular file of at most `max_bytes` bytes (as `read_text`, without decoding).

    Args:
        path: the file.
        what: what the file is, for messages.
        error: the error raised when the file is missing, not a regular file, unreadable or
            larger than `max_bytes`.
        max_bytes: size limit, bytes.
        follow_symlinks: False refuses a symbolic link (for files only gaitbounce writes).

    Raises:
        GaitbounceError: (`error`) as above; the message names the path and the reason.

    """
    path = Path(path)
    try:
        info = path.stat() if follow_symlinks else path.lstat()
    except (OSError, ValueError) as err:
        raise error(f"cannot read {what} {path}: not found ({err})") from err
    if not stat.S_ISREG(info.st_mode):
        kind = "a symbolic link" if stat.S_ISLNK(info.st_mode) else "not a regular file"
        raise error(f"cannot read {what} {path}: {kind}; it must be a regular file")
    if info.st_size > max_bytes:
        raise error(_too_large(what, path, info.st_size, max_bytes, "MAX_CHECKPOINT_BYTES"))
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)
    if not follow_symlinks:
        flags |= os.O_NOFOLLOW
    try:
        fd = os.open(path, flags)
        with os.fdopen(fd, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except OSError as err:
        raise error(f"cannot read {what} {path}: {err}") from err
    if len(data) > max_bytes:
        raise error(_too_large(what, path, len(data), max_bytes, "MAX_CHECKPOINT_BYTES"))
    return data


def parse_decimal(text: str) -> float | None:
    """The value of a plain decimal number (`12`, `-0.5`, `1e-3`, `.5`), or None.

    Strict: ASCII digits only, no spaces, no `_` separators (Python reads `1_0` as 10), no
    `nan`, `inf` or hex, at most 64 characters. The value may still overflow to inf (`1e400`);
    the caller checks its range.
    """
    if len(text) > _MAX_NUMBER_CHARS or not _DECIMAL.fullmatch(text):
        return None
    return float(text)


def parse_integer(text: str) -> int | None:
    """The value of a plain decimal integer (`12`, `-3`), or None.

    Same rules as `parse_decimal`; `1e3`, `7.0` and `1_000` are not integers.
    """
    if len(text) > _MAX_NUMBER_CHARS or not _INTEGER.fullmatch(text):
        return None
    return int(text)


def _too_large(
    what: str, path: Path, size: int, max_bytes: int, name: str = "MAX_FILE_BYTES"
) -> str:
    return (
        f"{what} {path} is too large ({size} bytes or more); the limit is {max_bytes} bytes "
        f"(gaitbounce.limits.{name})"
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
