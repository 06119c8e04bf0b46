"""Checkpoints of an evolution run, and its config.json, written sealed and read as untrusted.

`checkpoint/state-GGGGGG.npz` holds the GA's arrays (population, fitness, per-individual
objective values) and `checkpoint/state.json` its JSON state (generation, the generator's
`bit_generator.state`, settings) with the run's history so far. `state.json` is written last
and names the npz it belongs to, so a kill at any instant leaves either the previous or the new
checkpoint, never a mix. No pickle: `np.load(..., allow_pickle=False)`.

Seals: config.json records `sha256`, the SHA-256 of its own JSON text (`files.json_text`)
without that key; state.json records `npz_sha256` (the npz's bytes), `config_sha256`
(config.json's bytes) and `sha256` over the rest of itself, written last. Any edit of either
file or of the npz is a "checkpoint modified" error, unless the user passes
`--accept-modified`, which is then recorded in config.json (`accepted_modifications`).

Reading back (`--resume`) treats the folder as untrusted input, edited or not: every file is a
regular file (no symbolic link, no device) of bounded size (`MAX_FILE_BYTES`,
`MAX_CHECKPOINT_BYTES`) read before it is parsed; the npz is named by the writer's exact
pattern (`state-GGGGGG.npz` of its generation) inside the checkpoint folder; it is an
uncompressed zip of exactly the writer's members; every field is type- and range-checked
against config.json's settings (shapes, finite values but the +inf fitness of a gait ranked
last, in the fitness, the best-so-far key and history's fitness_best/_mean, genes within
`MAX_GENE_ABS_DEG`,
generation, evaluations and stall consistent with the history, the generator's state); and
`check_scores` re-scores the population, which must reproduce its stored fitness.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gaitbounce import files
from gaitbounce.errors import CheckpointError
from gaitbounce.evolution.config import RunConfig, check_run_document, saved_run_config
from gaitbounce.evolution.ga import GeneticAlgorithm
from gaitbounce.files import document_sha256, json_text
from gaitbounce.limits import (
    MAX_CHECKPOINT_BYTES,
    MAX_FILE_BYTES,
    MAX_GENE_ABS_DEG,
    MAX_GENERATIONS,
    parse_decimal,
    read_bytes,
)
from gaitbounce.model.gait import GENOME_LENGTH
from gaitbounce.model.objectives import OBJECTIVE_KEYS

__all__ = [
    "CHECKPOINT_DIR",
    "CONFIG_FILE",
    "NPZ_PATTERN",
    "STATE_FILE",
    "SavedRun",
    "check_scores",
    "config_json_text",
    "open_saved_run",
    "restore_ga",
    "with_accepted",
    "write_checkpoint",
]

CHECKPOINT_DIR = "checkpoint"
STATE_FILE = "state.json"
CONFIG_FILE = "config.json"
NPZ_PATTERN = re.compile(r"state-\d{6}\.npz")
_STATE_KEYS = ("npz", "npz_sha256", "ga", "history", "timings")
_GA_KEYS = ("generation", "evaluations", "stall", "n_objectives", "settings", "rng")
_UINT128 = 2**128
_SCORE_RTOL = 1e-9  # re-scored fitness: the evaluation is deterministic; this spares BLAS ulps


def config_json_text(doc: Mapping[str, Any]) -> str:
    """config.json's text: `doc` with its `sha256` seal added (any old one replaced)."""
    return json_text(_sealed(doc))


def _sealed(doc: Mapping[str, Any]) -> dict[str, Any]:
    body = {k: v for k, v in doc.items() if k != "sha256"}
    return {**body, "sha256": document_sha256(body)}


def write_checkpoint(
    out: Path, ga: GeneticAlgorithm, history: list[list[str]], timings: list[list[str]]
) -> None:
    """Write the GA's state and the run's history and timings so far into out/checkpoint."""
    arrays, meta = ga.state()
    ck = out / CHECKPOINT_DIR
    ck.mkdir(parents=True, exist_ok=True)
    name = f"state-{ga.generation:06d}.npz"
    buf = io.BytesIO()
    # numpy's stub lets mypy match **arrays to the allow_pickle: bool keyword; all are arrays
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    payload = buf.getvalue()
    files.write_bytes(ck / name, payload)
    doc = {
        "npz": name,
        "npz_sha256": hashlib.sha256(payload).hexdigest(),
        "config_sha256": files.file_sha256(out / CONFIG_FILE),
        "ga": meta,
        "history": history,
        "timings": timings,
    }
    files.write_text(ck / STATE_FILE, json_text(_sealed(doc)))
    for old in ck.glob("state-*.npz"):
        if old.name != name:
            old.unlink(missing_ok=True)


