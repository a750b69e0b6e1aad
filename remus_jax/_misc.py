"""Small helpers shared by the modules: padding of batches, the memory available, and the
representations that show the numbers. (The edge checks live in `remus_jax._validate`.)"""

from __future__ import annotations

import dataclasses
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


def available_memory() -> int | None:
    """The bytes of memory available to a new allocation (Linux's MemAvailable; else the
    free physical pages), or None where neither can be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def pad_to_multiple(x, k: int, axis: int = 0):
    """`x` (numpy or jax) padded along `axis` to a multiple of `k` by repeating its last
    item; the one padding helper of the package (a repeated item changes no shared step
    size or statistic, and is dropped afterwards)."""
    n = x.shape[axis]
    pad = (-n) % int(k)
    if pad == 0:
        return x
    xp = jnp if isinstance(x, jax.Array) else np
    last = xp.take(x, xp.asarray([n - 1]), axis=axis)
    return xp.concatenate([x, xp.repeat(last, pad, axis=axis)], axis=axis)


def pad_tree_to_multiple(tree, k: int):
    """Every leaf of `tree` padded along its leading axis to a multiple of `k`."""
    return jax.tree.map(lambda x: pad_to_multiple(x, k), tree)


# --------------------------------------------------------------------------------------
# Representations that show the numbers (equinox's default shows only dtypes and shapes)

_REPR_WIDTH = 88


def _number(x) -> str:
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (complex, np.complexfloating)):
        return f"{complex(x):.10g}"
    return f"{float(x):.10g}"


def value_repr(x) -> str:
    """A value for a `__repr__`: a number as a number with 10 significant digits (U0 shows
    as 1.5, not 1.4999999999999998; `to_dict` and the JSON keep every digit), a batch as
    its dtype, shape and first values (`f64[1000](30.5, 30.6, 30.4, ...)`), a traced value
    as its dtype and shape, a tuple item by item, a module by its own repr."""
    if isinstance(x, eqx.Module):
        return repr(x)
    if isinstance(x, jax.core.Tracer):
        return f"{_dtype_tag(x.dtype)}[{','.join(map(str, x.shape))}](traced)"
    if isinstance(x, (jax.Array, np.ndarray, np.generic)):
        a = np.asarray(x)
        if a.ndim == 0:
            return _number(a[()])
        flat = a.reshape(-1)
        shown = ", ".join(_number(e) for e in flat[:3]) + (", ..." if flat.size > 3 else "")
        return f"{_dtype_tag(a.dtype)}[{','.join(map(str, a.shape))}]({shown})"
    if isinstance(x, (bool, int, float, complex)):
        return _number(x)
    if isinstance(x, tuple):  # eigenvalues, equilibria: each item shown the same way
        parts = [value_repr(e) for e in x]
        if any("\n" in p for p in parts):
            return "(\n" + ",\n".join("  " + p.replace("\n", "\n  ") for p in parts) + "\n)"
        return "(" + ", ".join(parts) + ("," if len(x) == 1 else "") + ")"
    return repr(x)


def _dtype_tag(dt) -> str:
    dt = np.dtype(dt)
    kind = {"f": "f", "i": "i", "u": "u", "b": "bool", "c": "c"}.get(dt.kind, dt.name)
    return kind if kind == "bool" else f"{kind}{dt.itemsize * 8}"


def module_repr(obj, extra: dict | None = None) -> str:
    """`Name(field=value, ...)` of a module or dataclass, with the values shown (`value_repr`): on one line when it
    fits, else wrapped, a nested module on lines of its own; `extra` adds derived values
    (a verdict)."""
    items = [(f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.repr]
    items += list((extra or {}).items())
    parts = [f"{name}={value_repr(value)}" for name, value in items]
    name = type(obj).__name__
    line = f"{name}({', '.join(parts)})"
    if len(line) <= _REPR_WIDTH and "\n" not in line:
        return line
    rows: list[str] = []
    for p in parts:
        if "\n" in p or len(p) > _REPR_WIDTH - 4:
            rows.append(p.replace("\n", "\n  "))
        elif rows and "\n" not in rows[-1] and len(rows[-1]) + len(p) + 2 <= _REPR_WIDTH - 4:
            rows[-1] += ", " + p
        else:
            rows.append(p)
    return f"{name}(\n" + ",\n".join("  " + r for r in rows) + "\n)"
