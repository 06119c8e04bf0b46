"""Checkpoints and configs as untrusted input (issue 19): the tampering matrix.

A run folder's `config.json` and `checkpoint/` are read back by `--resume`. Before, the npz
named by `state.json` was read from any path (`/dev/zero`, `../`), missing keys or a broken npz
gave tracebacks, and edits that kept the one stored hash (the npz's) consistent were accepted:
NaN in history.csv, a run scored on two soil sets. Now every read is bounded, every name is
matched against the writer's pattern, every field is type- and range-checked, the population is
re-scored against its stored fitness, and a hash over all of config.json and the checkpoint
(written last) makes any edit a "checkpoint modified" error unless `--accept-modified` is given
(and recorded in config.json). Each refusal is one `error:` line and leaves the folder as it was.

The hashes, as documented in docs/reliability.md: config.json's `sha256` is the SHA-256 of its
JSON text (`gaitbounce.files.json_text`) without that key; state.json records the SHA-256 of
the npz bytes (`npz_sha256`) and of config.json's bytes (`config_sha256`), and its own `sha256`
over the rest of it. `_seal` below recomputes them, as a deliberate forger would.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from gaitbounce.cli import main
from gaitbounce.files import LOCK_FILE

# A NaN or overflow born anywhere (the statistics of stored values of 1e300) fails the test.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

RUN = ["--seed", "2", "--population", "8", "--checkpoint-every", "2", "--no-progress"]
RUN += ["--no-figures"]


def _json(doc: object) -> str:
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    out = tmp_path_factory.mktemp("base") / "run"
    assert main(["evolve", "--out", str(out), "--generations", "4", *RUN]) == 0
    return out


@pytest.fixture(scope="module")
def six(tmp_path_factory):
    out = tmp_path_factory.mktemp("six") / "run"
    assert main(["evolve", "--out", str(out), "--generations", "6", *RUN]) == 0
    return out


# ------------------------------------------------------------------------------ editing
def _config(out: Path) -> dict:
    return json.loads((out / "config.json").read_text())


def _state(out: Path) -> dict:
    return json.loads((out / "checkpoint" / "state.json").read_text())


def _npz(out: Path) -> dict[str, np.ndarray]:
    with np.load(out / "checkpoint" / _state(out)["npz"]) as data:
        return {k: data[k] for k in data.files}


def _put_config(out: Path, doc: dict) -> None:
    (out / "config.json").write_text(_json(doc))


def _put_state(out: Path, doc: dict) -> None:
    (out / "checkpoint" / "state.json").write_text(_json(doc))


def _put_npz(out: Path, arrays: dict, keep_old_hash: bool = False) -> None:
    """Rewrite the npz; unless `keep_old_hash`, update `npz_sha256` the way the old format
    checked it (the edits of the issue that kept the stored hash consistent)."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _put_npz_bytes(out, buf.getvalue(), keep_old_hash)


def _put_npz_bytes(out: Path, payload: bytes, keep_old_hash: bool = False) -> None:
    state = _state(out)
    (out / "checkpoint" / state["npz"]).write_bytes(payload)
    if not keep_old_hash:
        state["npz_sha256"] = _sha(payload)
        _put_state(out, state)


def _seal(out: Path) -> None:
    """Recompute every hash after an edit, as a deliberate forger would."""
    config = _config(out)
    config.pop("sha256", None)
    config["sha256"] = _sha(_json(config).encode())
    _put_config(out, config)
    state = _state(out)
    state.pop("sha256", None)
    state["npz_sha256"] = _sha((out / "checkpoint" / state["npz"]).read_bytes())
    state["config_sha256"] = _sha((out / "config.json").read_bytes())
    state["sha256"] = _sha(_json(state).encode())
    _put_state(out, state)


def _edit_state(change: Callable[[dict], object]) -> Callable[[Path], None]:
    def edit(out: Path) -> None:
        doc = _state(out)
        change(doc)
        _put_state(out, doc)

    return edit


