"""The turning part of a rudder design problem: the steady turning diameter at a rudder
angle (`remus_jax._turning`, differentiable by the implicit function theorem) of the
designed vehicle, or the worst over a robust batch, and its slack against the largest
diameter allowed."""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from .._turning import diameter_of_ratios, turn_ratios, turning_diameter_over_length

__all__ = ["TurnConstraint"]


class TurnConstraint(eqx.Module):
    """`max_diameter` (body lengths; inf when the diameter is only reported) and `rudder`
    (rad; one per vehicle of a robust batch) are arrays, so a batch of problems vmaps over
    them; `constrained` (whether the diameter is a constraint) and `stall` (whether the
    vehicles' model carries the fin's stall, `remus_jax._turning.has_stall`) are static."""

    max_diameter: Any
    rudder: Any
    constrained: bool = eqx.field(static=True)
    stall: bool = eqx.field(static=True)

    def _each(self, fn, vehicle, robust):
        if robust:
            return jax.vmap(fn)(vehicle, jnp.broadcast_to(self.rudder, jnp.shape(vehicle.hull.m)))
        return fn(vehicle, self.rudder)

    def diameters(self, vehicle, robust: bool):
        """The steady turning diameter (body lengths) and status code of `vehicle`, or of
        each vehicle of a robust batch ((n,) each): the steady turn with its checks of
        branch and stability (`remus_jax._turning.steady_turn_of`)."""
        return self._each(lambda v, dr: turning_diameter_over_length(v, dr, self.stall), vehicle, robust)

    def values(self, vehicle, robust: bool):
        """The diameter alone (body lengths), for a constraint's value and derivatives:
        Newton's solution, differentiated by the implicit function theorem, without the
        checks (the design is verified with them)."""
        return self._each(lambda v, dr: diameter_of_ratios(turn_ratios(v, dr, self.stall)), vehicle, robust)

    def worst(self, vehicle, robust: bool):
        """The largest diameter (body lengths) and the worst status code (0: every turn
        solved) over a robust batch; the vehicle's own for one vehicle."""
        d, status = self.diameters(vehicle, robust)
        return jnp.max(d), jnp.max(status)

    def slack(self, vehicle, robust: bool):
        """`max_diameter - diameter` per vehicle (>= 0: turns within the diameter), -inf
        where the turn was not solved."""
        d, status = self.diameters(vehicle, robust)
        return jnp.where(status == 0, self.max_diameter - d, -jnp.inf)