# ------------------------------------------------------------------------------ reading
@dataclass(frozen=True)
class SavedRun:
    """A run folder's config.json and checkpoint, read, parsed and their seals checked.

    Attributes:
        out: the run folder.
        config: config.json's document (its `sha256` seal removed).
        settings: the `RunConfig` its settings describe.
        state: state.json's document, or None when the run was killed before a checkpoint.
        arrays: the npz's arrays (with `state`).
        modified: the files whose seal failed, accepted by `--accept-modified` (else empty).

    """

    out: Path
    config: dict[str, Any]
    settings: RunConfig
    state: dict[str, Any] | None
    arrays: dict[str, np.ndarray] | None
    modified: tuple[str, ...]


def open_saved_run(out: Path, accept_modified: bool = False) -> SavedRun:
    """Read out/config.json and out/checkpoint as untrusted input (module docstring).

    Raises:
        CheckpointError: a file is missing, not a regular file, too large, malformed, or
            modified (its seal fails) without `accept_modified`.
        ConfigError: config.json's settings are invalid.
        ModelVersionError: the run was written by another model version.

    """
    config_bytes = _read(out / CONFIG_FILE, "config.json", MAX_FILE_BYTES)
    config = _json_object(config_bytes, CONFIG_FILE, out)
    check_run_document(config, out)
    if not isinstance(config.get("settings"), dict):
        raise CheckpointError(f"{out / CONFIG_FILE}: 'settings' must be a JSON object")
    problems = []  # (file, reason)
    if "sha256" not in config:
        problems.append((CONFIG_FILE, "records no hash"))
    elif config["sha256"] != document_sha256({k: v for k, v in config.items() if k != "sha256"}):
        problems.append((CONFIG_FILE, "does not match its hash"))
    state = arrays = None
    ck = out / CHECKPOINT_DIR
    if os.path.lexists(ck) and (ck.is_symlink() or not ck.is_dir()):
        raise CheckpointError(f"{ck} must be a folder (not a symbolic link or a file)")
    if os.path.lexists(ck / STATE_FILE):
        state, arrays, npz_bytes = _read_checkpoint(ck, out)
        if "sha256" not in state:
            problems.append((f"{CHECKPOINT_DIR}/{STATE_FILE}", "records no hash"))
        elif state["sha256"] != document_sha256({k: v for k, v in state.items() if k != "sha256"}):
            problems.append((f"{CHECKPOINT_DIR}/{STATE_FILE}", "does not match its hash"))
        if state.get("npz_sha256") != hashlib.sha256(npz_bytes).hexdigest():
            problems.append((f"{CHECKPOINT_DIR}/{state['npz']}", "does not match its hash"))
        if state.get("config_sha256") != hashlib.sha256(config_bytes).hexdigest():
            if not problems or problems[0][0] != CONFIG_FILE:
                problems.insert(0, (CONFIG_FILE, "is not the one the checkpoint was written with"))
    settings = saved_run_config(config, out)
    if problems and not accept_modified:
        reasons = "; ".join(f"{name} {why}" for name, why in problems)
        raise CheckpointError(
            f"checkpoint modified: in {out}, {reasons}: the run's files were edited since "
            "gaitbounce wrote them; restore them, or pass --accept-modified to continue from "
            "the edited files (recorded in config.json)"
        )
    config.pop("sha256", None)
    modified = tuple(dict.fromkeys(name for name, _ in problems))
    return SavedRun(out, config, settings, state, arrays, modified)


def with_accepted(
    doc: Mapping[str, Any], modified: Sequence[str], generation: int | None
) -> dict[str, Any]:
    """config.json's `doc` with an accepted modification appended to `accepted_modifications`."""
    done = doc.get("accepted_modifications")
    done = list(done) if isinstance(done, list) else []
    done.append({"files": list(modified), "generation": generation})
    return {**doc, "accepted_modifications": done}


