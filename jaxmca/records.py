"""Frozen dataclasses of numbers (and tuples of numbers) to and from JSON-ready dicts."""

from __future__ import annotations

import dataclasses

import numpy as np


def numbers_to_dict(record) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(record).items()}


def numbers_from_dict(cls, values: dict, what: str):
    """``cls(**values)`` with each value checked against its field's default (a finite number, an int
    for ``int`` fields, a tuple of that length, or a value of the same type for a ``str`` or ``bool``
    default); ``ValueError`` naming ``what`` and the field."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ValueError(f"{what}: unknown field(s) {', '.join(unknown)}; known: {', '.join(fields)}")
    out = {}
    for name, value in values.items():
        default = fields[name].default
        if isinstance(default, (str, bool)):
            if type(value) is not type(default):
                raise ValueError(f"{what} {name!r}: expected a {type(default).__name__}, got {value!r}")
            out[name] = value
            continue
        shape = np.shape(default)
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            array = np.full(shape, np.nan)
        if array.shape != shape or not np.all(np.isfinite(array)):
            raise ValueError(f"{what} {name!r}: expected {f'{shape[0]} finite numbers' if shape else 'a finite number'}, got {value!r}")
        if fields[name].type == "int":
            if array != np.round(array):
                raise ValueError(f"{what} {name!r}: expected a whole number, got {value!r}")
            out[name] = int(array)
        else:
            out[name] = tuple(array.tolist()) if shape else float(array)
    return cls(**out)


def load_params(path: str, cls, what: str):
    """``cls.from_dict`` of the ``params`` of a JSON file a tuning tool wrote; ``ValueError`` naming the
    file and saying it is not a ``what`` file if it cannot be read or its parameters are unusable."""
    import json

    try:
        with open(path) as f:
            return cls.from_dict(json.load(f)["params"])
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: not a {what} file ({type(e).__name__}: {e})") from None


class NumberRecord:
    """Mixin for frozen dataclasses of numbers: ``replace``, and ``to_dict`` / ``from_dict`` for JSON
    (checked field by field; errors name ``record_name`` and the field)."""

    record_name = "record"

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return numbers_to_dict(self)

    @classmethod
    def from_dict(cls, values: dict):
        return numbers_from_dict(cls, values, cls.record_name)
