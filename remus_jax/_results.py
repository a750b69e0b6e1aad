"""Results as equinox Modules with `to_dict()` written once, generically, from the fields.

`Record` is the base of every result: its `to_dict()` writes the fields as JSON-ready
Python. `Result` adds the batch: one item or a batch, an equinox Module whose fields are
arrays with the batch's leading axes (none for one item), indexed `result[i]` by a tree
map. The `to_dict` of a batch, of every kind of result, has one item's keys, each value
the items' values as lists nested by the batch: `d[key][i]` is `result[i].to_dict()[key]`
(the items' dicts stacked key by key, `stack_dicts`; what the metadata below says is
said of one item).

A field's metadata (`result_field`) says how `to_dict` writes it: under which keys
(default its name), each the value as it is, in degrees (`(key, "deg")`) or transformed
(`(key, fn)`: `fn` of the value, made JSON-ready); a key `"a/b"` writes under `b` of the
dict under `a` (a nested group). None (`result_field(None)`) leaves it out (the pieces of
a run, say); `status=True` a `remus_jax.Status` code (written as its name);
`optional=True` leaves it out where it is None (a field one kind of result has and
another not); `valid="name"` writes null where the status field `name` is not
`success` (a number that means nothing then). A complex number is written as its real
part where it is real, else as [real, imag] (`complex_pairs` always as pairs); a nested
`Record` (or a tuple or dict of them) by its own `to_dict`; a tuple as a list. A class
lists in `_DERIVED` what `to_dict` writes after the fields: a property's name, or
`derived(key, fn)` (`fn(result)`, optional: left out where None), and may give in
`_ORDER` the order of the top-level keys.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import ClassVar, NamedTuple

import equinox as eqx
import jax
import numpy as np

from ._errors import ParameterError
from ._misc import module_repr
from ._status import Status


def result_field(*keys, status=False, optional=False, valid=None, **kwargs):
    """A field of a `Record` that `to_dict` writes under `keys` (none given: its name),
    each a key (the value as it is; `"group/key"` inside a nested dict), `(key, "deg")`
    (the value, in rad or rad/s, in degrees) or `(key, fn)` (`fn(value)`);
    `result_field(None)` leaves it out. `status=True`: the value is a `remus_jax.Status`
    code (or an array of them), written as its name; `optional` leaves it out where it
    is None; `valid` the name of a status field: null where that is not success;
    `kwargs` go to `equinox.field`."""
    keys = () if keys == (None,) else (keys or None)
    return eqx.field(metadata=dict(keys=keys, status=status, optional=optional, valid=valid), **kwargs)


class derived(NamedTuple):
    """An entry of `Record._DERIVED`: `fn(result)` written under `key` (`"group/key"` in a
    nested dict); `optional` leaves it out where it is None."""

    key: str
    fn: Callable
    optional: bool = False


def _real_or_pair(z):
    """A complex number as JSON-ready Python: its real part where it is real, else [real, imag]."""
    return z.real if z.imag == 0 else [z.real, z.imag]


def complex_pairs(values) -> list:
    """Complex numbers (eigenvalues) as JSON-ready [real, imag] pairs, real ones too."""
    return [[float(np.real(e)), float(np.imag(e))] for e in values]


def finite_or_none(x):
    """A number as a float, None (JSON null) where it is not finite (an absent bound)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _plain(x):
    """A value as JSON-ready Python: numbers as float/int/bool (a complex one by
    `_real_or_pair`), arrays as (nested) lists, a `Record` by its `to_dict`, tuples as
    lists, dicts and lists item by item."""
    if isinstance(x, (np.ndarray, np.generic, jax.Array)):
        x = np.asarray(x)
        value = x.tolist()
        return _map(_real_or_pair, value) if np.iscomplexobj(x) else value
    if isinstance(x, Record):
        return x.to_dict()
    if isinstance(x, complex):
        return _real_or_pair(x)
    if isinstance(x, (tuple, list)):
        return [_plain(v) for v in x]
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return x


def _map(f, x):
    """`f` on every number of `x` (a number or a nested list)."""
    return [_map(f, v) for v in x] if isinstance(x, list) else f(x)


def _put(d: dict, key: str, value) -> None:
    """`d[key] = value`, a key "a/b" inside the dict `d["a"]` (made where absent)."""
    *groups, last = key.split("/")
    for g in groups:
        d = d.setdefault(g, {})
    d[last] = value


