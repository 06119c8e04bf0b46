"""Checkpoints of an evolution run: the GA's full state, written so a kill never mixes two.

`checkpoint/state-GGGGGG.npz` holds the GA's arrays (population, fitness, per-individual
objective values) and `checkpoint/state.json` its JSON state (generation, the generator's
`bit_generator.state`, settings) with the run's history so far. `state.json` is written last
and names the npz (and its SHA-256) it belongs to, so a kill at any instant leaves either the
previous or the new checkpoint, never a mix. No pickle: `np.load(..., allow_pickle=False)`.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from gaitbounce import files
from gaitbounce.errors import GaitbounceError
from gaitbounce.evolution.ga import GeneticAlgorithm
from gaitbounce.files import json_text

__all__ = [
    "CHECKPOINT_DIR",
    "NPZ_PATTERN",
    "STATE_FILE",
    "read_checkpoint",
    "write_checkpoint",
]

CHECKPOINT_DIR = "checkpoint"
STATE_FILE = "state.json"
NPZ_PATTERN = re.compile(r"state-\d{6}\.npz")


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
        "ga": meta,
        "history": history,
        "timings": timings,
    }
    files.write_text(ck / STATE_FILE, json_text(doc))
    for old in ck.glob("state-*.npz"):
        if old.name != name:
            old.unlink(missing_ok=True)


def read_checkpoint(out: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]] | None:
    """(arrays, state document) of the checkpoint in out/checkpoint, or None when there is none.

    Raises:
        GaitbounceError: the checkpoint is unreadable or its npz does not match its SHA-256.

    """
    state = out / CHECKPOINT_DIR / STATE_FILE
    if not state.is_file():
        return None
    try:
        doc = json.loads(state.read_text(encoding="utf-8"))
        payload = (out / CHECKPOINT_DIR / doc["npz"]).read_bytes()
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as err:
        raise GaitbounceError(
            f"cannot read the checkpoint in {out / CHECKPOINT_DIR}: {err}"
        ) from err
    if hashlib.sha256(payload).hexdigest() != doc.get("npz_sha256"):
        raise GaitbounceError(f"checkpoint {doc['npz']} does not match its SHA-256 in {state}")
    with np.load(io.BytesIO(payload), allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    return arrays, doc
