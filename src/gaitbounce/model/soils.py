"""Soil library and Bekker's wheel sinkage (Eq. 1).

A `Soil` holds Bekker's pressure-sinkage parameters in SI units. The shipped library
(`gaitbounce/data/soils.toml`) quotes Wong, *Theory of Ground Vehicles*, in the units of that
table; the values are converted to SI once, when the file is read.

Soil files
----------
`load_soils(path)` adds the soils of a user file to the shipped ones. The file is TOML or CSV,
chosen by its suffix (``.toml`` or ``.csv``), with one record per soil and these fields, in the
quoted units the field names state:

=====================  ========================================================================
``key``                short identifier typed on the command line: lowercase ``[a-z0-9_]``
``name``               display name (accepted on the command line too, case-insensitive)
``n``                  sinkage exponent, dimensionless, 0 < n < 3
``k_c_kN``             cohesive modulus k_c, kN/m^(n+1), >= 0 (may be small or zero)
``k_phi_kN``           frictional modulus k_phi, kN/m^(n+2), > 0
``cohesion_kPa``       cohesion c, kPa, >= 0
``friction_angle_deg`` angle of internal shearing resistance phi, deg, 0 <= phi < 90
``source``             optional: where the numbers come from (default: the file's path)
``rigid``              optional, default false: true marks non-compliant ground (zero
                       sinkage); the five Bekker fields above may then be left out
=====================  ========================================================================

TOML: an array of ``[[soil]]`` tables and nothing else::

    [[soil]]
    key = "garden_loam"
    name = "Garden loam"
    n = 0.9
    k_c_kN = 20.0
    k_phi_kN = 1500.0
    cohesion_kPa = 4.0
    friction_angle_deg = 28

CSV: a header row with the field names, then one row per soil; lines starting with ``#`` are
comments and an empty cell counts as a missing field::

    # moduli in kN, cohesion in kPa, angle in degrees
    key,name,n,k_c_kN,k_phi_kN,cohesion_kPa,friction_angle_deg
    garden_loam,Garden loam,0.9,20.0,1500.0,4.0,28

Every number must be finite; unknown or missing fields, duplicate keys or names (also against
the shipped library) and unreadable files raise `SoilError`.

Positive moduli: Eq. 1 divides by k_c + b k_phi, so gaitbounce requires k_phi > 0 and allows any
k_c >= 0 (Wong's Grenville loam has k_c = 0.06 kN/m^(n+1)); then k_c + b k_phi > 0 for every
fingertip width b > 0.
"""

from __future__ import annotations

import csv
import functools
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from decimal import Decimal
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, SupportsFloat, cast

import numpy as np

from gaitbounce.errors import GaitbounceError, SoilError, did_you_mean, unknown_text
from gaitbounce.limits import check_soil_count, parse_decimal, read_text

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot

__all__ = [
    "DEFAULT_SOIL_KEYS",
    "MAX_SINKAGE_FRACTION",
    "Soil",
    "bekker_sinkage",
    "default_soils",
    "eq1_coefficients",
    "get_soil",
    "load_soils",
    "resolve_soils",
    "sinkage_table",
    "soil_names",
    "soils_for",
]

MAX_SINKAGE_FRACTION = 0.5
"""Largest sinkage, as a fraction of the wheel diameter D, where Eq. 1 counts as valid.

Bekker's derivation treats the contact arc as shallow (sinkage small against D). At s = D/2 the
wheel is buried to its axle and the entry angle of the arc reaches 90 degrees, so beyond that the
geometry behind Eq. 1 no longer exists. This is a domain bound, not an accuracy claim: Wong notes
the rigid-wheel predictions are reasonable only for moderate sinkage (about s <= D/6) on wheels
much larger than a fingertip.
"""

DEFAULT_SOIL_KEYS = (
    "snow_sweden",
    "dry_sand_lll",
    "upland_sandy_loam",
    "grenville_loam",
    "sandy_loam_lll_15",
    "north_gower_clayey_loam",
)
"""The six soils, "ranging from snow to loam", of the paper's experiment (see `default_soils`)."""

