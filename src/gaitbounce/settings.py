"""Settings tables: build a frozen settings dataclass from a mapping such as a TOML table."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any, TypeVar

from gaitbounce.errors import ConfigError, unknown_text

__all__ = ["from_mapping"]

T = TypeVar("T")


def from_mapping(cls: type[T], values: object, what: str) -> T:
    """`cls(**values)`, rejecting a non-mapping and unknown keys.

    An unknown key is reported with the closest valid one and the valid ones listed
    (`errors.unknown_text`).

    Args:
        cls: a dataclass whose `__post_init__` validates the values.
        values: the table, e.g. `tomllib.loads(...)["ga"]`.
        what: the table's name in messages, e.g. "ga" or "evaluator".

    Raises:
        ConfigError: not a mapping, an unknown key, or whatever `cls` rejects.

    """
    if not isinstance(values, Mapping):
        raise ConfigError(f"{what} settings must be a table, got {type(values).__name__}")
    known = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    unknown = [key for key in values if key not in known]
    if unknown:
        raise ConfigError(unknown_text(f"{what} setting", unknown, known))
    kwargs: dict[str, Any] = dict(values)
    return cls(**kwargs)
