"""Small helpers shared by the modules: validation at the edge, padding of batches, float64.

Every check here runs on concrete values before any tracing; inside a traced function
(where a value is a `jax.core.Tracer`) the checks are skipped, since the caller already
validated at the edge.
"""

from __future__ import annotations

import dataclasses
import functools
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._errors import ParameterError


def float_array(x, field: str | None = None):
    """`x` as an array of the default float dtype (float64 once `jax_enable_x64` is on).

    Refused with a ParameterError naming `field`: text and bools (a number was meant, and
    `True` would silently be 1.0), and floats of less than double precision (a float32
    value has lost its digits already: `np.float32(3.12)` is 3.119999886)."""
    name = field or "value"
    if isinstance(x, (str, bytes, bool, np.bool_)):
        raise ParameterError(name, "must be a number", x)
    dt = getattr(x, "dtype", None)
    if dt is not None:
        dt = np.dtype(dt)
        if dt.kind == "b":
            raise ParameterError(name, "must be a number, not a bool", show(x) if concrete(x) is not None else None)
        if dt.kind == "f" and dt.itemsize < 8:
            raise ParameterError(name, f"holds {dt.name} values, which have lost digits already: give Python floats "
                                 "or float64 arrays (and enable float64 before building any array)")
        if dt.kind not in "fiuc":
            raise ParameterError(name, "must be a number", type(x).__name__)
    try:
        if not isinstance(x, jax.Array):  # numbers through numpy: no XLA program for the conversion
            x = np.asarray(x, dtype=jnp.result_type(float))
        return jnp.asarray(x, dtype=jnp.result_type(float))
    except (TypeError, ValueError):
        raise ParameterError(name, "must be a number or an array of numbers", type(x).__name__) from None


def float_field(name: str, **kwargs):
    """An equinox field of floats converted by `float_array` (refusing text, bools and
    float32 with a ParameterError naming `name`)."""
    return eqx.field(converter=functools.partial(float_array, field=name), **kwargs)