_KEY_PATTERN = re.compile(r"[a-z][a-z0-9_]*")
_BEKKER_FIELDS = ("n", "k_c_kN", "k_phi_kN", "cohesion_kPa", "friction_angle_deg")
_REQUIRED_FIELDS = ("key", "name", *_BEKKER_FIELDS)
_ALLOWED_FIELDS = (*_REQUIRED_FIELDS, "source", "rigid")
_RIGID_PLACEHOLDER = {"n": 1.0, "k_c": 0.0, "k_phi": 0.0, "cohesion_pa": 0.0}


@dataclass(frozen=True)
class Soil:
    """One soil's Bekker parameters, in SI units.

    Attributes:
        name: display name, e.g. "Snow (U.S.)".
        n: sinkage exponent, dimensionless, 0 < n < 3.
        k_c: cohesive modulus of deformation, N/m^(n+1), >= 0.
        k_phi: frictional modulus of deformation, N/m^(n+2), > 0 (>= 0 for a rigid soil).
        cohesion_pa: cohesion c, Pa, >= 0.
        friction_angle_rad: angle of internal shearing resistance phi, rad, in [0, pi/2).
        source: where the numbers come from.
        rigid: True for non-compliant ground: sinkage is zero and the moduli are unused.

    Raises:
        SoilError: a field is not a finite number or lies outside its range.

    """

    name: str
    n: float
    k_c: float
    k_phi: float
    cohesion_pa: float
    friction_angle_rad: float
    source: str
    rigid: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise SoilError(f"soil name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.source, str):
            raise SoilError(f"soil {self.name!r}: source must be a string, got {self.source!r}")
        if not isinstance(self.rigid, bool | np.bool_):
            raise SoilError(f"soil {self.name!r}: rigid must be true or false, got {self.rigid!r}")
        object.__setattr__(self, "rigid", bool(self.rigid))
        k_phi_rule = ">= 0" if self.rigid else "> 0 (k_c may be small, but k_phi must be positive)"
        checks = (
            ("n", "", lambda v: 0.0 < v < 3.0, "0 < n < 3 (Eq. 1 has (3 - n) and 2/(2n + 1))"),
            ("k_c", " N/m^(n+1)", lambda v: v >= 0.0, ">= 0"),
            ("k_phi", " N/m^(n+2)", lambda v: v > 0.0 or (self.rigid and v == 0.0), k_phi_rule),
            ("cohesion_pa", " Pa", lambda v: v >= 0.0, ">= 0"),
            ("friction_angle_rad", " rad", lambda v: 0.0 <= v < math.pi / 2, "0 <= phi < pi/2"),
        )
        for field, unit, ok, rule in checks:
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise SoilError(f"soil {self.name!r}: {field} must be a number, got {value!r}")
            if not _is_finite(value):
                raise SoilError(
                    f"soil {self.name!r}: {field} must be finite, got {_describe(value)}"
                )
            value = float(value)
            if not ok(value):
                raise SoilError(
                    f"soil {self.name!r}: {field} = {value:g}{unit} is out of range; "
                    f"allowed: {field} {rule}"
                )
            object.__setattr__(self, field, value)


# --- reading soil files ---------------------------------------------------------------------


def load_soils(path: str | Path | None = None) -> dict[str, Soil]:
    """Load the shipped soil library, plus the soils of a user file.

    Args:
        path: optional TOML or CSV soil file (format in the module docstring), whose soils are
            added to the shipped ones.

    Returns:
        Soils keyed by their short key, shipped soils first, in file order.

    Raises:
        SoilError: the file cannot be read or parsed, or a soil is invalid, incomplete,
            has unknown fields, or repeats a key or name.

    """
    records = list(_shipped_records())
    if path is not None:
        records.extend(_read_records(Path(path)))
    library: dict[str, Soil] = {}
    owners: dict[str, str] = {}  # lowercase key or name -> key of the soil that owns it
    for record, where in records:
        key, soil = _soil_from_record(record, where)
        if key in library:
            raise SoilError(f"{where}: duplicate soil key {key!r}")
        for token in {key, soil.name.strip().lower()}:
            if token in owners:
                raise SoilError(
                    f"{where}: soil {key!r} reuses {token!r}, already the key or name of "
                    f"soil {owners[token]!r}; keys and names must be unique"
                )
            owners[token] = key
        library[key] = soil
    return library


@functools.cache
def _shipped_records() -> tuple[tuple[dict[str, object], str], ...]:
    resource = resources.files("gaitbounce") / "data" / "soils.toml"
    return tuple(_parse_toml(resource.read_text(encoding="utf-8"), "shipped soils.toml"))


def _read_records(path: Path) -> list[tuple[dict[str, object], str]]:
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".csv"):
        raise SoilError(f"soil file {path}: unsupported type {suffix!r}; use .toml or .csv")
    text = read_text(path, "soil file", SoilError)
    records = _parse_toml(text, str(path)) if suffix == ".toml" else _parse_csv(text, str(path))
    if not records:
        raise SoilError(f"soil file {path} defines no soils")
    check_soil_count(len(records), f"soil file {path}")
    for record, _ in records:
        record.setdefault("source", str(path))
    return records


