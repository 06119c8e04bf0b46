"""Gait encoding (the paper's section IV-A), gait files and presets.

A gait is one integer row of `GENOME_LENGTH` = 27 genes, in degrees: the start joint angles
(roll, pitch, elbow) of the left arm, then `N_VIAS` = 8 joint deltas of 3 genes each ("a starting
position and a series of directional vectors that specify joint changes"). The right arm mirrors
the left ("symmetric gaits"), so one 3-vector describes both arms. Decoding takes cumulative sums:
via 0 is the start, via i the start plus deltas 1..i, in rad. A delta of (0, 0, 0) is an undefined
via: it takes no time and changes nothing, so evolution can grow or shrink the number of vias.
The trajectory through the vias (and back to the start) is `gaitbounce.model.trajectory`.

A gait file records the robot it was made for (its URDF's robot name and SHA-256, `Gait.robot`);
`resolve_gait` refuses a file made for another robot unless told otherwise (`check_robot`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from gaitbounce.errors import GaitError, did_you_mean, unknown_text
from gaitbounce.files import file_sha256, write_or_raise
from gaitbounce.limits import MAX_GENE_ABS_DEG, read_text
from gaitbounce.model.presets import PRESETS, design_preset

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from gaitbounce.model.robot import Robot

__all__ = [
    "DELTA_RANGE_DEG",
    "GENOME_LENGTH",
    "N_VIAS",
    "PRESETS",
    "START_REGION_M",
    "Gait",
    "check_robot",
    "decode_genomes",
    "encode_vias",
    "joint_limits_deg",
    "random_genomes",
    "resolve_gait",
    "robot_record",
    "validate_genomes",
]

N_VIAS = 8
"""Via points after the start ("All gaits contained 8 via points")."""

GENOME_LENGTH = 3 + 3 * N_VIAS
"""Genes per gait: start (3) + 8 deltas x 3, integer degrees."""

DELTA_RANGE_DEG = 15
"""A newly defined via's joint deltas are drawn uniformly from [-15, 15] deg (integers)."""

START_REGION_M = ((-0.160, -0.060), (-0.060, 0.100), (-0.047, -0.041))
"""Cartesian box (x, y, z ranges, m) from which random starts are drawn for the left arm.

x in [-160, -60] mm: to the left of the body, clear of its 37.5 mm radius, so the fingertip lies
outside the body, out to near full reach; y in [-60, 100] mm: from behind the shoulders
(y = -25 mm) to well ahead of them, so a stroke may begin anywhere along the side; z in
[-47, -41] mm: 3.5 to 9.5 mm below the resting ground z = -r = -37.5 mm, so the tip stays in
contact after the IK angles are rounded to whole degrees (rounding moves the tip by at most about
2 mm). About 62 % of the box is reachable within the joint limits (random starts outside are
redrawn). Run format 3 widened it from x [-100, -60], y [30, 80] mm (95 % reachable): the best
gaits of both GAs in `scripts/bench_search.py` start behind y = 30 mm (docs/evolution.md).
"""

_INT_LIMIT_TOL_DEG = 1e-3


