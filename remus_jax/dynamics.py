"""The vector fields of the model, written once: Eq. 11, Eq. 16 and the current (Eq. 8).

States are arrays whose last axis holds the components:

- relative state `nu_r = (u_r, v_r, r)`: surge and sway velocity relative to the water
  (m/s) and yaw rate (rad/s);
- full state `(u_r, v_r, r, x, y, psi)`: the relative state, then the earth-frame
  position (m) and heading (rad).

Under the paper's assumptions (steady, spatially uniform, irrotational current) the
relative dynamics are those of calm water (Eq. 11 with u, v replaced by u_r, v_r), and
the current enters the kinematics only. `current=None` means calm water. Every other
module calls these functions.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp

from .coefficients import Coefficients, reduced_coefficients
from .vehicle import Vehicle, _check

__all__ = [
    "Current",
    "CurrentPath",
    "current_velocity",
    "kinematics",
    "full_rates_from_coefficients",
    "eq11",
    "relative_rates",
    "full_rates",
    "body_current",
    "ground_velocity",
    "relative_velocity",
]


class Current(eqx.Module):
    """A steady, spatially uniform, irrotational current (Eq. 8).

    `speed` Uc (m/s, >= 0) and `direction` beta_c (rad): the earth-frame direction the
    water flows *towards*, measured like the heading psi from the earth x axis.
    Use `Current.from_degrees` for a direction in degrees.
    """

    speed: Any = eqx.field(converter=lambda x: jnp.asarray(x, dtype=jnp.result_type(float)))
    direction: Any = eqx.field(converter=lambda x: jnp.asarray(x, dtype=jnp.result_type(float)))

    def __check_init__(self):
        _check("current.speed", self.speed, "must be >= 0 (m/s)", lambda v: v >= 0)
        _check("current.direction", self.direction, "", None)

    @classmethod
    def from_degrees(cls, speed, direction_deg) -> "Current":
        """A current of `speed` m/s flowing towards `direction_deg` degrees."""
        return cls(speed=speed, direction=jnp.deg2rad(jnp.asarray(direction_deg, dtype=jnp.result_type(float))))

    @property
    def velocity(self):
        """Earth-frame current velocity (Uc cos beta_c, Uc sin beta_c), m/s."""
        return jnp.stack(
            [self.speed * jnp.cos(self.direction), self.speed * jnp.sin(self.direction)], axis=-1
        )


class CurrentPath(eqx.Module):
    """A spatially uniform current that varies in time: earth-frame velocity components
    `cx`, `cy` (m/s) on the uniform time grid `t0 + k dt` (last axis), linearly
    interpolated between the nodes and held constant outside the grid.

    Used for a slowly varying current (`remus_jax.montecarlo.GaussMarkov`) under the
    relative-velocity formulation: the relative dynamics stay those of calm water and the
    current enters the kinematics only. That neglects the terms of Eq. 2 for an unsteady
    current (docs/montecarlo.md says when this is a fair approximation).
    """

    t0: Any
    dt: Any
    cx: Any
    cy: Any

    def velocity_at(self, t):
        """(cx, cy) at time `t` (m/s), each with the leading shape of the path."""
        n = self.cx.shape[-1]
        s = jnp.clip((t - self.t0) / self.dt, 0.0, n - 1.0)
        i = jnp.clip(jnp.floor(s), 0, n - 2).astype(jnp.int32)
        w = s - i
        take = lambda a: jnp.take(a, i, axis=-1) * (1.0 - w) + jnp.take(a, i + 1, axis=-1) * w  # noqa: E731
        return take(self.cx), take(self.cy)


def current_velocity(current, t=None):
    """Earth-frame current velocity (m/s) as a pair (cx, cy): `Uc cos beta_c, Uc sin beta_c`
    for a steady `Current`, the interpolated value at `t` for a `CurrentPath`."""
    if isinstance(current, CurrentPath):
        if t is None:
            raise ValueError("a CurrentPath needs the time t")
        return current.velocity_at(t)
    return current.speed * jnp.cos(current.direction), current.speed * jnp.sin(current.direction)


def eq11(nu, c: Coefficients, thrust):
    """Eq. 11: (u', v', r') of the relative state `nu` for reduced coefficients `c`.

    `thrust` is the propeller thrust T (N); `T' = T/(m + a11)`.
    """
    u, v, r = nu[..., 0], nu[..., 1], nu[..., 2]
    du = c.A * v * r + c.D * r**2 + c.alpha * u * jnp.abs(u) + thrust * c.inv_m11
    dv = c.G * u * v + c.H * u * r + c.K * v * jnp.abs(v) + c.M * r * jnp.abs(r)
    dr = c.I * u * v + c.J * u * r + c.L * v * jnp.abs(v) + c.N * r * jnp.abs(r)
    return jnp.stack([du, dv, dr], axis=-1)


def relative_rates(nu_r, vehicle: Vehicle, thrust):
    """Time derivative of the relative state (u_r, v_r, r): Eq. 11 with Eq. 12.

    Independent of the current (steady uniform current, MODEL.md).
    """
    return eq11(nu_r, reduced_coefficients(vehicle), thrust)


def body_current(psi, current: Current | None):
    """Body-frame current (u_c, v_c) at heading `psi` (Eq. 8): Uc cos(beta_c - psi), Uc sin(beta_c - psi)."""
    if current is None:
        z = jnp.zeros_like(psi)
        return z, z
    rel = current.direction - psi
    return current.speed * jnp.cos(rel), current.speed * jnp.sin(rel)


def ground_velocity(nu_r, psi, current: Current | None):
    """Ground-referenced body velocities (u, v, r) = nu_r + nu_c at heading `psi`."""
    uc, vc = body_current(psi, current)
    return jnp.stack([nu_r[..., 0] + uc, nu_r[..., 1] + vc, nu_r[..., 2]], axis=-1)


def relative_velocity(nu, psi, current: Current | None):
    """Relative body velocities (u_r, v_r, r) = nu - nu_c at heading `psi`."""
    uc, vc = body_current(psi, current)
    return jnp.stack([nu[..., 0] - uc, nu[..., 1] - vc, nu[..., 2]], axis=-1)


def kinematics(nu_r, psi, current: Current | CurrentPath | None, t=None):
    """Eq. 16 with a current: (x', y', psi') from the relative state and heading
    (`t`, the time, is needed only for a `CurrentPath`)."""
    u, v, r = nu_r[..., 0], nu_r[..., 1], nu_r[..., 2]
    c, s = jnp.cos(psi), jnp.sin(psi)
    dx = u * c - v * s
    dy = u * s + v * c
    if current is not None:
        cx, cy = current_velocity(current, t)
        dx = dx + cx
        dy = dy + cy
    return jnp.stack([dx, dy, r], axis=-1)


def full_rates_from_coefficients(state, c: Coefficients, thrust, current: Current | CurrentPath | None, t=None):
    """Time derivative of the full state (u_r, v_r, r, x, y, psi) for coefficients `c`
    (`t`, the time, is needed only for a `CurrentPath`)."""
    nu_r = state[..., :3]
    return jnp.concatenate(
        [eq11(nu_r, c, thrust), kinematics(nu_r, state[..., 5], current, t)], axis=-1
    )


def full_rates(state, vehicle: Vehicle, thrust, current: Current | None = None):
    """Time derivative of the full state (u_r, v_r, r, x, y, psi).

    Relative dynamics of Eq. 11 and the kinematics of Eq. 16 plus the current's drift.
    """
    return full_rates_from_coefficients(state, reduced_coefficients(vehicle), thrust, current)
