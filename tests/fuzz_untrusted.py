"""Fuzz targets for the input classes of issue 19, beside tests/fuzz_targets.py (issue 9).

- `tree`: URDFs of every tree shape and size (chains, stars, combs, random trees of 0-600 extra
  links), with collision and visual shapes, extreme inertias and masses, deep XML nesting:
  load within seconds with finite kinematics, or a `RobotModelError`; never a crash.
- `tamper`: a finished run folder with its config.json, state.json or npz edited (a field
  replaced, deleted, an array rescaled or retyped, bytes flipped, a file truncated or replaced
  by a link), re-sealed or not, resumed with or without `--accept-modified`: exit 0 with finite
  outputs, or exit 1 with one `error:` line and the folder unchanged.
- `unicode`: gait and soil names with control characters, escape sequences, bidi overrides,
  lone surrogates, BOMs, NULs: whatever `evaluate` / `soils` print is printable text.
- `extreme`: extreme finite numbers (5e-324 ... 1.8e308, 2^63) in run configs and soil files:
  every resolved config scores the preset gaits to finite fitness, every loaded soil to finite
  objectives (before: `[weights]` of 1e308 gave inf).

Each `check_*` counts its cases in `tests.fuzz_targets.COUNTS`.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st

from gaitbounce import cli
from gaitbounce.evolution.checkpoint import NPZ_PATTERN
from gaitbounce.evolution.config import resolve_config
from gaitbounce.evolution.registry import EVOLVE_OBJECTIVES
from gaitbounce.files import LOCK_FILE, printable
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import Gait
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import load_soils
from tests.fuzz_targets import (
    COUNTS,
    SHIPPED_URDF,
    SWIMMING,
    VALID_SOIL,
    _toml_value,
    assert_finite,
    expect_package_error,
)

URDF_LOAD_SECONDS = 20.0  # any URDF inside the bounds loads in 0.1 s; outside, it is refused

# ------------------------------------------------------------------------------ URDF trees
_MASSES = ("0.001", "1e-6", "1e-7", "1e-20", "0", "-0.1", "1e6", "1e-300", "5e-324")
_INERTIAS = (
    (1e-9, 0, 0, 1e-9, 0, 1e-9),  # a small ball
    (2e-3, 0, 0, 1e-12, 0, 2e-3),  # a thin rod: the triangle inequality with equality
    (1e-3, 0, 0, 1e-3, 0, 3e-3),  # breaks the triangle inequality
    (-1e-3, 0, 0, 1e-3, 0, 1e-3),  # negative
    (1e-3, 2e-3, 0, 1e-3, 0, 1e-3),  # not positive definite
    (0, 0, 0, 0, 0, 0),
    (1e-300, 0, 0, 1e-300, 0, 1e-300),
    (1e6, 0, 0, 1e6, 0, 1e6),
)


@st.composite
def urdf_trees(draw: st.DrawFn) -> str:
    """The shipped robot plus a tree of extra fixed links of a drawn shape and size."""
    count = draw(st.sampled_from((0, 1, 31, 32, 33, 243, 244, 600)) | st.integers(0, 300))
    shape = draw(st.sampled_from(("chain", "star", "comb", "random")))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    visual_rate, collision_rate, inertial_rate = (draw(st.floats(0, 1)) for _ in range(3))
    box = '<geometry><box size="0.001 0.001 0.001"/></geometry>'
    parts = []
    for i in range(count):
        if shape == "chain":
            j = i - 1
        elif shape == "star":
            j = -1
        elif shape == "comb":  # a spine on the even links, one tooth on each
            j = i - 2 if i % 2 == 0 else i - 1
        else:
            j = int(rng.integers(-1, i))
        parent = "body" if j < 0 else f"c{j}"
        body = ""
        if rng.random() < inertial_rate:
            mass = _MASSES[int(rng.integers(len(_MASSES)))]
            values = _INERTIAS[int(rng.integers(len(_INERTIAS)))]
            keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
            attrs = " ".join(f'{k}="{v!r}"' for k, v in zip(keys, values, strict=True))
            body += f'<inertial><mass value="{mass}"/><inertia {attrs}/></inertial>'
        body += f"<visual>{box}</visual>" * int(rng.random() < visual_rate)
        body += f"<collision>{box}</collision>" * int(rng.random() < collision_rate)
        parts.append(
            f'<link name="c{i}">{body}</link><joint name="j{i}" type="fixed">'
            f'<parent link="{parent}"/><child link="c{i}"/></joint>\n'
        )
    nesting = draw(st.sampled_from((0, 0, 0, 10, 31, 32, 100, 20_000)))
    parts.append("<extra>" * nesting + "</extra>" * nesting)
    return SHIPPED_URDF.replace("</robot>", "".join(parts) + "</robot>")


def check_urdf_tree(text: str) -> str:
    """Load the tree: a finite robot within `URDF_LOAD_SECONDS`, or a package error."""
    COUNTS["tree"] += 1
    start = time.perf_counter()
    try:
        robot = Robot.from_urdf_string(text)
    except Exception as err:
        expect_package_error(err)
        outcome = "refused"
    else:
        q = np.radians([[0.0, 0.0, 0.0], [20.0, -30.0, 45.0]])
        kin = robot.kinematics(q)
        assert_finite([kin.fingertip, kin.elbow, kin.center_of_mass], "kinematics")
        assert_finite(robot.fingertip_load(q), "fingertip load")
        assert robot.params.total_mass_kg > 0.0
        outcome = "loaded"
    elapsed = time.perf_counter() - start
    assert elapsed < URDF_LOAD_SECONDS, f"{len(text)} bytes took {elapsed:.1f} s ({outcome})"
    return outcome


# ------------------------------------------------------------------------------ tampering
_BASE_RUN = ["--seed", "3", "--population", "8", "--generations", "2", "--checkpoint-every", "1"]
_BASE_RUN += ["--no-progress", "--no-figures"]
_EXTREME = (
    5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, 1e-9, 0.0, -0.0, 1e-6, 0.5, 1e6,
    1e300, 1.7976931348623157e308, -1.7976931348623157e308, 2**53 + 1, 2**63 - 1, -(2**63),
)  # fmt: skip
_NEW_VALUES = st.one_of(
    st.sampled_from(_EXTREME),
    st.integers(-3, 12),
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    st.just([]),
    st.just({}),
    st.just("state-000002.npz"),
    st.just("/dev/zero"),
    st.just("../config.json"),
)
_NOT_EDITED = ("generations", "max_evaluations")  # a run of 10^18 generations would never end


def make_base_run(folder: Path) -> Path:
    """A finished run (8 gaits, 2 generations, a checkpoint each) to tamper with."""
    out = folder / "base"
    if not (out / "checkpoint" / "state.json").is_file():
        with contextlib.redirect_stdout(io.StringIO()):
            assert cli.main(["evolve", "--out", str(out), *_BASE_RUN]) == 0
    return out


def _leaves(doc: object, path: tuple = ()) -> list[tuple]:
    if isinstance(doc, dict):
        found = [path] if path else []
        for key, value in doc.items():
            found += _leaves(value, (*path, key))
        return found
    if isinstance(doc, list):
        found = [path]
        for i, value in enumerate(doc[:6]):
            found += _leaves(value, (*path, i))
        return found
    return [path]


@st.composite
def tamperings(draw: st.DrawFn, base: Path) -> dict[str, Any]:
    """A recipe of 1-2 edits of the base run's files, whether to re-seal, whether to accept."""
    docs = {
        "config.json": json.loads((base / "config.json").read_text()),
        "state.json": json.loads((base / "checkpoint" / "state.json").read_text()),
    }
    edits = []
    for _ in range(draw(st.integers(1, 2))):
        kind = draw(st.sampled_from(("field", "field", "drop", "array", "bytes", "cut", "link")))
        if kind in ("field", "drop"):
            file = draw(st.sampled_from(("config.json", "state.json")))
        elif kind == "array":
            file = "npz"
        else:
            file = draw(st.sampled_from(("config.json", "state.json", "npz")))
        edit: dict[str, Any] = {"kind": kind, "file": file}
        if kind in ("field", "drop"):
            paths = [p for p in _leaves(docs[file]) if not set(p) & set(_NOT_EDITED)]
            edit["path"] = paths[draw(st.integers(0, len(paths) - 1))]
            edit["value"] = draw(_NEW_VALUES)
        elif kind == "array":
            edit["key"] = draw(
                st.sampled_from(("population", "fitness", "best_key", "info__energy"))
            )
            edit["op"] = draw(st.sampled_from(("scale", "nan", "float", "int8", "short", "gene")))
            edit["value"] = draw(st.sampled_from(_EXTREME))
        elif kind in ("bytes", "cut"):
            edit["at"] = draw(st.floats(0, 1))
            edit["junk"] = draw(st.binary(min_size=1, max_size=4))
        edits.append(edit)
    return {"edits": edits, "seal": draw(st.booleans()), "accept": draw(st.booleans())}


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _json(doc: object) -> str:
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def _apply(out: Path, edit: dict[str, Any]) -> None:
    ck = out / "checkpoint"
    path = {"config.json": out / "config.json", "state.json": ck / "state.json"}.get(
        edit["file"], ck / _npz_name(out)
    )
    if path.is_symlink():
        return  # never edit through a link (it may point at /dev/zero)
    kind = edit["kind"]
    if kind in ("field", "drop") and "path" in edit:
        doc = json.loads(path.read_text())
        *parents, last = edit["path"]
        node = doc
        for key in parents:
            node = node[key]
        if kind == "drop" and isinstance(node, dict):
            node.pop(last, None)
        else:
            node[last] = edit["value"]
        path.write_text(json.dumps(doc, indent=2))  # may hold NaN-free extremes only
    elif kind == "array":
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        key, op, value = edit["key"], edit["op"], edit["value"]
        a = arrays[key]
        arrays[key] = {
            "scale": lambda: a * value,
            "nan": lambda: np.full_like(a, np.nan, dtype=float),
            "float": lambda: a.astype(float),
            "int8": lambda: a.astype(np.int8),
            "short": lambda: a[:-1],
            "gene": lambda: np.where(np.arange(a.size).reshape(a.shape) == 0, value, a),
        }[op]()
        buf = io.BytesIO()
        with np.errstate(all="ignore"):
            np.savez(buf, **arrays)
        path.write_bytes(buf.getvalue())
    elif kind in ("bytes", "cut"):
        data = path.read_bytes()
        at = int(edit["at"] * len(data))
        data = data[:at] if kind == "cut" else data[:at] + edit["junk"] + data[at + 1 :]
        path.write_bytes(data)
    elif kind == "link":
        path.unlink()
        path.symlink_to("/dev/zero")