def _edit_config(change: Callable[[dict], object]) -> Callable[[Path], None]:
    def edit(out: Path) -> None:
        doc = _config(out)
        change(doc)
        _put_config(out, doc)

    return edit


def _edit_array(key: str, change: Callable[[np.ndarray], object]) -> Callable[[Path], None]:
    def edit(out: Path) -> None:
        arrays = _npz(out)
        result = change(arrays[key])
        if result is not None:
            arrays[key] = result
        _put_npz(out, arrays)

    return edit


def _sealed(edit: Callable[[Path], None]) -> Callable[[Path], None]:
    def forged(out: Path) -> None:
        edit(out)
        _seal(out)

    return forged


def _key(doc: object, key: str) -> int | str:
    return int(key) if isinstance(doc, list) else key


def _set(doc, path: str, value: object) -> None:
    *parents, last = path.split(".")
    for key in parents:
        doc = doc[_key(doc, key)]
    doc[_key(doc, last)] = value


def _drop(path: str) -> Callable[[dict], None]:
    def change(doc: dict) -> None:
        *parents, last = path.split(".")
        for key in parents:
            doc = doc[key]
        del doc[last]

    return change


def _other_soils(doc: dict) -> None:
    """Score on the first two soils only, config.json consistent with itself."""
    doc["soils"] = doc["soils"][:2]
    doc["settings"]["soils"] = [soil["name"] for soil in doc["soils"]]


def _npz_member(out: Path, name: str, data: bytes, how: int = zipfile.ZIP_STORED) -> None:
    arrays = _npz(out)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=how) as archive:
        for key, value in arrays.items():
            member = io.BytesIO()
            np.save(member, value)
            archive.writestr(f"{key}.npy", member.getvalue())
        archive.writestr(name, data)
    _put_npz_bytes(out, buf.getvalue())


def _object_array(out: Path) -> None:
    arrays = _npz(out)
    arrays["fitness"] = np.array([{"a": 1}] * 8, dtype=object)
    buf = io.BytesIO()
    np.savez(buf, **arrays, allow_pickle=True)
    _put_npz_bytes(out, buf.getvalue())


def _deflated(out: Path) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **_npz(out))
    _put_npz_bytes(out, buf.getvalue())


def _state_link(target: str) -> Callable[[Path], None]:
    def edit(out: Path) -> None:
        path = out / "checkpoint" / "state.json"
        path.unlink()
        path.symlink_to(target)

    return edit


def _npz_link(out: Path) -> None:
    path = out / "checkpoint" / _state(out)["npz"]
    path.unlink()
    path.symlink_to("/dev/zero")


def _huge_state(out: Path) -> None:
    with open(out / "checkpoint" / "state.json", "r+b") as handle:
        handle.truncate(200 * 1024 * 1024)  # sparse: no disk used


def _config_link(out: Path) -> None:
    (out / "config.json").unlink()
    (out / "config.json").symlink_to("/dev/zero")