def _read(path: Path, what: str, limit: int) -> bytes:
    return read_bytes(path, what, CheckpointError, limit, follow_symlinks=False)


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not allowed (JSON has no NaN or infinity)")


def _json_object(data: bytes, name: str, out: Path) -> dict[str, Any]:
    try:
        doc = json.loads(data.decode("utf-8"), parse_constant=_refuse_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as err:
        raise CheckpointError(f"{out}: {name} is not valid JSON: {err}") from None
    if not isinstance(doc, dict):
        raise CheckpointError(f"{out}: {name} must hold a JSON object, got {type(doc).__name__}")
    return doc


def _read_checkpoint(ck: Path, out: Path) -> tuple[dict[str, Any], dict[str, np.ndarray], bytes]:
    state = _json_object(
        _read(ck / STATE_FILE, "checkpoint", MAX_CHECKPOINT_BYTES),
        f"{CHECKPOINT_DIR}/{STATE_FILE}",
        out,
    )
    where = f"{ck / STATE_FILE}"
    for key in _STATE_KEYS:
        if key not in state:
            raise CheckpointError(f"{where}: field {key} is missing")
    ga = state["ga"]
    if not isinstance(ga, dict):
        raise CheckpointError(f"{where}: field ga must be a JSON object")
    for key in _GA_KEYS:
        if key not in ga:
            raise CheckpointError(f"{where}: field ga.{key} is missing")
    for key in ("history", "timings"):
        rows = state[key]
        if not isinstance(rows, list) or not all(
            isinstance(r, list) and all(isinstance(v, str) for v in r) for r in rows
        ):
            raise CheckpointError(f"{where}: field {key} must be a list of rows of strings")
    name = state["npz"]
    if not isinstance(name, str) or not NPZ_PATTERN.fullmatch(name):
        raise CheckpointError(
            f"{where}: field npz must name a file state-GGGGGG.npz in {ck}, got {name!r:.80}"
        )
    path = ck / name
    payload = _read(path, "checkpoint npz", MAX_CHECKPOINT_BYTES)
    return state, _npz_arrays(payload, path), payload


def _npz_arrays(payload: bytes, path: Path) -> dict[str, np.ndarray]:
    """The arrays of an npz as `np.savez` writes it: a zip of stored (not compressed) members."""
    try:
        with zipfile.ZipFile(io.BytesIO(payload)) as archive:
            infos = archive.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError) as err:
        raise CheckpointError(f"checkpoint npz {path} is not a valid npz (zip): {err}") from None
    want = {"population.npy", "fitness.npy", "best_key.npy"}
    want |= {f"info__{k}.npy" for k in OBJECTIVE_KEYS}
    names = [i.filename for i in infos]
    if sorted(names) != sorted(want):
        raise CheckpointError(
            f"checkpoint npz {path}: its members {sorted(names)[:12]} are not the writer's "
            f"{sorted(want)}"
        )
    for info in infos:
        if info.compress_type != zipfile.ZIP_STORED or info.file_size != info.compress_size:
            raise CheckpointError(
                f"checkpoint npz {path}: member {info.filename} is compressed; the writer "
                "stores members uncompressed"
            )
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as data:
            return {k: np.asarray(data[k]) for k in data.files}
    except Exception as err:  # numpy's reader raises many kinds for a corrupt member
        raise CheckpointError(
            f"checkpoint npz {path} cannot be read without pickle: {type(err).__name__}: "
            f"{' '.join(str(err).split())[:200]}"
        ) from None