def _npz_name(out: Path) -> str:
    """The npz state.json names, if it is a plain file naming one the writer's way."""
    state = out / "checkpoint" / "state.json"
    with contextlib.suppress(Exception):
        if not state.is_symlink():
            name = json.loads(state.read_text()).get("npz")
            if isinstance(name, str) and NPZ_PATTERN.fullmatch(name):
                return name
    return "state-000002.npz"


def _seal(out: Path) -> None:
    """Recompute every hash, as a deliberate forger would (skipped where a file is broken)."""
    ck = out / "checkpoint"
    files = (out / "config.json", ck / "state.json", ck / _npz_name(out))
    if any(path.is_symlink() for path in files):
        return  # never read through a link (it may point at /dev/zero)
    with contextlib.suppress(Exception):
        config = json.loads((out / "config.json").read_text())
        config.pop("sha256", None)
        config["sha256"] = _sha(_json(config).encode())
        (out / "config.json").write_text(_json(config))
    with contextlib.suppress(Exception):
        state = json.loads((ck / "state.json").read_text())
        state.pop("sha256", None)
        state["npz_sha256"] = _sha((ck / _npz_name(out)).read_bytes())
        state["config_sha256"] = _sha((out / "config.json").read_bytes())
        state["sha256"] = _sha(_json(state).encode())
        (ck / "state.json").write_text(_json(state))