# (id, edit, words the one error line must contain)
MODIFIED = [
    ("generation+1", _edit_state(lambda d: _set(d, "ga.generation", 5)), "checkpoint modified"),
    ("history-edited", _edit_state(lambda d: _set(d["history"][2], "2", "-1.0")), "modified"),
    ("timings-edited", _edit_state(lambda d: _set(d["timings"][1], "1", "9.0")), "modified"),
    ("fitness-nan", _edit_array("fitness", lambda a: np.full_like(a, np.nan)), "modified"),
    ("population-edited", _edit_array("population", lambda a: a.__setitem__((0, 5), 7)), "modif"),
    ("config-seed", _edit_config(lambda d: _set(d, "settings.seed", 7)), "checkpoint modified"),
    ("config-soils", _edit_config(_other_soils), "checkpoint modified"),
    ("config-no-hash", _edit_config(_drop("sha256")), "records no hash"),
    ("state-no-hash", _edit_state(_drop("sha256")), "records no hash"),
]
FORGED = [
    ("generation+1", _edit_state(lambda d: _set(d, "ga.generation", 5)), "generation"),
    ("history-row", _edit_state(lambda d: _set(d["history"][4], "2", "-1.0")), "history"),
    ("history-nan", _edit_state(lambda d: _set(d["history"][1], "3", "nan")), "history"),
    ("history-short", _edit_state(lambda d: d["history"].pop()), "history"),
    ("fitness-nan", _edit_array("fitness", lambda a: np.full_like(a, np.nan)), "fitness"),
    ("fitness-better", _edit_array("fitness", lambda a: a - 1.0), "does not match"),
    # found by scripts/fuzz.py: statistics of 1e300 overflowed (a RuntimeWarning on stderr)
    ("fitness-1e300", _edit_array("fitness", lambda a: a * 1e300), "does not match"),
    ("population-gene", _edit_array("population", lambda a: a.__setitem__((0, 5), 7)), "match"),
    ("population-limit", _edit_array("population", lambda a: a.__setitem__((0, 0), 4000)), "gene"),
    ("info-energy", _edit_array("info__energy", lambda a: a * 0.5), "does not match"),
    ("best-key-nan", _edit_array("best_key", lambda a: np.full_like(a, np.nan)), "best_key"),
    ("config-soils", _edit_config(_other_soils), "soils"),
    ("ga-settings", _edit_state(lambda d: _set(d, "ga.settings.elite", 3)), "settings"),
    ("n-objectives", _edit_state(lambda d: _set(d, "ga.n_objectives", 3)), "n_objectives"),
    ("stall", _edit_state(lambda d: _set(d, "ga.stall", 99)), "stall"),
    ("evaluations", _edit_state(lambda d: _set(d, "ga.evaluations", -1)), "evaluations"),
    ("rng-name", _edit_state(lambda d: _set(d, "ga.rng.bit_generator", "seed")), "bit_generator"),
    ("rng-state", _edit_state(lambda d: _set(d, "ga.rng.state", "x")), "rng"),
    ("generation-text", _edit_state(lambda d: _set(d, "ga.generation", "4")), "generation"),
    ("npz-not-zip", lambda out: _put_npz_bytes(out, b"not a zip file"), "npz"),
    ("npz-short", lambda out: _put_npz_bytes(out, b"PK\x03\x04" + b"\0" * 20), "npz"),
    ("npz-objects", _object_array, "npz"),
    ("npz-extra", lambda out: _npz_member(out, "extra.npy", b"x"), "members"),
    ("npz-deflated", _deflated, "compressed"),
    ("population-float", _edit_array("population", lambda a: a.astype(float)), "population"),
    ("population-shape", _edit_array("population", lambda a: a[:5]), "population"),
]
STRUCTURE = [
    ("npz-dev-zero", _edit_state(lambda d: _set(d, "npz", "/dev/zero")), "npz"),
    ("npz-parent", _edit_state(lambda d: _set(d, "npz", "../config.json")), "npz"),
    ("npz-other-name", _edit_state(lambda d: _set(d, "npz", "state-000004.npz.bak")), "npz"),
    ("npz-symlink", _npz_link, "regular file"),
    ("state-dev-zero", _state_link("/dev/zero"), "regular file"),
    ("state-huge", _huge_state, "too large"),
    ("state-list", lambda out: _put_state(out, [1, 2]), "JSON object"),
    ("state-not-json", lambda out: (out / "checkpoint" / "state.json").write_text("{"), "JSON"),
    ("state-nan", lambda out: (out / "checkpoint" / "state.json").write_text('{"a": NaN}'), "NaN"),
    ("state-history-text", _edit_state(lambda d: _set(d, "history", "rows")), "history"),
    ("config-dev-zero", _config_link, "regular file"),
    ("config-list", lambda out: _put_config(out, [1]), "JSON object"),
] + [
    (f"state-without-{key}", _edit_state(_drop(key)), key)
    for key in ("npz", "npz_sha256", "ga", "history", "timings", "ga.rng", "ga.generation")
]


