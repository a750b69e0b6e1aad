"""Batches of currents, one per trajectory, for the batched analyses: the closed loop,
Monte Carlo and the co-design (docs/currents.md, "Monte Carlo and the closed loop in a
current").

A batch of n currents is given one of two ways:

- `stack([c_1, ..., c_n])`: currents of one kind and one structure, every array leaf
  stacked along a new leading axis (a `CurrentBatch`);
- a current whose `batch_axes()` mark leaves that hold one value per trajectory (a
  leading axis n): a `Current` of arrays, a `CurrentPath` of (n, n_nodes) nodes, or a
  `PerturbedCurrent` whose `time_offset`, `shift` or `scale` hold one value per
  trajectory over a shared field (the cheap batch of a gridded field: the grid is held
  once).

`PerturbedCurrent` moves a current in time and space, scales it and adds a steady
uniform current, c'(t, p) = scale c(t + time_offset, p - shift) + mean: the one way a
Monte Carlo run varies a field (docs/currents.md, "Monte Carlo and the closed loop in a current").
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._current import AbstractCurrent, Current, as_position
from ._errors import ParameterError
from ._validate import check_fields, float_field, require_float64

__all__ = ["CurrentBatch", "PerturbedCurrent", "stack", "batch_of", "LaneCurrent"]


class PerturbedCurrent(AbstractCurrent):
    """A current moved in time and space, scaled, and a steady uniform current added:
    c'(t, p) = scale c(t + time_offset, p - shift) + mean (docs/currents.md, "Monte Carlo
    and the closed loop in a current").

    A time offset is a tide's phase (a constituent of period T lags by 2 pi time_offset / T
    less), a shift moves a vortex's centre or a whole gridded field, and a scale
    strengthens or weakens any field (a tide's amplitudes, a vortex's circulation).

    **Arguments:** `base` any current; `time_offset` (s); `shift` (north, east) (m);
    `scale` (dimensionless); `mean` a steady uniform `Current` (default none). Each may
    hold one value per trajectory (a leading axis n: `time_offset`, `scale` and the
    mean's leaves (n,), `shift` (n, 2)); `batch_axes` marks those.
    """

    base: AbstractCurrent
    time_offset: Any = float_field("perturbed.time_offset", "must be finite (s)", default=0.0)
    shift: Any = float_field("perturbed.shift", "must be finite (m)", default=(0.0, 0.0))
    scale: Any = float_field("perturbed.scale", "must be finite", default=1.0)
    mean: Current = eqx.field(default_factory=lambda: Current(speed=0.0, direction=0.0))

    def __check_init__(self):
        require_float64("a PerturbedCurrent")
        if not isinstance(self.base, AbstractCurrent) or isinstance(self.base, LaneCurrent):
            raise ParameterError("perturbed.base", "must be a current", type(self.base).__name__)
        if not isinstance(self.mean, Current):
            raise ParameterError("perturbed.mean", "must be a steady uniform remus_jax.Current",
                                 type(self.mean).__name__)
        check_fields(self)
        if jnp.shape(self.shift)[-1:] != (2,):
            raise ParameterError("perturbed.shift", "must be (north, east) (m), shape (2,) or (n, 2)",
                                 tuple(jnp.shape(self.shift)))

    @property
    def uniform(self):
        return self.base.uniform

    @property
    def steady(self):
        return self.base.steady

    @property
    def eq2_terms(self):
        return self.base.eq2_terms

    def _where(self, t, position):
        position = as_position(position)
        s = self.shift
        if position.shape[-1] == 3:
            s = jnp.concatenate([s, jnp.zeros(s.shape[:-1] + (1,), s.dtype)], axis=-1)
        return jnp.asarray(t) + self.time_offset, position - s

    def _scaled(self, c, extra: int):
        return jnp.reshape(self.scale, jnp.shape(self.scale) + (1,) * extra) * c

    def earth_velocity(self, t, position):
        c = self._scaled(self.base.earth_velocity(*self._where(t, position)), 1)
        return c + self.mean.earth_velocity(t, position)

    def velocity_at(self, t):
        cx, cy = self.base.velocity_at(jnp.asarray(t) + self.time_offset)
        mx, my = self.mean.velocity_at(t)
        return self.scale * cx + mx, self.scale * cy + my

    def gradient(self, t, position):
        return self._scaled(self.base.gradient(*self._where(t, position)), 2)

    def time_derivative(self, t, position):
        return self._scaled(self.base.time_derivative(*self._where(t, position)), 1)

    def velocity_and_derivatives(self, t, position):
        """`earth_velocity`, `time_derivative` and `gradient` from one call of the base's."""
        c, dt, g = self.base.velocity_and_derivatives(*self._where(t, position))
        return (self._scaled(c, 1) + self.mean.earth_velocity(t, position),
                None if dt is None else self._scaled(dt, 1), self._scaled(g, 2))

    def displacement(self, t_a, t_b):
        dx, dy = self.base.displacement(jnp.asarray(t_a) + self.time_offset, jnp.asarray(t_b) + self.time_offset)
        mx, my = self.mean.displacement(t_a, t_b)
        return self.scale * dx + mx, self.scale * dy + my

    def step_ts(self):
        nodes = self.base.step_ts()
        return None if nodes is None else nodes - jnp.asarray(self.time_offset)[..., None]

    def batch_axes(self):
        axes = eqx.tree_at(lambda p: p.base, jax.tree.map(lambda _: None, self), self.base.batch_axes(),
                           is_leaf=lambda x: x is None)
        axes = eqx.tree_at(lambda p: p.mean, axes, self.mean.batch_axes(), is_leaf=lambda x: x is None)
        return eqx.tree_at(lambda p: (p.time_offset, p.shift, p.scale), axes,
                           (0 if jnp.ndim(self.time_offset) >= 1 else None, 0 if jnp.ndim(self.shift) >= 2 else None,
                            0 if jnp.ndim(self.scale) >= 1 else None), is_leaf=lambda x: x is None)


class CurrentBatch(eqx.Module):
    """n currents of one kind, one per trajectory (`stack`): `current` holds every array
    leaf with a leading axis n; `size` is n.

    **Arguments:** `current` the stacked current; `size` n (static).
    """

    current: AbstractCurrent
    size: int = eqx.field(static=True)

    def batch_axes(self):
        """Every leaf one per trajectory (`jax.vmap` axes 0)."""
        return jax.tree.map(lambda _: 0, self.current)


def stack(items) -> CurrentBatch:
    """A batch of currents, one per trajectory, for `remus_jax.simulate_closed_loop` and
    the co-design (docs/currents.md, "Monte Carlo and the closed loop in a current").

    **Arguments:** `items` a non-empty sequence of currents of one kind and structure
    (the same constituents, grid shape, kind of vortex, ...).

    **Returns:** a `CurrentBatch` of `len(items)` currents (every array leaf stacked).
    """
    given = items
    items = list(items) if isinstance(items, (list, tuple)) else None
    if not items or not all(isinstance(c, AbstractCurrent) and not isinstance(c, LaneCurrent) for c in items):
        raise ParameterError("currents", "must be a non-empty list of currents", type(given).__name__)
    structure = jax.tree.structure(items[0])
    for i, c in enumerate(items):
        if jax.tree.structure(c) != structure:
            raise ParameterError(f"currents[{i}]", f"must have the kind and structure of currents[0] "
                                 f"({type(items[0]).__name__}: the same constituents, grid, static fields)",
                                 type(c).__name__)
        shapes = [jnp.shape(a) for a in jax.tree.leaves(c)]
        if shapes != [jnp.shape(a) for a in jax.tree.leaves(items[0])]:
            raise ParameterError(f"currents[{i}]", "must have leaves of the shapes of currents[0]'s", shapes)
    return CurrentBatch(current=jax.tree.map(lambda *xs: jnp.stack(xs), *items), size=len(items))


def _mask(axes):
    return jax.tree.map(lambda a: a == 0, axes, is_leaf=lambda a: a is None)


def _marked(current, axes):
    """(leaf, one per trajectory?) for every leaf of `current`, paired with its axis: both
    flattened with their None fields kept (a grid without time or depth axis holds None
    there, which `jax.tree.leaves` drops), so the pairs stay aligned."""
    none = lambda x: x is None  # noqa: E731
    return [(a, m) for a, m in zip(jax.tree.leaves(current, is_leaf=none), jax.tree.leaves(_mask(axes), is_leaf=none),
                                   strict=True) if a is not None]


def batch_of(current, field: str = "current"):
    """A current, or a batch of them, as `(current, axes, n)`: `axes` its `jax.vmap` axes
    (0 for leaves one per trajectory), `n` the batch size (None: one current shared by
    every trajectory). Checked at the edge: the leaves marked per trajectory share one
    leading size, and one trajectory's current has a (north, east) velocity.

    **Arguments:** `current` an `AbstractCurrent` or a `CurrentBatch`; `field` the
    argument's name in errors.

    **Returns:** `(current, axes, n)`."""
    if isinstance(current, CurrentBatch):
        current, axes = current.current, current.batch_axes()
    else:
        axes = current.batch_axes()
    pairs = _marked(current, axes)
    sizes = {int(jnp.shape(a)[0]) for a, m in pairs if m and jnp.ndim(a) >= 1}
    if any(m and jnp.ndim(a) == 0 for a, m in pairs) or len(sizes) > 1:
        raise ParameterError(field, "a batch of currents must hold one value per trajectory in every batched leaf "
                             "(one leading size)", sorted(sizes))
    n = sizes.pop() if sizes else None
    here = jnp.zeros((2,), dtype=jnp.result_type(float))
    one = lambda c: c.earth_velocity(0.0, here)  # noqa: E731
    try:
        shape = jax.eval_shape(one if n is None else jax.vmap(one, in_axes=(axes,)), current).shape
    except (ValueError, TypeError, IndexError) as e:
        raise ParameterError(field, f"{type(current).__name__} cannot be evaluated one trajectory at a time: "
                             f"{str(e).splitlines()[0]}", type(current).__name__) from None
    want = (2,) if n is None else (n, 2)
    if tuple(shape) != want:
        raise ParameterError(field, f"one current or a batch: give a batch of {type(current).__name__} as "
                             "remus_jax.currents.stack([...]) (docs/currents.md, \"Monte Carlo and the closed loop in "
                             "a current\")", tuple(shape))
    return current, axes, n


def split(current, axes):
    """`(batched, shared)`: the leaves one per trajectory and the others (`eqx.partition`)."""
    return eqx.partition(current, _mask(axes))


class LaneCurrent(AbstractCurrent):
    """A batch of currents evaluated one trajectory at a time (`jax.vmap` over the
    batched leaves, `axes`), whatever the integration method gives it: one trajectory's
    scalars (`Vmap`: the batched leaves already mapped away) or the batch's (n,) arrays
    (`Lanes`, `OneSystem`). Built inside the closed loop's vector field only.

    **Arguments:** `current` the current with its batched leaves; `axes` its `jax.vmap`
    axes (`batch_of`); `item_ndim` the rank of one trajectory's value of the first
    batched leaf (static)."""

    current: AbstractCurrent
    axes: Any
    item_ndim: int = eqx.field(static=True)

    @property
    def uniform(self):
        return self.current.uniform

    @property
    def steady(self):
        return self.current.steady

    @property
    def eq2_terms(self):
        return self.current.eq2_terms

    def _batch(self):
        """The batch's size when the batched leaves carry it, else None (one trajectory)."""
        first = next(a for a, m in _marked(self.current, self.axes) if m)
        return first.shape[0] if jnp.ndim(first) > self.item_ndim else None

    def _map(self, f, t, position=None):
        n = self._batch()
        if n is None:
            return f(self.current, t) if position is None else f(self.current, t, position)
        t = jnp.broadcast_to(t, (n,))
        if position is None:
            return jax.vmap(f, in_axes=(self.axes, 0))(self.current, t)
        return jax.vmap(f, in_axes=(self.axes, 0, 0))(self.current, t, jnp.broadcast_to(position, (n,) +
                                                                                       jnp.shape(position)[-1:]))

    def earth_velocity(self, t, position):
        return self._map(lambda c, s, p: c.earth_velocity(s, p), t, position)

    def velocity_at(self, t):
        return self._map(lambda c, s: c.velocity_at(s), t)

    def gradient(self, t, position):
        return self._map(lambda c, s, p: c.gradient(s, p), t, position)

    def time_derivative(self, t, position):
        return self._map(lambda c, s, p: c.time_derivative(s, p), t, position)

    def velocity_and_derivatives(self, t, position):
        return self._map(lambda c, s, p: c.velocity_and_derivatives(s, p), t, position)

    def step_ts(self):
        return None


def item_ndim(current, axes) -> int:
    """The rank of one trajectory's value of the first batched leaf."""
    first = next(a for a, m in _marked(current, axes) if m)
    return int(np.ndim(first)) - 1