def _snapshot(out: Path) -> dict[str, bytes | str]:
    found: dict[str, bytes | str] = {}
    for path in sorted(out.rglob("*")):
        if path.name == LOCK_FILE:
            continue
        rel = str(path.relative_to(out))
        if path.is_symlink():
            found[rel] = f"-> {os.readlink(path)}"
        elif path.is_file():
            found[rel] = path.read_bytes()
    return found


def check_tampering(recipe: dict[str, Any], base: Path, folder: Path) -> str:
    """Resume the edited run: finite outputs, or one error line and the folder unchanged."""
    COUNTS["tamper"] += 1
    out = folder / "tampered"
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(base, out, symlinks=True)
    for edit in recipe["edits"]:
        with contextlib.suppress(Exception):
            _apply(out, edit)  # an edit the file's state no longer allows is skipped
    if recipe["seal"]:
        _seal(out)
    before = _snapshot(out)
    argv = ["evolve", "--resume", str(out), "--no-progress", "--no-figures"]
    argv += ["--accept-modified"] * recipe["accept"]
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = cli.main(argv)
    err = stderr.getvalue()
    assert code in (0, 1), (recipe, code, err)
    assert "Traceback" not in err, (recipe, err)
    if code == 1:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (recipe, err)
        assert _snapshot(out) == before, (recipe, "a refused resume changed the folder")
        return "refused"
    for row in (out / "history.csv").read_text().splitlines()[1:]:
        assert_finite([float(v) for v in row.split(",")], "history.csv")
    Gait.from_json(out / "best_gait.json")
    return "resumed"


# ------------------------------------------------------------------------------ unicode
_NASTY = (
    "\x1b[2J", "\x1b]0;t\x07", "\x07", "\u202e", "\u2028", "\x00", "\ud800", "\udfff",
    "e\u0301", "\ufeff", "\U0001f600", "\r", "\x85", "\t", "\\", '"', "%s", "{0}", "\x7f",
)  # fmt: skip