class Record(eqx.Module):
    """The base of every result: `to_dict()` the fields as JSON-ready Python (module
    docstring), a repr with 10 significant digits (`to_dict` keeps every digit)."""

    _DERIVED: ClassVar[tuple] = ()
    _ORDER: ClassVar[tuple] = ()

    def __repr__(self):
        return module_repr(self)

    def to_dict(self) -> dict:
        d: dict = {}
        for f in dataclasses.fields(self):
            keys = f.metadata.get("keys")
            raw = getattr(self, f.name)
            if keys == () or (raw is None and f.metadata.get("optional")):
                continue
            valid = f.metadata.get("valid")
            if valid is not None and int(getattr(self, valid)) != Status.success:
                for key in (f.name,) if keys is None else keys:
                    _put(d, key if isinstance(key, str) else key[0], None)
                continue
            value = _plain(raw)
            if f.metadata.get("status"):
                value = _map(lambda c: Status(c).name, value)
            for key in (f.name,) if keys is None else keys:
                if isinstance(key, str):
                    _put(d, key, value)
                elif key[1] == "deg":
                    _put(d, key[0], _map(math.degrees, value))
                else:  # (key, fn)
                    _put(d, key[0], _plain(key[1](raw)))
        for entry in self._DERIVED:
            entry = derived(entry, lambda r, name=entry: getattr(r, name)) if isinstance(entry, str) else entry
            value = entry.fn(self)
            if not (value is None and entry.optional):
                _put(d, entry.key, _plain(value))
        if self._ORDER:
            d = {k: d[k] for k in self._ORDER if k in d} | {k: v for k, v in d.items() if k not in self._ORDER}
        return d


class Result(Record):
    """The base of the batched results: `shape` the batch's shape (() for one item, the
    shape of the field named by `_SHAPE_FIELD`), `result[i]` item `i` (or a sub-batch) of
    every field by a tree map, `to_dict()` the fields as JSON-ready Python (module
    docstring)."""

    _SHAPE_FIELD: ClassVar[str] = "status"

    @property
    def shape(self) -> tuple:
        return np.shape(getattr(self, self._SHAPE_FIELD))

    def check_single(self):
        """Refuse a batch where one item is needed (`to_dict` of a result that writes its
        own keys): a ParameterError that says to index it first."""
        if self.shape != ():
            raise ParameterError("result", f"is a batch of shape {self.shape}: take one item first (result[i])")

    def __len__(self) -> int:
        """The length of the batch's first axis (a TypeError for one item, as numpy's)."""
        if self.shape == ():
            raise TypeError(f"len() of one {type(self).__name__}: it is not a batch")
        return self.shape[0]

    def __iter__(self):
        """The items along the batch's first axis, `result[0]`, `result[1]`, ..."""
        return (self[i] for i in range(len(self)))

    def __getitem__(self, index):
        shape = self.shape
        try:
            np.empty(shape)[index]
        except (IndexError, TypeError, ValueError):
            raise ParameterError("index", f"must index the batch's shape {shape}", index) from None
        return jax.tree.map(lambda a: a[index], self)

    def to_dict(self) -> dict:
        """JSON-ready Python: one item's keys; for a batch each value the items' values
        as lists nested by the batch (`d[key][i]` is `result[i].to_dict()[key]`)."""
        if self.shape != ():
            return stack_dicts([item.to_dict() for item in jax.device_get(self)])
        return self._item_dict()

    def _item_dict(self) -> dict:
        """`to_dict` of one item: the generic writer (`Record.to_dict`); a result whose
        keys do not follow its fields one for one overrides this."""
        return Record.to_dict(self)


def stack_dicts(items: list) -> dict:
    """The JSON-ready dicts of a batch's items stacked: the keys of the items (in order),
    each value the list of the items' values, dicts stacked key by key in turn (a key an
    item lacks, an optional one, is null there). An empty batch is `{}`."""
    def stack(values):
        if values and all(isinstance(v, dict) for v in values):
            keys = dict.fromkeys(k for v in values for k in v)
            return {k: stack([v.get(k) for v in values]) for k in keys}
        return list(values)

    return stack(items) if items else {}


def fields_dict(result, convert: Mapping[str, Callable] | None = None, extra: Mapping | None = None) -> dict:
    """The JSON-ready dict of one (unbatched) result whose keys do not follow its fields one
    for one (`DesignResult`): each field, in order, becomes `name: value` (JSON-ready, as
    `Result.to_dict` writes it) unless `convert[name]` is given, which returns the
    `(key, value)` pairs that stand for it (none: left out); `extra` entries (derived
    values) follow. For one item (`Result.to_dict` stacks a batch's items); a batch is a
    ParameterError: index it first (`result[i]`)."""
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