def concrete(x) -> np.ndarray | None:
    """The value of `x` as a numpy array, or None while it is being traced."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def number_array(field: str, value) -> np.ndarray | None:
    """The concrete value of `value` as a float numpy array (None while traced); text, a
    bool, None or anything else that is not a number is a ParameterError naming `field`."""
    if isinstance(value, jax.core.Tracer):
        return None
    if isinstance(value, (str, bytes, bool, np.bool_)) or value is None:
        raise ParameterError(field, "must be a number", value)
    a = np.asarray(value)
    if a.dtype.kind == "b":
        raise ParameterError(field, "must be a number, not a bool", show(a))
    if a.dtype.kind not in "fiuc":
        raise ParameterError(field, "must be a number", value if a.ndim == 0 else type(value).__name__)
    if a.dtype.kind in "fc" and a.dtype.itemsize < (8 if a.dtype.kind == "f" else 16):
        raise ParameterError(field, f"holds {a.dtype.name} values, which have lost digits already: give Python "
                             "floats or float64 arrays")
    return a.astype(float) if a.dtype.kind != "c" else a


def show(v: np.ndarray):
    """A value for an error message: a float, or a list for an array."""
    v = np.asarray(v)
    return float(v) if v.ndim == 0 else v.tolist()


def check(field: str, value, rule: str, ok) -> None:
    """Raise a ParameterError for `field` unless every element of `value` is finite and
    `ok(value)` holds (`ok=None`: finiteness alone). Skipped for traced values."""
    v = number_array(field, value)
    if v is None:
        return
    if not np.all(np.isfinite(v)):
        raise ParameterError(field, "must be finite", show(v))
    if ok is not None and not np.all(ok(v)):
        raise ParameterError(field, rule, show(v))


def check_scalar(field: str, value, rule: str = "must be a finite number", ok=None) -> float:
    """One concrete, finite real number (not an array, text, a bool or a traced value) for
    which `ok` (if given) holds, as a float; otherwise a ParameterError naming `field` with
    `rule`."""
    v = number_array(field, value)
    if v is None:
        raise ParameterError(field, rule + " (a concrete number, not a traced value)", type(value).__name__)
    if v.ndim != 0 or v.dtype.kind == "c" or not np.isfinite(v) or (ok is not None and not ok(v)):
        raise ParameterError(field, rule, show(v))
    return float(v)


def check_positive(field: str, value) -> None:
    check(field, value, "must be > 0", lambda v: v > 0)


def check_count(field: str, value, minimum: int | None = 1, rule: str | None = None) -> int:
    """`value` as an int, checked: a whole number (an int, a numpy integer, or a float
    with no fraction such as `1e5`), >= `minimum` (None: any). A fraction (`1.5`), a
    bool, text or NaN raise a ParameterError naming `field`: a count is never rounded
    silently. `rule` replaces the default rule for a value below `minimum`."""
    x = value.item() if isinstance(value, (np.ndarray, np.generic, jax.Array)) and np.ndim(value) == 0 else value
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ParameterError(field, "must be a whole number", value)
    if isinstance(x, (float, np.floating)) and not (np.isfinite(x) and float(x).is_integer()):
        raise ParameterError(field, "must be a whole number (a count is not rounded)", value)
    n = int(x)
    if minimum is not None and n < minimum:
        raise ParameterError(field, rule or f"must be >= {minimum}", value)
    return n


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


def check_memory(field: str, n: int, bytes_per_item: float, what: str) -> None:
    """Refuse, before allocating, a request of `n` items of about `bytes_per_item` bytes
    each (the peak, copies included) that would not fit in the memory available now: a
    ParameterError naming `field`, the estimate and the largest `n` that fits."""
    need = float(n) * float(bytes_per_item)
    have = available_memory()
    if have is None or need <= have:
        return
    fits = max(1, int(have // bytes_per_item))
    raise ParameterError(field, f"{n:,} {what} need about {need / 2**30:,.1f} GiB of memory, and "
                         f"{have / 2**30:,.1f} GiB is available: ask for at most about {fits:,} at once", n)


def check_tolerances(rtol, atol, prefix: str = "") -> None:
    """rtol and atol: numbers, finite and > 0 (the fields named `prefix + "rtol"`, ...)."""
    for name, value in ((prefix + "rtol", rtol), (prefix + "atol", atol)):
        a = number_array(name, value)
        if a is None:
            continue
        if a.ndim != 0:
            raise ParameterError(name, "must be a number > 0, not an array", show(a))
        x = float(a)
        if not (np.isfinite(x) and x > 0):
            raise ParameterError(name, "must be > 0", value)


def require_float64(where: str) -> None:
    """Refuse to compute in float32: the tolerances and verdicts of this package need
    float64, and float32 would silently return wrong answers (None, [] or an unconverged
    design)."""
    if not jax.config.jax_enable_x64:
        raise ParameterError(
            "jax_enable_x64",
            f"{where} needs float64: call jax.config.update(\"jax_enable_x64\", True) at the start of "
            "your program, before creating any vehicle or array (or set JAX_ENABLE_X64=1)",
        )


def check_float64_leaves(tree, field: str) -> None:
    """Refuse a pytree holding float32 leaves (built before float64 was switched on)."""
    for leaf in jax.tree.leaves(tree):
        dt = getattr(leaf, "dtype", None)
        if dt is not None and jnp.issubdtype(dt, jnp.floating) and jnp.dtype(dt) != jnp.float64:
            raise ParameterError(
                field,
                f"holds {jnp.dtype(dt).name} values: it was built before jax_enable_x64 was switched on; "
                "build it again after jax.config.update(\"jax_enable_x64\", True)",
            )


def batch_shape(tree) -> tuple:
    """The common shape of the leaves of a pytree of scalars-or-batches ((): one item)."""
    shapes = {np.shape(x) for x in jax.tree.leaves(tree)}
    if len(shapes) != 1:
        raise ParameterError("vehicle", "leaves disagree on the batch shape", sorted(shapes))
    return shapes.pop()


def batch_length(tree, field: str, *, single: bool = False) -> int | None:
    """The length n of a batch: every leaf of `tree` with the same single leading axis n.
    With `single=True` one item (every leaf a scalar) is allowed too and gives None.
    Anything else raises a ParameterError naming `field`. The one test of "is a batch"."""
    shapes = {np.shape(x) for x in jax.tree.leaves(tree)}
    if single and shapes <= {()}:
        return None
    if len(shapes) == 1 and len(shape := next(iter(shapes))) == 1:
        return shape[0]
    rule = f"must be one {field} or a batch" if single else "must be a batch"
    raise ParameterError(field, f"{rule}: every leaf with the same single leading axis", sorted(shapes))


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


def as_states(y, field: str, n_components=(3, 6), *, batch: bool | None = None) -> np.ndarray:
    """A state or a batch of states as a float numpy array, checked: finite, last axis of
    one of `n_components` lengths; `batch=True` requires shape (n, k) with n >= 1,
    `batch=False` shape (k,)."""
    raw = np.asarray(y) if not isinstance(y, jax.core.Tracer) else y
    if getattr(raw, "dtype", None) is not None and raw.dtype.kind in "bUSO" and raw.dtype.kind != "O":
        raise ParameterError(field, "must be an array of numbers", raw.dtype.name)
    if getattr(raw, "dtype", None) is not None and raw.dtype.kind == "f" and raw.dtype.itemsize < 8:
        raise ParameterError(field, f"holds {raw.dtype.name} values, which have lost digits already: give float64")
    try:
        a = np.asarray(y, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(field, "must be an array of numbers") from None
    want = " or ".join(str(k) for k in n_components)
    if a.ndim < 1 or a.shape[-1] not in n_components:
        raise ParameterError(field, f"last axis must have {want} components", a.shape)
    if batch is True and (a.ndim != 2 or a.shape[0] < 1):
        raise ParameterError(field, f"must have shape (n, {want}) with n >= 1", a.shape)
    if batch is False and a.ndim != 1:
        raise ParameterError(field, f"must have shape ({want},)", a.shape)
    if not np.all(np.isfinite(a)):
        raise ParameterError(field, "must be finite")
    return a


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
