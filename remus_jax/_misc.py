"""Small helpers shared by the modules: validation at the edge, padding of batches, float64.

Every check here runs on concrete values before any tracing; inside a traced function
(where a value is a `jax.core.Tracer`) the checks are skipped, since the caller already
validated at the edge.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ._errors import ParameterError


def float_array(x):
    """`x` as an array of the default float dtype (float64 once `jax_enable_x64` is on)."""
    return jnp.asarray(x, dtype=jnp.result_type(float))


def concrete(x) -> np.ndarray | None:
    """The value of `x` as a numpy array, or None while it is being traced."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def show(v: np.ndarray):
    """A value for an error message: a float, or a list for an array."""
    v = np.asarray(v)
    return float(v) if v.ndim == 0 else v.tolist()


def check(field: str, value, rule: str, ok) -> None:
    """Raise a ParameterError for `field` unless every element of `value` is finite and
    `ok(value)` holds (`ok=None`: finiteness alone). Skipped for traced values."""
    v = concrete(value)
    if v is None:
        return
    if not np.all(np.isfinite(v)):
        raise ParameterError(field, "must be finite", show(v))
    if ok is not None and not np.all(ok(v)):
        raise ParameterError(field, rule, show(v))


def check_positive(field: str, value) -> None:
    check(field, value, "must be > 0", lambda v: v > 0)


def check_tolerances(rtol, atol) -> None:
    """rtol and atol: finite and > 0."""
    for name, value in (("rtol", rtol), ("atol", atol)):
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ParameterError(name, "must be a number > 0", value) from None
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


def is_float64() -> bool:
    """Whether JAX computes in float64 (`jax.config.update("jax_enable_x64", True)`)."""
    return bool(jax.config.jax_enable_x64)


def batch_shape(tree) -> tuple:
    """The common shape of the leaves of a pytree of scalars-or-batches ((): one item)."""
    shapes = {np.shape(x) for x in jax.tree.leaves(tree)}
    if len(shapes) != 1:
        raise ParameterError("vehicle", "leaves disagree on the batch shape", sorted(shapes))
    return shapes.pop()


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
