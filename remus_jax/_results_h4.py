"""Results as equinox Modules, written once: a batch indexed by a tree map (`result[i]`)
and a JSON-ready `to_dict` built from the fields, in their order.

(h4's part of issue 21; to be unified with the other results' helpers.)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import equinox as eqx
import jax
import numpy as np

from ._errors import ParameterError

__all__ = ["BatchedResult", "plain", "fields_dict"]


def plain(value):
    """A field's value in JSON terms: a 0-d array as a Python bool, int or float (by its
    dtype), an array as nested lists, anything else as it is."""
    if isinstance(value, (jax.Array, np.ndarray, np.generic)):
        a = np.asarray(value)
        return a.item() if a.ndim == 0 else a.tolist()
    return value


def fields_dict(result, convert: Mapping[str, Callable] | None = None, extra: Mapping | None = None) -> dict:
    """The JSON-ready dict of one (unbatched) result, from its fields in their order.

    Each field becomes `name: plain(value)`, unless `convert[name]` is given: then
    `convert[name](value)` returns the `(key, value)` pairs that stand for it (none: the
    field is left out). `extra` entries (derived values) follow the fields. A batch is a
    ParameterError: `to_dict` takes one result (`result[i]` is item i of a batch)."""
    convert = convert or {}
    fields = [f.name for f in dataclasses.fields(result)]
    if fields and np.ndim(getattr(result, fields[0])) != 0:
        raise ParameterError("result", "to_dict takes a single result, not a batch (index it: result[i])")
    out: dict = {}
    for name in fields:
        value = getattr(result, name)
        if name in convert:
            out.update(convert[name](value))
        else:
            out[name] = plain(value)
    out.update(extra or {})
    return out


class BatchedResult(eqx.Module):
    """A result whose array fields share a leading batch axis: `result[i]` (an int, a
    slice or an index array) is a tree map over the arrays."""

    def __getitem__(self, index):
        if np.ndim(getattr(self, dataclasses.fields(self)[0].name)) == 0:
            raise ParameterError("result", "is a single result, not a batch: there is nothing to index")
        return jax.tree.map(lambda a: a[index], self)