# ------------------------------------------------------------------------------ validation
def restore_ga(
    saved: SavedRun,
    columns: Sequence[str],
    history_header: Sequence[str],
    initialize: Any,
    mutate_start: Any,
    cull: Any,
) -> tuple[GeneticAlgorithm, list[list[str]], list[list[str]]]:
    """The GA, history and timings of `saved`'s checkpoint, every field checked first.

    Raises:
        CheckpointError: a field of the wrong type or shape, out of range, or inconsistent with
            config.json's settings or with the history (the message names it).

    """
    assert saved.state is not None and saved.arrays is not None
    state, arrays, config = saved.state, saved.arrays, saved.settings
    ck = saved.out / CHECKPOINT_DIR
    where = f"{ck / STATE_FILE}"
    meta = state["ga"]
    pop_size, n_obj = config.population, len(columns)

    def bad(field: str, why: str) -> CheckpointError:
        array = field in arrays  # an array of the npz, else a field of state.json
        return CheckpointError(f"{ck / state['npz'] if array else where}: {field} {why}")

    generation = _int(meta["generation"], "ga.generation", 0, MAX_GENERATIONS, bad)
    if state["npz"] != f"state-{generation:06d}.npz":
        raise bad("ga.generation", f"is {generation} but the npz is {state['npz']}")
    if meta["n_objectives"] != n_obj or isinstance(meta["n_objectives"], bool):
        raise bad("ga.n_objectives", f"must be {n_obj} (objective {config.objective!r})")
    if meta["settings"] != config.ga.to_dict():
        raise bad("ga.settings", "differ from config.json's settings")
    _rng(meta["rng"], bad)
    # arrays: dtype, shape, range
    population = arrays["population"]
    if population.dtype != np.int64 or population.shape != (pop_size, GENOME_LENGTH):
        raise bad(
            "population",
            f"must be int64 of shape ({pop_size}, {GENOME_LENGTH}), got "
            f"{population.dtype} {population.shape}",
        )
    if np.any(np.abs(population) > MAX_GENE_ABS_DEG):
        raise bad("population", f"holds a gene beyond +-{MAX_GENE_ABS_DEG} deg")
    for key, shape in [("fitness", (pop_size, n_obj)), ("best_key", (n_obj,))] + [
        (f"info__{k}", (pop_size,)) for k in OBJECTIVE_KEYS
    ]:
        value = arrays[key]
        if value.dtype != np.float64 or value.shape != shape:
            raise bad(key, f"must be float64 of shape {shape}, got {value.dtype} {value.shape}")
        ranked_last = key in ("fitness", "best_key") and np.isposinf(value)  # a pose's fitness
        if not np.all(np.isfinite(value) | ranked_last):
            raise bad(key, "holds a value that is not finite")
    # history: one row per generation, consistent with the GA's counters
    history, timings = state["history"], state["timings"]
    evaluations = _int(meta["evaluations"], "ga.evaluations", 0, None, bad)
    if len(history) != generation + 1:
        raise bad(
            "history", f"has {len(history)} rows; generation {generation} needs {generation + 1}"
        )
    if len(timings) != generation + 1:
        raise bad(
            "timings", f"has {len(timings)} rows; generation {generation} needs {generation + 1}"
        )
    breed = pop_size if n_obj > 1 else pop_size - config.ga.elite
    ranked_last_ok = {
        i for i, name in enumerate(history_header) if name in ("fitness_best", "fitness_mean")
    }
    for g, row in enumerate(history):
        if len(row) != len(history_header):
            raise bad("history", f"row {g} has {len(row)} columns, not {len(history_header)}")
        if row[0] != str(g) or row[1] != str(pop_size + g * breed):
            raise bad("history", f"row {g} does not count generation {g} and its evaluations")
        for i, v in enumerate(row[2:], start=2):  # "inf": every gait ranked last (+inf)
            if not (_finite(v) or (v == "inf" and i in ranked_last_ok)):
                raise bad("history", f"row {g} holds a value that is not a finite number")
    for g, row in enumerate(timings):
        if (
            len(row) != 3
            or row[0] != str(g)
            or not all(_finite(v) and float(v) >= 0 for v in row[1:])
        ):
            raise bad("timings", f"row {g} is not (generation, wall s, evaluations/s >= 0)")
    if evaluations != pop_size + generation * breed:
        raise bad(
            "ga.evaluations",
            f"is {evaluations}; generation {generation} made {pop_size + generation * breed}",
        )
    stall = _int(meta["stall"], "ga.stall", 0, generation, bad)
    if n_obj == 1:
        best = [float(row[history_header.index("fitness_best")]) for row in history]
        run_min, count = best[0], 0
        for step in best[1:]:
            count = 0 if step < run_min else count + 1
            run_min = min(run_min, step)
        if stall != count:
            raise bad(
                "ga.stall", f"is {stall}; the history's best fitness stalled {count} generations"
            )
        if float(arrays["best_key"][0]) != run_min:
            raise bad("best_key", f"is not the history's best fitness {run_min!r}")
    elif np.any(arrays["best_key"] > arrays["fitness"].min(axis=0)):
        raise bad("best_key", "is worse than the population's best fitness")
    ga = GeneticAlgorithm.from_state(arrays, meta, initialize, mutate_start, cull)
    return ga, [list(r) for r in history], [list(r) for r in timings]