# ------------------------------------------------------------------------------ genomes
def validate_genomes(genomes: object, field: str = "genomes") -> np.ndarray:
    """Check and normalise genomes to an (P, 27) int64 array.

    Args:
        genomes: (27,) or (P, 27) integers, degrees; one 1-D genome becomes a batch of one.
        field: name used in error messages.

    Returns:
        A new (P, 27) int64 array.

    Raises:
        GaitError: wrong shape, booleans, non-integer (or non-finite) values, or a gene beyond
            +-`gaitbounce.limits.MAX_GENE_ABS_DEG`.

    """
    try:
        arr = np.asarray(genomes)
    except (ValueError, TypeError, OverflowError) as err:
        raise GaitError(f"{field} must be an array of integers (degrees): {err}") from err
    if arr.dtype == bool:
        raise GaitError(f"{field} must be integers (degrees), got booleans")
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise GaitError(f"{field} must be an array of integers (degrees), got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise GaitError(f"{field} must hold whole degrees; found non-integer values")
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != GENOME_LENGTH:
        raise GaitError(
            f"{field} must have shape ({GENOME_LENGTH},) or (P, {GENOME_LENGTH}) "
            f"(start 3 + {N_VIAS} vias x 3), got {arr.shape}"
        )
    if arr.size and (np.max(arr) > MAX_GENE_ABS_DEG or np.min(arr) < -MAX_GENE_ABS_DEG):
        raise GaitError(
            f"{field} holds a gene beyond +-{MAX_GENE_ABS_DEG} deg "
            f"(gaitbounce.limits.MAX_GENE_ABS_DEG); genes are joint angles and deltas in degrees"
        )
    return arr.astype(np.int64)


def decode_genomes(genomes: object) -> np.ndarray:
    """Decode genomes into absolute via joint angles (the start, then cumulative sums).

    Args:
        genomes: (P, 27) or (27,) integers, degrees.

    Returns:
        (P, 9, 3) via joint angles of the left arm, rad: via 0 is the start.

    Raises:
        GaitError: see `validate_genomes`.

    """
    g = validate_genomes(genomes).reshape(-1, N_VIAS + 1, 3)
    return np.radians(np.cumsum(g, axis=1, dtype=np.int64).astype(float))


def encode_vias(vias_deg: ArrayLike) -> np.ndarray:
    """Encode absolute via angles (integer degrees) as genomes: the inverse of `decode_genomes`.

    Args:
        vias_deg: (P, 9, 3) or (9, 3) absolute via joint angles, integer degrees.

    Returns:
        (P, 27) int64 genomes: the start, then the differences between consecutive vias.

    Raises:
        GaitError: wrong shape or non-integer values.

    """
    v = np.asarray(vias_deg)
    if v.ndim == 2:
        v = v[None]
    if v.ndim != 3 or v.shape[1:] != (N_VIAS + 1, 3):
        raise GaitError(f"vias_deg must have shape (P, {N_VIAS + 1}, 3), got {np.shape(vias_deg)}")
    v = validate_genomes(v.reshape(len(v), -1), "vias_deg").reshape(v.shape)
    deltas = np.diff(v, axis=1)
    return np.concatenate([v[:, 0], deltas.reshape(len(v), -1)], axis=1)


def joint_limits_deg(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Joint limits as whole degrees: the integer angles a genome may reach.

    The URDF quotes limits to 6 decimals in rad (2.356194 rad = 134.99999 deg), so a whole degree
    within 0.001 deg of a limit counts as the limit itself.

    Returns:
        (lower, upper): (3,) int64 arrays, degrees.

    """
    lo = np.degrees(np.asarray(robot.params.joint_lower_rad))
    hi = np.degrees(np.asarray(robot.params.joint_upper_rad))
    lower = np.ceil(lo - _INT_LIMIT_TOL_DEG).astype(np.int64)
    upper = np.floor(hi + _INT_LIMIT_TOL_DEG).astype(np.int64)
    return lower, upper


def random_genomes(
    robot: Robot,
    count: int,
    rng: np.random.Generator,
    pose_is_free: Callable[[np.ndarray], np.ndarray] | None = None,
    region_m: tuple[tuple[float, float], ...] = START_REGION_M,
    max_rounds: int = 50,
    inverse_kinematics: Callable[[np.ndarray], tuple[np.ndarray, ...]] | None = None,
) -> np.ndarray:
    """Draw random genomes with the paper's initialisation.

    Start: a point drawn uniformly in `region_m` (default `START_REGION_M`, fingertip on the
    ground outside the body), batched IK, angles rounded to whole degrees; a start is kept only if
    the rounded pose still touches the ground (z < -r), lies within the joint limits and passes
    `pose_is_free`. Rejected starts are redrawn in further batches.

    Vias: the number of defined vias is uniform on 1..8; which of the 8 positions are defined is
    a uniformly random subset of that size; each defined via's three deltas are uniform integers
    in [-15, 15] deg (`DELTA_RANGE_DEG`; a draw of (0, 0, 0) is redrawn so that a defined via
    moves); the other vias are (0, 0, 0).

    Args:
        robot: the robot (IK, ground height, joint limits).
        count: number of genomes, >= 0.
        rng: the run's random generator.
        pose_is_free: optional `q (N, 3) rad -> (N,) bool`, True where the pose is collision-free
            (e.g. `gaitbounce.collision.exact.collides_exact` negated); None skips the check.
        region_m: ((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi)) of the start box, m.
        max_rounds: batches of candidate starts tried before giving up.
        inverse_kinematics: `targets (N, 3) m -> (q, ok, residual)` as
            `Robot.inverse_kinematics_batch` (the default) computes them, e.g. on several
            processes (`ParallelEvaluator.inverse_kinematics`); it gets only the targets
            within `IK_TOLERANCE_M` of the arm's reach (`Robot.within_reach`), so one solving
            to a looser tolerance would not see the targets just beyond.

    Returns:
        (count, 27) int64 genomes, degrees.

    Raises:
        GaitError: count is negative, or too few starts in the region survive the checks.

    """
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
        raise GaitError(f"count must be an integer >= 0, got {count!r}")
    lower, upper = joint_limits_deg(robot)
    box = np.asarray(region_m, dtype=float)
    if box.shape != (3, 2) or np.any(box[:, 0] > box[:, 1]):
        raise GaitError(f"region_m must be three (low, high) ranges in m, got {region_m!r}")
    starts: list[np.ndarray] = []
    have = 0
    for _ in range(max_rounds):
        if have >= count:
            break
        n = max(2 * (count - have), 16)
        target = rng.uniform(box[:, 0], box[:, 1], size=(n, 3))
        # IK only for targets in reach: the others cannot come out ok (`Robot.within_reach`),
        # and each target is solved on its own, so the starts are those of IK on all of them
        reach = robot.within_reach(target)
        q, ok = np.zeros_like(target), np.zeros(n, dtype=bool)
        if reach.any():
            q[reach], ok[reach], _ = (inverse_kinematics or robot.inverse_kinematics_batch)(
                target[reach]
            )
        q_deg = np.round(np.degrees(q)).astype(np.int64)
        q_rad = np.radians(q_deg.astype(float))
        keep = ok & np.all((q_deg >= lower) & (q_deg <= upper), axis=1)
        keep &= robot.in_contact(robot.fingertip_position(q_rad))
        if pose_is_free is not None and keep.any():
            free = np.asarray(pose_is_free(q_rad[keep]), dtype=bool)
            idx = np.flatnonzero(keep)
            keep[idx[~free]] = False
        starts.append(q_deg[keep])
        have += int(keep.sum())
    if have < count:
        raise GaitError(
            f"only {have} of {count} random starts in region_m={region_m} are reachable, on the "
            f"ground and collision-free after {max_rounds} rounds; widen or move the region"
        )
    start = np.concatenate(starts)[:count] if count else np.zeros((0, 3), np.int64)

    n_defined = rng.integers(1, N_VIAS + 1, size=count)
    # A random subset of that size: rank uniform keys per row, keep the n smallest.
    rank = np.argsort(np.argsort(rng.random((count, N_VIAS)), axis=1), axis=1)
    defined = rank < n_defined[:, None]
    deltas = rng.integers(-DELTA_RANGE_DEG, DELTA_RANGE_DEG + 1, size=(count, N_VIAS, 3))
    still_zero = defined & ~deltas.any(axis=2)
    while still_zero.any():
        deltas[still_zero] = rng.integers(
            -DELTA_RANGE_DEG, DELTA_RANGE_DEG + 1, size=(int(still_zero.sum()), 3)
        )
        still_zero = defined & ~deltas.any(axis=2)
    deltas = np.where(defined[..., None], deltas, 0)
    return np.concatenate([start, deltas.reshape(count, -1)], axis=1).astype(np.int64)


# ------------------------------------------------------------------------------ Gait
@dataclass(frozen=True, eq=False)
class Gait:
    """One gait: a read-only genome plus a name and free-form metadata.

    Attributes:
        genome: (27,) int64, degrees, read-only: start angles then 8 deltas x 3.
        name: a label, e.g. "swimming".
        metadata: read-only mapping of JSON-compatible extras (e.g. objective values).
        robot: the robot the gait was made for, read-only {"name", "urdf", "urdf_sha256"}
            (`gaitbounce.model.robot.robot_identity`), or None: not recorded (a gait file
            written before gait files recorded it). `check_robot` compares it with a robot.

    Raises:
        GaitError: the genome is malformed, the name is not a string or the robot record is
            malformed.

    """

    genome: np.ndarray
    name: str = "gait"
    metadata: Mapping[str, Any] = field(default_factory=dict)
    robot: Mapping[str, str | None] | None = None

    def __post_init__(self) -> None:
        genome = validate_genomes(self.genome, "genome")
        if genome.shape[0] != 1 or np.ndim(self.genome) != 1:
            raise GaitError(f"genome must be one row of {GENOME_LENGTH} integers")
        genome = genome[0].copy()
        genome.setflags(write=False)
        object.__setattr__(self, "genome", genome)
        if not isinstance(self.name, str):
            raise GaitError(f"name must be a string, got {self.name!r}")
        if not isinstance(self.metadata, Mapping):
            raise GaitError(f"metadata must be a mapping, got {type(self.metadata).__name__}")
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))
        if self.robot is not None:
            object.__setattr__(self, "robot", MappingProxyType(robot_record(self.robot)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Gait):
            return NotImplemented
        return (
            np.array_equal(self.genome, other.genome)
            and self.name == other.name
            and dict(self.metadata) == dict(other.metadata)
            and _plain(self.robot) == _plain(other.robot)
        )

    def __hash__(self) -> int:
        return hash((self.genome.tobytes(), self.name))

    @property
    def vias_rad(self) -> np.ndarray:
        """(9, 3) absolute via joint angles, rad."""
        return decode_genomes(self.genome)[0]

    @property
    def vias_deg(self) -> np.ndarray:
        """(9, 3) absolute via joint angles, integer degrees."""
        return np.cumsum(self.genome.reshape(N_VIAS + 1, 3), axis=0)

    def check_limits(self, robot: Robot) -> None:
        """Raise `GaitError` naming the first via and joint beyond the robot's joint limits."""
        _check_vias_within_limits(self.vias_deg, robot, f"gait {self.name!r}")

    # ---------------------------------------------------------------- JSON
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: {"name", "genome" (27 ints, deg), "robot" (when known), "metadata"}."""
        data: dict[str, Any] = {"name": self.name, "genome": [int(v) for v in self.genome]}
        if self.robot is not None:
            data["robot"] = dict(self.robot)
        data["metadata"] = dict(self.metadata)
        return data

    def to_json(self, path: str | Path) -> None:
        """Write the gait as JSON atomically (temporary file in the same folder + `os.replace`).

        Raises:
            GaitError: the file cannot be written or the metadata is not JSON-serialisable
                (NaN and infinity are refused: they are not JSON).

        """
        path = Path(path)
        try:
            text = json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"
        except (TypeError, ValueError, RecursionError) as err:
            raise GaitError(f"gait metadata is not JSON-serialisable: {err}") from err
        write_or_raise(path, text, GaitError)

    @classmethod
    def from_dict(cls, data: object, robot: Robot | None = None, where: str = "gait") -> Gait:
        """Build a gait from a decoded JSON object, validating every field.

        Args:
            data: mapping with "genome" (27 ints, deg) and optional "name", "robot" (see
                `robot_record`), "metadata".
            robot: when given, absolute via angles must lie within its joint limits.
            where: label for error messages (e.g. the file name).

        Raises:
            GaitError: not an object, unknown or missing keys, wrong genome length, floats or
                booleans among the genes, or vias beyond the joint limits.

        """
        if not isinstance(data, dict):
            raise GaitError(f"{where}: expected a JSON object, got {type(data).__name__}")
        keys = ("name", "genome", "robot", "metadata")
        unknown = [key for key in data if key not in keys]
        if unknown:
            raise GaitError(f"{where}: {unknown_text('key', unknown, keys, 'allowed')}")
        if "genome" not in data:
            raise GaitError(f"{where}: missing key 'genome' ({GENOME_LENGTH} integers, degrees)")
        genome = data["genome"]
        if not isinstance(genome, list):
            raise GaitError(f"{where}: genome must be a list of {GENOME_LENGTH} integers")
        if len(genome) != GENOME_LENGTH:
            raise GaitError(
                f"{where}: genome must have {GENOME_LENGTH} integers (start 3 + {N_VIAS} vias x 3),"
                f" got {len(genome)}"
            )
        for i, gene in enumerate(genome):
            if isinstance(gene, bool) or not isinstance(gene, int):
                raise GaitError(f"{where}: genome[{i}] must be an integer (degrees), got {gene!r}")
            if abs(gene) > MAX_GENE_ABS_DEG:
                raise GaitError(
                    f"{where}: genome[{i}] = {gene} deg is beyond +-{MAX_GENE_ABS_DEG} deg "
                    f"(gaitbounce.limits.MAX_GENE_ABS_DEG)"
                )
        name = data.get("name", "gait")
        if not isinstance(name, str):
            raise GaitError(f"{where}: name must be a string, got {name!r}")
        try:  # a lone surrogate (JSON "\ud800") is no text: it could not be printed or saved
            json.dumps(data, ensure_ascii=False, default=str).encode("utf-8")
        except UnicodeEncodeError as err:
            bad = err.object[err.start : err.end].encode("unicode_escape").decode("ascii")
            raise GaitError(
                f"{where}: holds a lone surrogate {bad} (U+D800-U+DFFF), which is not text"
            ) from None
        metadata = data.get("metadata", {})
        if not isinstance(metadata, dict):
            raise GaitError(f"{where}: metadata must be an object, got {metadata!r}")
        made_for = data.get("robot")
        if made_for is not None:
            made_for = robot_record(made_for, where)
        gait = cls(np.array(genome, dtype=np.int64), name=name, metadata=metadata, robot=made_for)
        if robot is not None:
            _check_vias_within_limits(gait.vias_deg, robot, where)
        return gait

    @classmethod
    def from_json(cls, path: str | Path, robot: Robot | None = None) -> Gait:
        """Read a gait from a JSON file written by `to_json`.

        Args:
            path: the JSON file.
            robot: when given, absolute via angles must lie within its joint limits.

        Raises:
            GaitError: the file is missing or unreadable, is not valid JSON (NaN and infinity
                included), or a field is wrong (see `from_dict`).
            ConfigError: the file is larger than `gaitbounce.limits.MAX_FILE_BYTES`.

        """
        path = Path(path)
        text = read_text(path, "gait file", GaitError)
        try:
            data = json.loads(text, parse_constant=_refuse_constant)
        except json.JSONDecodeError as err:
            raise GaitError(f"{path}: malformed JSON: {err}") from err
        except (ValueError, RecursionError) as err:  # a 5000-digit integer, deep nesting, NaN
            raise GaitError(
                f"{path}: unusable JSON (a number too long, nesting too deep, NaN or Infinity): "
                f"{err}"
            ) from err
        return cls.from_dict(data, robot=robot, where=str(path))

    # ---------------------------------------------------------------- presets
    @classmethod
    def preset(cls, name: str, robot: Robot | None = None) -> Gait:
        """Return a built-in gait: "swimming" (the paper's Fig. 2) or "probe".

        Both are designed with IK on Cartesian fingertip waypoints (`gaitbounce.model.presets`: the
        shipped robot's `PRESETS`, scaled to the robot's arm), rounded to whole degrees; the
        lengths below are the shipped robot's (times the scale on another). "swimming": the tip
        starts ahead of the body in the air, drives down to 57.5 mm below the ground (lifting
        the body), pulls back 70 mm in contact along a line through the back contact point (so
        the hard-floor bounce, Eq. 3, stays flat at ~13.6 deg), lifts off and returns through
        the air to the start.
        "probe": the tip goes straight down and retraces its path back up, so it travels ~0.

        Args:
            name: preset name.
            robot: the robot to design for; default `Robot.default()`.

        Raises:
            GaitError: unknown name (lists the valid ones), or a waypoint out of reach of this
                robot's arm (names the waypoint, its distance and the arm's reach).

        """
        if name not in PRESETS:
            raise GaitError(unknown_text("gait preset", [name], PRESETS, "valid presets"))
        if robot is None:
            from gaitbounce.model.robot import Robot

            robot = Robot.default()
        from gaitbounce.model.robot import robot_identity

        vias_deg = design_preset(name, robot)
        genome = encode_vias(vias_deg)[0]
        return cls(genome, name=name, metadata={"preset": name}, robot=robot_identity(robot))


def _refuse_constant(name: str) -> float:
    """`json.loads` hook: NaN, Infinity and -Infinity are not JSON and are refused."""
    raise ValueError(f"{name} is not a valid JSON number")


def resolve_gait(
    arg: str | Path,
    robot: Robot | None = None,
    *,
    allow_other_robot: bool = False,
    warn: Callable[[str], None] | None = None,
) -> Gait:
    """Turn a command-line GAIT argument into a gait: a JSON file path or a preset name.

    A preset is designed for `robot`. A file is checked against `robot` (when given) with
    `check_robot` before its joint limits: a gait made for another robot is refused unless
    `allow_other_robot`; that case and a file that records no robot are passed to `warn`
    (default: `warnings.warn`).

    Raises:
        GaitError: a file that is not found (or a folder), or a name that is no preset (with
            the closest preset; the presets are listed), an invalid file, or one made for
            another robot (without `allow_other_robot`).

    """
    text = str(arg)
    if text in PRESETS:
        return Gait.preset(text, robot)
    path = Path(text)
    if not path.is_file():
        presets = ", ".join(PRESETS)
        if path.is_dir():
            raise GaitError(f"{text!r} is a folder, not a gait JSON file; presets: {presets}")
        if path.suffix or len(path.parts) > 1:  # meant as a file: "best_gait.json", "runs/x/b"
            raise GaitError(
                f"gait file {text!r} not found; a GAIT is a gait JSON file or a preset: {presets}"
            )
        hint = did_you_mean(text, PRESETS)
        raise GaitError(f"no gait file or preset {text!r}{hint} found; presets: {presets}")
    gait = Gait.from_json(path)
    if robot is not None:
        message = check_robot(gait, robot, str(path), allow_other_robot)
        if message is not None:
            if warn is None:
                import warnings

                warnings.warn(message, stacklevel=2)
            else:
                warn(message)
        _check_vias_within_limits(gait.vias_deg, robot, str(path))
    return gait


# ------------------------------------------------------------------------------ the robot
_SHA256_HEX = frozenset("0123456789abcdef")


def robot_record(value: object, where: str = "gait") -> dict[str, str | None]:
    """A gait's robot record checked: {"name", "urdf" (path or None), "urdf_sha256"}.

    Raises:
        GaitError: not an object, unknown keys, a name or path that is not a string, or a
            SHA-256 that is not 64 lowercase hex digits.

    """
    if not isinstance(value, Mapping):
        raise GaitError(f"{where}: robot must be an object, got {type(value).__name__}")
    keys = ("name", "urdf", "urdf_sha256")
    unknown = [key for key in value if key not in keys]
    if unknown:
        raise GaitError(f"{where}: robot: {unknown_text('key', unknown, keys, 'allowed')}")
    name, urdf, sha = value.get("name"), value.get("urdf"), value.get("urdf_sha256")
    if not isinstance(name, str):
        raise GaitError(f"{where}: robot.name must be a string (the URDF's robot name)")
    if urdf is not None and not isinstance(urdf, str):
        raise GaitError(f"{where}: robot.urdf must be a path string or null (the shipped URDF)")
    if not (isinstance(sha, str) and len(sha) == 64 and set(sha) <= _SHA256_HEX):
        raise GaitError(f"{where}: robot.urdf_sha256 must be 64 lowercase hex digits")
    return {"name": name, "urdf": urdf, "urdf_sha256": sha}


def check_robot(
    gait: Gait, robot: Robot, where: str = "gait", allow_other_robot: bool = False
) -> str | None:
    """Compare the robot `gait` was made for with `robot` by their URDFs' SHA-256.

    Returns:
        None when they match; a warning (no "warning:" prefix) when the gait records no robot,
        or records another one and `allow_other_robot` is set.

    Raises:
        GaitError: the gait records another robot and `allow_other_robot` is not set (names
            both robots).

    """
    from gaitbounce.model.robot import robot_identity

    here = robot_identity(robot)
    if gait.robot is None:
        return (
            f"{where} records no robot (written before gait files recorded one): it cannot be "
            f"checked against this robot, {_describe(here)}"
        )
    if gait.robot["urdf_sha256"] == here["urdf_sha256"]:
        return None
    text = f"{where} was made for robot {_describe(gait.robot)}, not for {_describe(here)}"
    if allow_other_robot:
        return f"{text}; used anyway (--allow-other-robot)"
    raise GaitError(f"{text}; pass its URDF with --urdf, or --allow-other-robot to use it anyway")


def _describe(identity: Mapping[str, str | None]) -> str:
    """A robot record for messages: 'terminatorbot' (the shipped URDF, SHA-256 3f2a...)."""
    from gaitbounce.model.robot import default_urdf_path

    sha = str(identity["urdf_sha256"])
    if identity["urdf"] is not None:
        source = _printable(str(identity["urdf"]))
    elif sha == file_sha256(default_urdf_path()):
        source = "the shipped URDF"
    else:
        source = "a URDF given as text"
    return f"{_printable(str(identity['name']))!r} ({source}, SHA-256 {sha[:12]}...)"


def _printable(text: str, limit: int = 200) -> str:
    """`text` with unprintable characters as "?", cut to `limit` characters (for messages)."""
    clean = "".join(c if c.isprintable() else "?" for c in text)
    return clean if len(clean) <= limit else clean[:limit] + "..."


def _plain(robot: Mapping[str, str | None] | None) -> dict[str, str | None] | None:
    return None if robot is None else dict(robot)


def _check_vias_within_limits(vias_deg: np.ndarray, robot: Robot, where: str) -> None:
    lower, upper = joint_limits_deg(robot)
    bad = np.argwhere((vias_deg < lower) | (vias_deg > upper))
    if len(bad):
        via, joint = (int(v) for v in bad[0])
        names = ("shoulder_roll", "shoulder_pitch", "elbow_flex")
        raise GaitError(
            f"{where}: via {via} {names[joint]} = {int(vias_deg[via, joint])} deg is beyond the "
            f"joint limits [{lower[joint]}, {upper[joint]}] deg"
        )


# ------------------------------------------------------------------------------ trajectory
