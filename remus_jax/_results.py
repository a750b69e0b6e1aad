"""Results that hold one item or a batch: an equinox Module whose fields are arrays with
the batch's leading axes (none for one item), indexed `result[i]` by a tree map, with
`to_dict()` written once, generically, from the fields.

A field's metadata (`result_field`) says how `to_dict` writes it: under which keys
(default its name), each the value as it is or in degrees; none (`result_field(None)`)
leaves it out (the pieces of a run, say); `status=True` a `remus_jax.Status` code
(written as its name); `optional=True` leaves it out where it is None (a field one kind
of result has and another not). A complex number is written as its real part where it
is real, else as [real, imag]. A class lists in `_DERIVED` the properties `to_dict`
writes after the fields.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import ClassVar

import equinox as eqx
import jax
import numpy as np

from ._errors import ParameterError
from ._misc import module_repr
from ._status import Status


def result_field(*keys, status=False, optional=False, **kwargs):
    """A field of a `Result` that `to_dict` writes under `keys` (none given: its name),
    each a key (the value as it is) or `(key, "deg")` (the value, in rad or rad/s, in
    degrees); `result_field(None)` leaves it out. `status=True`: the value is a
    `remus_jax.Status` code (or an array of them), written as its name; `optional` leaves
    it out where it is None; `kwargs` go to `equinox.field`."""
    keys = () if keys == (None,) else (keys or None)
    return eqx.field(metadata=dict(keys=keys, status=status, optional=optional), **kwargs)


def _real_or_pair(z):
    """A complex number as JSON-ready Python: its real part where it is real, else [real, imag]."""
    return z.real if z.imag == 0 else [z.real, z.imag]


def _plain(x):
    """A value as JSON-ready Python: numbers as float/int/bool (a complex one by
    `_real_or_pair`), arrays as (nested) lists."""
    if isinstance(x, (np.ndarray, np.generic, jax.Array)):
        x = np.asarray(x)
        value = x.tolist()
        return _map(_real_or_pair, value) if np.iscomplexobj(x) else value
    if isinstance(x, complex):
        return _real_or_pair(x)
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

    def check_single(self):
        """Refuse a batch where one item is needed (`to_dict` of a result that writes its
        own keys): a ParameterError that says to index it first."""
        if self.shape != ():
            raise ParameterError("result", f"is a batch of shape {self.shape}: take one item first (result[i])")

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
            keys = f.metadata.get("keys")
            raw = getattr(self, f.name)
            if keys == () or (raw is None and f.metadata.get("optional")):
                continue
            value = _plain(raw)
            if f.metadata.get("status"):
                value = _map(lambda c: Status(c).name, value)
            for key in (f.name,) if keys is None else keys:
                if isinstance(key, str):
                    d[key] = value
                else:  # (key, "deg")
                    d[key[0]] = _map(math.degrees, value)
        for name in self._DERIVED:
            d[name] = _plain(getattr(self, name))
        return d


def fields_dict(result, convert: Mapping[str, Callable] | None = None, extra: Mapping | None = None) -> dict:
    """The JSON-ready dict of one (unbatched) result whose keys do not follow its fields one
    for one (`DesignResult`): each field, in order, becomes `name: value` (JSON-ready, as
    `Result.to_dict` writes it) unless `convert[name]` is given, which returns the
    `(key, value)` pairs that stand for it (none: left out); `extra` entries (derived
    values) follow. A batch is a ParameterError: index it first (`result[i]`)."""
    convert = convert or {}
    result.check_single()
    out: dict = {}
    for f in dataclasses.fields(result):
        value = getattr(result, f.name)
        if f.name in convert:
            out.update(convert[f.name](value))
        else:
            out[f.name] = _plain(value)
    out.update(extra or {})
    return out