def check_scores(
    saved: SavedRun,
    ga: GeneticAlgorithm,
    fitness: np.ndarray,
    evaluated: np.ndarray | None,
    info: Mapping[str, np.ndarray],
    last_row: Sequence[str],
    history_row: Callable[[], Sequence[str]],
) -> None:
    """The population re-scored (`fitness`, `info`) must reproduce the stored values.

    `evaluated`: the genomes as evaluated, which a Lamarckian population holds (None:
    Baldwinian). `history_row`: recomputes the last history row from the restored GA (called
    only once the scores match: stored values of 1e300 would overflow its statistics).

    Raises:
        CheckpointError: they differ (the message says what).

    """
    assert ga.fitness is not None and ga.population is not None
    assert saved.state is not None
    where = f"{saved.out / CHECKPOINT_DIR / saved.state['npz']}"
    same = evaluated is None or np.array_equal(evaluated, ga.population)
    same = same and _close(np.asarray(fitness, dtype=float).reshape(ga.fitness.shape), ga.fitness)
    same = same and all(
        _close(np.asarray(info[k], dtype=float), ga.info[k]) for k in OBJECTIVE_KEYS
    )
    if not same:
        raise CheckpointError(
            f"{where}: the population's stored fitness does not match its re-scoring under "
            "config.json's settings (robot, soils, objective, weights); the checkpoint is not "
            "one this run wrote"
        )
    if list(last_row) != list(history_row()):
        raise CheckpointError(
            f"{saved.out / CHECKPOINT_DIR / STATE_FILE}: the last history row does not match the "
            "population's statistics"
        )


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=_SCORE_RTOL, atol=0.0))


def _finite(text: str) -> bool:
    value = parse_decimal(text)  # strict: no 'nan', 'inf', '1_0' or spaces
    return value is not None and bool(np.isfinite(value))


def _int(value: object, field: str, low: int, high: int | None, bad: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise bad(field, f"must be an integer, got {value!r:.40}")
    if value < low or (high is not None and value > high):
        limit = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise bad(field, f"must be {limit}, got {value}")
    return value


def _rng(doc: object, bad: Any) -> np.random.Generator:
    """The PCG64 generator of a `bit_generator.state` document, its every field checked."""
    if not isinstance(doc, dict) or doc.get("bit_generator") != "PCG64":
        found = doc.get("bit_generator") if isinstance(doc, dict) else doc
        raise bad("ga.rng.bit_generator", f"must be 'PCG64' (numpy's default), got {found!r:.40}")
    inner = doc.get("state")
    ok = (
        set(doc) == {"bit_generator", "state", "has_uint32", "uinteger"}
        and isinstance(inner, dict)
        and set(inner) == {"state", "inc"}
        and all(
            isinstance(v, int) and not isinstance(v, bool) and 0 <= v < _UINT128
            for v in inner.values()
        )
        and doc["has_uint32"] in (0, 1)
        and not isinstance(doc["has_uint32"], bool)
        and isinstance(doc["uinteger"], int)
        and not isinstance(doc["uinteger"], bool)
        and 0 <= doc["uinteger"] < 2**32
    )
    if not ok:
        raise bad("ga.rng", "is not a PCG64 state (state, inc < 2^128; has_uint32 0/1; uinteger)")
    bit_gen = np.random.PCG64()
    try:
        bit_gen.state = doc  # type: ignore[assignment]  # checked above
    except (ValueError, TypeError, OverflowError) as err:
        raise bad("ga.rng", f"is refused by numpy: {err}") from None
    return np.random.Generator(bit_gen)
