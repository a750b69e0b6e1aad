"""Results that hold one item or a batch: an equinox Module whose fields are arrays with
the batch's leading axes (none for one item), indexed `result[i]` by a tree map, with
`to_dict()` written once, generically, from the fields.

A field's metadata says how `to_dict` writes it: `dict=False` leaves it out (the pieces
of a run, say); `names=` a code-to-name table (a status code becomes its name);
`unit="rad"` (`"rad/s"`) adds the value in degrees as `<name>_deg` (`<name>_deg_per_s`)
after it. A class lists in
`_DERIVED` the properties `to_dict` writes after the fields.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import equinox as eqx
import jax
import numpy as np

from ._errors import ParameterError
from ._misc import module_repr


_DEGREES = {"rad": "deg", "rad/s": "deg_per_s"}  # a unit's value in degrees: the key's suffix


def _plain(x):
    """A value as JSON-ready Python: numbers as float/int/bool, arrays as (nested) lists."""
    if isinstance(x, (np.ndarray, np.generic, jax.Array)):
        return np.asarray(x).tolist()
    if isinstance(x, tuple):
        return [_plain(v) for v in x]
    return x


def _map(f, x):
    """`f` on every number of `x` (a number or a nested list)."""
    return [_map(f, v) for v in x] if isinstance(x, list) else f(x)


class Result(eqx.Module):
    """The base of the batched results: `shape` the batch's shape (() for one item, the
    shape of the field named by `_SHAPE_FIELD`), `result[i]` item `i` (or a sub-batch) of
    every field by a tree map, `to_dict()` the fields as JSON-ready Python (module
    docstring)."""

    _SHAPE_FIELD: ClassVar[str] = "status"
    _DERIVED: ClassVar[tuple] = ()

    def __repr__(self):
        return module_repr(self)

    @property
    def shape(self) -> tuple:
        return np.shape(getattr(self, self._SHAPE_FIELD))

    def __getitem__(self, index):
        shape = self.shape
        try:
            np.empty(shape)[index]
        except (IndexError, TypeError, ValueError):
            raise ParameterError("index", f"must index the batch's shape {shape}", index) from None
        return jax.tree.map(lambda a: a[index], self)

    def to_dict(self) -> dict:
        d = {}
        for f in dataclasses.fields(self):
            if not f.metadata.get("dict", True):
                continue
            value = _plain(getattr(self, f.name))
            names = f.metadata.get("names")
            d[f.name] = value if names is None else _map(lambda c: names[int(c)], value)
            suffix = _DEGREES.get(f.metadata.get("unit"))
            if suffix is not None:
                d[f"{f.name}_{suffix}"] = _map(math.degrees, value)
        for name in self._DERIVED:
            d[name] = _plain(getattr(self, name))
        return d