def _parse_toml(text: str, label: str) -> list[tuple[dict[str, object], str]]:
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SoilError(f"{label}: malformed TOML: {err}") from err
    except (ValueError, RecursionError) as err:  # a 5000-digit integer, nesting too deep
        raise SoilError(f"{label}: unusable TOML: {err}") from err
    extra = [key for key in document if key != "soil"]
    if extra:
        text = unknown_text("top-level key", extra, ["soil"], "expected only [[soil]] tables, key")
        raise SoilError(f"{label}: {text}")
    tables = document.get("soil", [])
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise SoilError(f"{label}: 'soil' must be an array of tables, written [[soil]]")
    return [(dict(table), f"{label}: soil #{i + 1}") for i, table in enumerate(tables)]


def _parse_csv(text: str, label: str) -> list[tuple[dict[str, object], str]]:
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    if not lines:
        return []
    records = []
    try:
        for i, row in enumerate(csv.DictReader(lines, skipinitialspace=True)):
            where = f"{label}: soil #{i + 1}"
            if None in row:
                raise SoilError(f"{where}: the row has more cells than the header has fields")
            records.append((_csv_record(row, where), where))
    except csv.Error as err:
        raise SoilError(f"{label}: malformed CSV: {err}") from err
    return records


def _csv_record(row: dict[str, str | None], where: str) -> dict[str, object]:
    record: dict[str, object] = {}
    for field, cell in row.items():
        cell = (cell or "").strip()
        if not cell:
            continue  # an empty cell is a missing field
        if field in _BEKKER_FIELDS:
            value = parse_decimal(cell)  # strict: float() would read '1_0' as 10
            if value is None:
                raise SoilError(
                    f"{where}: {field} must be a number, got {cell!r:.40} (a plain decimal "
                    "number, like 12.5 or 1e-3)"
                )
            record[field] = value
        elif field == "rigid":
            if cell.lower() not in ("true", "false"):
                raise SoilError(f"{where}: rigid must be true or false, got {cell!r}")
            record[field] = cell.lower() == "true"
        else:
            record[field] = cell
    return record


def _soil_from_record(record: dict[str, object], where: str) -> tuple[str, Soil]:
    key = record.get("key")
    if isinstance(key, str):
        where = f"{where} ({key!r})"
    unknown = [name for name in record if name not in _ALLOWED_FIELDS]
    if unknown:
        raise SoilError(f"{where}: {unknown_text('field', unknown, _ALLOWED_FIELDS, 'allowed')}")
    rigid = record.get("rigid", False)
    if not isinstance(rigid, bool):
        raise SoilError(f"{where}: rigid must be true or false, got {rigid!r}")
    required = ("key", "name") if rigid else _REQUIRED_FIELDS
    missing = [field for field in required if field not in record]
    if missing:
        raise SoilError(f"{where}: missing field(s) {missing}; required: {list(required)}")
    if not isinstance(key, str) or not _KEY_PATTERN.fullmatch(key):
        raise SoilError(
            f"{where}: key must be lowercase letters, digits and '_', starting with a letter; "
            f"got {key!r}"
        )
    quoted: dict[str, float] = {}
    for field in _BEKKER_FIELDS:
        value = record.get(field, 0.0)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SoilError(f"{where}: {field} must be a number, got {value!r}")
        if not _is_finite(value):
            raise SoilError(f"{where}: {field} must be finite, got {_describe(value)}")
        if field in record:
            quoted[field] = value
    si = dict(_RIGID_PLACEHOLDER) if rigid else {}
    if "n" in quoted:
        si["n"] = float(quoted["n"])
    if "k_c_kN" in quoted:
        si["k_c"] = _times_1000(quoted["k_c_kN"])
    if "k_phi_kN" in quoted:
        si["k_phi"] = _times_1000(quoted["k_phi_kN"])
    if "cohesion_kPa" in quoted:
        si["cohesion_pa"] = _times_1000(quoted["cohesion_kPa"])
    si["friction_angle_rad"] = math.radians(quoted.get("friction_angle_deg", 0.0))
    try:
        soil = Soil(  # Soil.__post_init__ checks that name and source are strings
            name=cast(str, record["name"]),
            source=cast(str, record.get("source", "")),
            rigid=rigid,
            **si,
        )
    except SoilError as err:
        raise SoilError(f"{where}: {err}") from err
    return key, soil


