"""The horizontal model's vector field as a value that the integration methods take like
any other field (`AbstractBatchMethod.solve`)."""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from .._current import AbstractCurrent, CalmWater
from .._fields import rates_components
from .._model import Model

__all__ = ["ModelField", "fin_angle"]


def fin_angle(angle, t, y: tuple):
    """A fin angle input at `t`, `y` (a tuple of components): `angle(t, y)` of each
    trajectory (mapped over a batch's (n,) components, and over `t` where it is (n,)
    too), or the angle given, or None: the one calling convention of a fin angle, a
    function of one trajectory's time and (k,) state."""
    if angle is None or not callable(angle):
        return angle
    if jnp.ndim(y[0]) == 0:
        return angle(t, jnp.stack(y))
    return jax.vmap(angle, in_axes=(0 if jnp.ndim(t) else None, 0))(t, jnp.stack(y, axis=-1))


class ModelField(eqx.Module):
    """The horizontal model's vector field (`remus_jax.rates`: Eq. 11, with Eq. 16 and the
    current for 6 states) as a field of `AbstractBatchMethod.solve`: callable as
    `field(t, y, args)` on components like any other field (`args` unused), elementwise
    over one trajectory's scalars or a batch's (n,) arrays.

    **Arguments** (its fields):

    - `model`: a `remus_jax.Model` (`remus_jax.compile_model`).
    - `current`: an `AbstractCurrent` (default calm water); its leaves may hold one value
      per trajectory (its batch axes), which the methods map with the trajectories.
    - `rudder`: the rudder deflection (rad): None (zero), a number, or `rudder(t, y) -> dr`
      of one trajectory's time and (k,) state, the one calling convention of a rudder.

    The methods integrate it as they integrate any field; the built-in ones also know it
    (the current's kinks and batch axes, the linear tails of `Lanes`), which is their own
    business, not their callers'.
    """

    model: Model
    current: AbstractCurrent = eqx.field(default_factory=CalmWater)
    rudder: Any = None

    def deflection(self, t, y: tuple):
        """The rudder angle at `t`, `y` (a tuple of components): `rudder(t, y)` of each
        trajectory (mapped over a batch's (n,) components, and over `t` where it is (n,)
        too), or the angle given, or None."""
        return fin_angle(self.rudder, t, y)

    def rates(self, t, y: tuple, current: AbstractCurrent) -> tuple:
        """The field in the current `current` (the lanes pass each lane's own)."""
        return rates_components(self.model, t, y, current, self.deflection(t, y))

    def __call__(self, t, y: tuple, args=None) -> tuple:
        return self.rates(t, y, self.current)