def _snapshot(out: Path) -> dict[str, bytes | str]:
    found: dict[str, bytes | str] = {}
    for path in sorted(out.rglob("*")):
        rel = str(path.relative_to(out))
        if path.name == LOCK_FILE:
            continue
        if path.is_symlink():
            found[rel] = f"-> {os.readlink(path)}"
        elif path.is_file() and path.stat().st_size < 10**7:
            found[rel] = path.read_bytes()
        else:
            found[rel] = f"{path.stat().st_size} bytes" if path.is_file() else "folder"
    return found


def _refused(base: Path, tmp_path: Path, capsys, edit, words: str, *flags: str) -> None:
    out = tmp_path / "run"
    shutil.copytree(base, out, symlinks=True)
    edit(out)
    before = _snapshot(out)
    code = main(["evolve", "--resume", str(out), "--no-progress", "--no-figures", *flags])
    err = capsys.readouterr().err
    assert code == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert words in lines[0], lines[0]
    assert _snapshot(out) == before


@pytest.mark.parametrize(("edit", "words"), [c[1:] for c in MODIFIED], ids=[c[0] for c in MODIFIED])
def test_any_edit_of_the_checkpoint_or_config_is_a_checkpoint_modified_error(
    base, tmp_path, capsys, edit, words
):
    _refused(base, tmp_path, capsys, edit, words)


@pytest.mark.parametrize(("edit", "words"), [c[1:] for c in FORGED], ids=[c[0] for c in FORGED])
def test_forged_edits_with_every_hash_recomputed_are_refused_by_validation(
    base, tmp_path, capsys, edit, words
):
    _refused(base, tmp_path, capsys, _sealed(edit), words)
    # --accept-modified accepts an edit, never content that is wrong
    _refused(base, tmp_path / "accepting", capsys, edit, words, "--accept-modified")


@pytest.mark.parametrize(
    ("edit", "words"), [c[1:] for c in STRUCTURE], ids=[c[0] for c in STRUCTURE]
)
def test_malformed_checkpoints_are_refused_before_anything_is_read_unbounded(
    base, tmp_path, capsys, edit, words
):
    _refused(base, tmp_path, capsys, edit, words, "--accept-modified")


def test_an_accepted_modification_is_recorded_and_the_run_continues_correctly(
    base, six, tmp_path, capsys
):
    out = tmp_path / "run"
    shutil.copytree(base, out)
    doc = _config(out)
    doc["settings"]["generations"] = 6  # run two generations longer
    _put_config(out, doc)
    assert main(["evolve", "--resume", str(out), "--no-progress", "--no-figures"]) == 1
    assert "--accept-modified" in capsys.readouterr().err
    argv = ["evolve", "--resume", str(out), "--no-progress", "--no-figures", "--accept-modified"]
    assert main(argv) == 0
    recorded = _config(out)["accepted_modifications"]
    assert len(recorded) == 1
    assert recorded[0]["files"] == ["config.json"] and recorded[0]["generation"] == 4
    for name in ("history.csv", "best_gait.json"):
        assert (out / name).read_bytes() == (six / name).read_bytes(), name
    # the run is sealed again: a plain resume now accepts it
    assert main(["evolve", "--resume", str(out), "--no-progress", "--no-figures"]) == 0


def test_a_run_killed_before_its_first_checkpoint_still_checks_its_config(base, tmp_path, capsys):
    out = tmp_path / "run"
    shutil.copytree(base, out)
    shutil.rmtree(out / "checkpoint")
    _edit_config(lambda d: _set(d, "settings.seed", 7))(out)
    before = _snapshot(out)
    assert main(["evolve", "--resume", str(out), "--no-progress", "--no-figures"]) == 1
    assert "checkpoint modified" in capsys.readouterr().err
    assert _snapshot(out) == before


def test_the_hashes_are_those_documented(base):
    config = _config(base)
    digest = config.pop("sha256")
    assert digest == _sha(_json(config).encode())
    state = _state(base)
    digest = state.pop("sha256")
    assert digest == _sha(_json(state).encode())
    assert state["config_sha256"] == _sha((base / "config.json").read_bytes())
    assert state["npz_sha256"] == _sha((base / "checkpoint" / state["npz"]).read_bytes())