def _is_finite(value: SupportsFloat) -> bool:
    """True for a finite number that converts to float (a 400-digit integer does not)."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _describe(value: SupportsFloat) -> str:
    """A short text for a non-finite or too large number (a huge integer has no float)."""
    try:
        return f"{float(value):g}"
    except OverflowError:
        return "a number too large for a float"


def _times_1000(value: float) -> float:
    """Scale a quoted kilo-unit value to SI in decimal, so 16.03 kN becomes exactly 16030 N."""
    return float(Decimal(repr(value)) * 1000)


# --- looking soils up -----------------------------------------------------------------------


def get_soil(name_or_key: str, library: Mapping[str, Soil] | None = None) -> Soil:
    """Find one soil by its key or its display name (case-insensitive).

    Args:
        name_or_key: a key such as "snow_us", or a name such as "Snow (U.S.)".
        library: soils keyed by key; default the shipped library (`load_soils()`).

    Returns:
        The soil.

    Raises:
        SoilError: no soil has that key or name (the message lists the valid keys).

    """
    library = load_soils() if library is None else library
    if not isinstance(name_or_key, str):
        raise SoilError(f"a soil is named by a string key or name, got {name_or_key!r}")
    token = name_or_key.strip().lower()
    for key, soil in library.items():
        if token in (key.lower(), soil.name.strip().lower()):
            return soil
    names = [*library, *(soil.name for soil in library.values())]
    close = did_you_mean(name_or_key, names)
    raise SoilError(f"unknown soil {name_or_key!r}{close}; valid keys: {', '.join(library)}")


def soil_names(names: Sequence[str] | str) -> tuple[str, ...]:
    """Soil keys or names as a tuple: a string is split at commas (blanks dropped), a list kept.

    Raises:
        SoilError: a list item that is not a string.

    """
    if isinstance(names, str):
        return tuple(item.strip() for item in names.split(",") if item.strip())
    items = tuple(names)
    if not all(isinstance(item, str) for item in items):
        raise SoilError(f"soils must be a list of soil keys or names, got {names!r}")
    return items


def soils_for(
    robot: Robot,
    names: Sequence[str] | str | None = None,
    soil_file: str | Path | None = None,
) -> list[Soil]:
    """The soils an evaluation of `robot` compares, in Eq. 5 order: the one rule every caller uses.

    Args:
        robot: the robot whose fingertip (b, D) and weight order the default soils.
        names: soil keys or names in the order wanted (a list, or a comma-separated string);
            None gives the six default soils ordered by sinkage under this robot's static
            fingertip load, a quarter of its weight (see `default_soils`).
        soil_file: optional TOML or CSV soil file whose soils join the shipped library.

    Returns:
        The soils.

    Raises:
        SoilError: an unreadable soil file, an unknown or repeated name.

    """
    library = load_soils(soil_file)
    if names is None:
        p = robot.params
        return default_soils(p.weight_n / 4, p.tip_width_m, p.tip_diameter_m)
    return resolve_soils(names, library)


def resolve_soils(
    names: Sequence[str] | str, library: Mapping[str, Soil] | None = None
) -> list[Soil]:
    """Turn a list of soil keys or names (or one comma-separated string) into soils, in order.

    A string is split at commas, so names that contain a comma ("Snow (U.S., Harrison)") must be
    given by key there, or passed in a list.

    Args:
        names: keys or display names, e.g. "snow_us,dry_sand_lll" or ["snow_us", "LETE sand"].
        library: soils keyed by key; default the shipped library (`load_soils()`).

    Returns:
        The soils in the order given (Eq. 5 compares consecutive ones).

    Raises:
        SoilError: no names, an unknown name, or the same soil listed twice.

    """
    library = load_soils() if library is None else library
    items = soil_names(names)
    if not items:
        raise SoilError(f"no soils given; valid keys: {', '.join(library)}")
    soils = [get_soil(item, library) for item in items]
    for i, soil in enumerate(soils):
        if soil in soils[:i]:
            raise SoilError(f"soil {items[i]!r} is listed twice; list each soil once")
    return soils


def default_soils(
    load_n: float | None = None, width_m: float | None = None, diameter_m: float | None = None
) -> list[Soil]:
    """Return the paper's six soils "ranging from snow to loam", neighbours most alike.

    The six (`DEFAULT_SOIL_KEYS`) span snow -> sand -> sandy loam -> loam and sink clearly
    differently under the fingertip: at W = 1.8 N, b = 20 mm, D = 25 mm, Eq. 1 gives about
    39, 9.4, 4.2, 2.9, 1.5 and 0.84 mm, each at least 1.4 times the next. Snow (Sweden) is the
    stiffest of Wong's snows, the least far outside Eq. 1's domain (every snow sinks more than
    the fingertip's diameter at that load, see `MAX_SINKAGE_FRACTION`). They are sorted by
    Bekker sinkage, largest first, so that Eq. 5, which compares consecutive soils, measures
    how well a gait separates the most similar pairs.

    Args:
        load_n: fingertip load used for the ordering, N, > 0. Default: a quarter of the shipped
            robot's weight, `Robot.default().params.weight_n / 4`, the typical load on each
            tip while the two tips hold up the front of the body. For another robot use
            `soils_for(robot)`, which passes that robot's load, width and diameter.
        width_m: fingertip width b, m; default `Robot.default().params.tip_width_m`.
        diameter_m: fingertip diameter D, m; default `Robot.default().params.tip_diameter_m`.

    Returns:
        Six soils, largest sinkage (a snow) first, smallest (a loam) last.

    Raises:
        GaitbounceError: a non-positive or non-finite load, width or diameter.

    """
    if load_n is None or width_m is None or diameter_m is None:
        from gaitbounce.model.robot import Robot

        params = Robot.default().params
        load_n = params.weight_n / 4 if load_n is None else load_n
        width_m = params.tip_width_m if width_m is None else width_m
        diameter_m = params.tip_diameter_m if diameter_m is None else diameter_m
    load = _positive_scalar(load_n, "load_n", "N")
    library = load_soils()
    soils = [library[key] for key in DEFAULT_SOIL_KEYS]
    sinkage, _ = sinkage_table(load, width_m, diameter_m, soils)
    return [soils[i] for i in np.argsort(-sinkage, kind="stable")]


# --- Bekker sinkage (Eq. 1) -----------------------------------------------------------------


def bekker_sinkage(load_n: object, width_m: float, diameter_m: float, soil: Soil) -> np.ndarray:
    """Sink a rigid towed wheel (the fingertip) into one soil, Bekker's Eq. 1.

    s = [3 W / ((3 - n) (k_c + b k_phi) sqrt(D))]^(2 / (2n + 1)); zero load gives exactly 0 and
    a rigid soil gives zeros. Use `sinkage_table` for several soils and the validity mask;
    `float(bekker_sinkage(...))` for one scalar load.

    Args:
        load_n: load W on the wheel, N, >= 0; any shape.
        width_m: wheel (fingertip) width b, m, > 0.
        diameter_m: wheel (fingertip) diameter D, m, > 0.
        soil: the soil.

    Returns:
        Sinkage s, m, shaped like `load_n` (0-d for a scalar).

    Raises:
        GaitbounceError: a negative or non-finite load, or a non-positive width or diameter.
        SoilError: `soil` is not a `Soil`.

    """
    sinkage, _ = sinkage_table(load_n, width_m, diameter_m, [soil])
    return sinkage[0]


def sinkage_table(
    load_n: object, width_m: float, diameter_m: float, soils: Sequence[Soil]
) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate Bekker's Eq. 1 for every soil and every load at once.

    Args:
        load_n: loads W, N, >= 0; any shape L.
        width_m: wheel (fingertip) width b, m, > 0.
        diameter_m: wheel (fingertip) diameter D, m, > 0.
        soils: T soils.

    Returns:
        (sinkage, valid): sinkage s in m, shape (T, *L); valid is a bool array of that shape,
        False where s > MAX_SINKAGE_FRACTION * D, outside the small-sinkage domain of Eq. 1.
        Zero load (s = 0) and rigid soils are always valid.

    Raises:
        GaitbounceError: a negative or non-finite load, a non-positive width or diameter, or a
            sinkage too large to represent.
        SoilError: no soils, or an item that is not a `Soil`.

    """
    try:
        load = np.asarray(load_n, dtype=float)
    except (TypeError, ValueError) as err:
        raise GaitbounceError(f"load_n must be numbers in N, got {load_n!r}") from err
    if not np.isfinite(load).all():
        raise GaitbounceError("load_n must be finite (N); it contains NaN or inf")
    if (load < 0).any():
        raise GaitbounceError(f"load_n must be >= 0 N; the smallest is {load.min():g} N")
    width = _positive_scalar(width_m, "width_m", "m")
    diameter = _positive_scalar(diameter_m, "diameter_m", "m")
    soils = tuple(soils)
    if not soils or not all(isinstance(soil, Soil) for soil in soils):
        raise SoilError(f"soils must be a non-empty sequence of Soil, got {soils!r}")
    scale, exponent = eq1_coefficients(soils, width, diameter)
    per_soil = (len(soils),) + (1,) * load.ndim
    with np.errstate(over="ignore"):  # reported below, in one line
        sinkage = np.power(load * scale.reshape(per_soil), exponent.reshape(per_soil))
    if not np.isfinite(sinkage).all():
        raise GaitbounceError("Eq. 1 overflowed: the load is far too large for these soils")
    return sinkage, sinkage <= MAX_SINKAGE_FRACTION * diameter


@functools.lru_cache(maxsize=64)
def eq1_coefficients(
    soils: tuple[Soil, ...], width_m: float, diameter_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-soil (scale, exponent) with s = (W * scale)^exponent; rigid soils get (0, 1)."""
    scale, exponent = eq1_arrays(
        np.array([soil.n for soil in soils]),
        np.array([soil.k_c for soil in soils]),
        np.array([soil.k_phi for soil in soils]),
        np.array([soil.rigid for soil in soils]),
        width_m,
        diameter_m,
    )
    scale.setflags(write=False)
    exponent.setflags(write=False)
    return scale, exponent


def eq1_arrays(
    n: np.ndarray,
    k_c: np.ndarray,
    k_phi: np.ndarray,
    rigid: np.ndarray,
    width_m: float,
    diameter_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """`eq1_coefficients` of soil parameters given as arrays of one shape.

    For perturbed patches, (R, T): (scale, exponent) of that shape; rigid entries get (0, 1).
    """
    modulus = np.where(rigid, 1.0, k_c + width_m * k_phi)  # rigid: unused, no division by 0
    with np.errstate(over="ignore", divide="ignore"):
        scale = np.where(rigid, 0.0, 3.0 / ((3.0 - n) * modulus * math.sqrt(diameter_m)))
    exponent = np.where(rigid, 1.0, 2.0 / (2.0 * n + 1.0))
    return scale, exponent


def _positive_scalar(value: object, field: str, unit: str) -> float:
    # np.ndim takes any object at run time (it falls back to np.asarray); its stub wants ArrayLike
    if np.ndim(value) != 0 or isinstance(value, bool | str):  # type: ignore[arg-type]
        raise GaitbounceError(f"{field} must be a single number in {unit}, got {value!r}")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as err:
        raise GaitbounceError(f"{field} must be a number in {unit}, got {value!r}") from err
    if not math.isfinite(number) or number <= 0.0:
        raise GaitbounceError(f"{field} must be a finite number > 0 {unit}, got {value!r}")
    return number