@st.composite
def unicode_names(draw: st.DrawFn) -> tuple[str, str]:
    """(where, name): a gait or soil name of edge-case characters."""
    parts = draw(st.lists(st.sampled_from(_NASTY) | st.text(max_size=4), min_size=1, max_size=5))
    if draw(st.integers(0, 9)) == 0:
        parts.append("x" * draw(st.sampled_from((300, 100_000))))
    return draw(st.sampled_from(("gait", "soil-csv", "soil-toml"))), "".join(parts)


def check_unicode_name(case: tuple[str, str], folder: Path) -> str:
    """Load a file with the name through the CLI: what it prints is printable."""
    COUNTS["unicode"] += 1
    where, name = case
    if where == "gait":
        path = folder / "name_gait.json"
        path.write_text(json.dumps({"name": name, "genome": SWIMMING}))  # \ud800 escaped
        argv = ["evaluate", str(path)]
    else:
        values = {
            "key": "fuzz_soil",
            "name": name,
            "n": 0.9,
            "k_c_kN": 20.0,
            "k_phi_kN": 1500.0,
            "cohesion_kPa": 4.0,
            "friction_angle_deg": 28.0,
        }
        if where == "soil-csv":
            path = folder / "name_soils.csv"
            text = ",".join(values) + "\n" + ",".join(str(v) for v in values.values()) + "\n"
        else:
            path = folder / "name_soils.toml"
            text = "[[soil]]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in values.items())
        path.write_bytes(text.encode("utf-8", "surrogatepass"))
        argv = ["soils", "--file", str(path)]
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = cli.main(argv)
    out, err = stdout.getvalue(), stderr.getvalue()
    assert code in (0, 1), (case, code, err)
    assert "Traceback" not in err, (case, err)
    for text in (out, err):
        assert printable(text) == text, (case, "unprintable characters reached the terminal")
        text.encode("utf-8")  # no lone surrogate
    return f"exit {code}"


# ------------------------------------------------------------------------------ extreme
_number = st.sampled_from(_EXTREME) | st.floats(allow_nan=False, allow_infinity=False)


def _toml_number(value: float | int) -> str:
    return str(value) if isinstance(value, int) else repr(float(value))


@st.composite
def extreme_inputs(draw: st.DrawFn) -> tuple[str, str]:
    """(kind, text): a run config or a soil file whose numbers are extreme but finite."""
    if draw(st.booleans()):
        objective = draw(st.sampled_from(("disc+distance", "distance", "energy", "probe")))
        lines = [f'objective = "{objective}"', f"population = {draw(st.integers(4, 12))}"]
        lines.append("[evaluator]")
        for key in draw(
            st.lists(
                st.sampled_from(
                    (
                        "joint_speed_rad_s",
                        "sample_rate_hz",
                        "energy_noncontact_j_per_rad",
                        "energy_contact_j_per_rad",
                    )
                ),
                max_size=3,
                unique=True,
            )
        ):
            lines.append(f"{key} = {_toml_number(draw(_number))}")
        lines.append("[weights]")
        for key in EVOLVE_OBJECTIVES[objective].weight_keys:
            if draw(st.booleans()):
                lines.append(f"{key} = {_toml_number(draw(_number))}")
        return "config", "\n".join(lines) + "\n"
    values = dict(VALID_SOIL)
    for key in draw(st.lists(st.sampled_from(list(values)[2:]), min_size=1, unique=True)):
        values[key] = draw(_number)
    body = "".join(f"{k} = {_toml_value(v)}\n" for k, v in values.items())
    return "soils", "[[soil]]\n" + body


def check_extreme(case: tuple[str, str], folder: Path, robot: Robot) -> str:
    """A config that resolves scores the presets to finite fitness; a soil that loads gives
    finite objectives."""
    COUNTS["extreme"] += 1
    kind, text = case
    path = folder / ("extreme.toml" if kind == "config" else "extreme_soils.toml")
    path.write_text(text)
    genomes = np.array([SWIMMING, [int(v) for v in Gait.preset("probe").genome]])
    try:
        if kind == "config":
            config = resolve_config(path)
            from gaitbounce.model.soils import default_soils

            evaluator = Evaluator(robot, default_soils(), config.evaluator)
            evaluation = evaluator.evaluate(genomes)
            entry = EVOLVE_OBJECTIVES[config.objective]
            assert_finite(entry.score(evaluation, config.weights, evaluator), "fitness")
        else:
            soil = load_soils(path)["fuzz_soil"]
            evaluation = Evaluator(robot, [soil, *load_soils().values()][:3]).evaluate(genomes)
    except Exception as err:
        expect_package_error(err)
        return "refused"
    for key, value in evaluation.objectives.items():
        assert_finite(value, key)
    return "scored"
