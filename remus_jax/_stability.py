"""Straight-line stability: x0 and its Jacobian (Eq. 13-14), the criteria of Eq. 15 and
the stability margin. Each formula is written once here.

The sway-yaw block of the Jacobian at x0 (Eq. 14) is U0 [[G, H], [I, J]]: its trace and
determinant per unit U0 are G + J and G J - H I (`sway_yaw_trace_det`), the two
quantities of Eq. 15. Per body length travelled (lambda L / U0) the eigenvalues are the
roots of s^2 - t s + d with t = L (G + J), d = L^2 (G J - H I), independent of the
thrust; the *margin* is minus their largest real part. Both eigenvalue functions and the
margin call `_quadratic_roots`, and the smooth margin constraints of the design use the
same t and d.
"""


from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from ._errors import ParameterError
from ._fields import rates
from ._misc import module_repr
from ._validate import check, check_deflection, check_vehicle
from ._model import Coefficients, Model, _reduced_coefficients, compile_checked, compile_model, reduced_coefficients
from ._vehicle import Vehicle

__all__ = [
    "thrust_for_speed",
    "forward_speed",
    "straight_equilibrium",
    "jacobian",
    "jacobian_x0",
    "eigenvalues",
    "StabilityCriteria",
    "stability_criteria",
    "sway_yaw_eigenvalues",
    "stability_margin",
    "margin_constraints",
]


def thrust_for_speed(vehicle: Vehicle, speed):
    """The thrust T (N) whose straight-running equilibrium has surge speed `speed` (Eq. 13).

    T = -Xu|u| U0^2.

    **Arguments:** `vehicle` one vehicle or a batch; `speed` U0 (m/s, > 0; an array broadcasts against the batch).

    **Returns:** T (N), a jax array of the batch shape.
    """
    check_vehicle(vehicle, "thrust_for_speed")
    return compile_checked(vehicle, speed=speed).thrust


def forward_speed(vehicle: Vehicle, thrust):
    """U0 = sqrt(-T / Xu|u|), the surge speed of the straight-running equilibrium (Eq. 13).

    **Arguments:** `vehicle` one vehicle or a batch; `thrust` T (N, > 0; Xu|u| < 0 is checked by the vehicle).

    **Returns:** U0 (m/s), a jax array of the batch shape.
    """
    return compile_model(vehicle, thrust).U0


def as_model(system, thrust, where: str, *, checked: bool = False) -> Model:
    """The compiled model of `system`: a `Model` as it is (it carries its thrust, so
    `thrust` must be None), or a vehicle (one or a batch) compiled at `thrust` (N, > 0).
    The one dispatch of the functions that take a vehicle or a model; `checked`: the
    caller has checked the vehicle (`check_vehicle`) already."""
    if isinstance(system, Model):
        if thrust is not None:
            raise ParameterError("thrust", f"{where}: a compiled Model carries its thrust; give none", thrust)
        return system
    if not isinstance(system, Vehicle):
        raise ParameterError("vehicle", f"{where} takes a remus_jax.Vehicle (or a compiled Model)",
                             type(system).__name__)
    if thrust is None:
        raise ParameterError("thrust", f"{where} of a vehicle needs the thrust T (N, > 0)")
    return compile_checked(system, thrust) if checked else compile_model(system, thrust)


def straight_equilibrium(system: Vehicle | Model, thrust=None):
    """x0 = (U0, 0, 0), the straight-running equilibrium (Eq. 13).

    **Arguments:** `system` one vehicle or a batch, with `thrust` T (N, > 0); or a
    compiled `Model` (which carries its thrust; `thrust` None).

    **Returns:** x0 (m/s, m/s, rad/s), a jax array of shape (..., 3).
    """
    model = as_model(system, thrust, "straight_equilibrium")
    z = jnp.zeros_like(model.U0)
    return jnp.stack([model.U0, z, z], axis=-1)


def hurwitz_terms(A):
    """The Routh-Hurwitz terms (a2, a0, a2 a1 - a0) of the characteristic polynomial
    s^3 + a2 s^2 + a1 s + a0 of 3x3 matrices `A` (..., 3, 3): a2 = -trace, a1 the sum of the
    principal 2x2 minors, a0 = -det. Every eigenvalue has a negative real part exactly when
    all three are > 0 (`hurwitz_stable`); a2 a1 - a0 changes sign where a complex pair
    crosses the imaginary axis (a Hopf point). The one place the cubic's criteria are written."""
    a2 = -jnp.trace(A, axis1=-2, axis2=-1)
    a1 = (A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]) + (
        A[..., 0, 0] * A[..., 2, 2] - A[..., 0, 2] * A[..., 2, 0]) + (
        A[..., 1, 1] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 1])
    a0 = -jnp.linalg.det(A)
    return a2, a0, a2 * a1 - a0


def hurwitz_stable(A):
    """Whether every eigenvalue of the 3x3 matrix `A` has a negative real part: the
    Routh-Hurwitz conditions on its characteristic polynomial s^3 + a2 s^2 + a1 s + a0
    (a2 > 0, a0 > 0, a2 a1 > a0; `hurwitz_terms`), in closed form (no eigenvalue solver in a batch)."""
    a2, a0, hopf = hurwitz_terms(A)
    return (a2 > 0) & (a0 > 0) & (hopf > 0)


def jacobian(system: Vehicle | Model, thrust=None, nu=None, *, rudder=None):
    """The 3x3 Jacobian of the relative dynamics at `nu` (default x0), by `jax.jacfwd`.

    **Arguments:** `system` a single vehicle, with `thrust` T (N, > 0); or a compiled
    single `Model` (`thrust` None); `nu` a relative state (u_r, v_r, r) (m/s, m/s,
    rad/s), or states (..., 3); None (default): x0; `rudder` a fixed rudder deflection
    (rad, within `Rudder.max_deflection`; default none, the paper's fixed rudders).

    **Returns:** d(u', v', r')/d(u_r, v_r, r) (1/s and the mixed units of the state), a
    jax array of shape (3, 3), or (..., 3, 3) for states (..., 3).
    """
    model = as_model(system, thrust, "jacobian")
    if isinstance(system, Vehicle):
        rudder = check_deflection(rudder, system)  # traced: checked when the program runs

    def one(y):
        return jax.jacfwd(lambda y: rates(model, y, rudder=rudder))(y)

    if nu is None:
        return one(straight_equilibrium(model))
    nu = jnp.asarray(nu)
    if nu.ndim < 1 or nu.shape[-1] != 3:
        raise ParameterError("nu", "must be a relative state (u_r, v_r, r): last axis of 3 components",
                             tuple(nu.shape))
    if nu.ndim == 1:
        return one(nu)
    return jnp.vectorize(one, signature="(3)->(3,3)")(nu)


def jacobian_x0(system: Vehicle | Model, thrust=None):
    """Eq. 14: the Jacobian at x0 in closed form, [[2 alpha U0, 0, 0], [0, G U0, H U0], [0, I U0, J U0]].

    **Arguments:** `system` one vehicle or a batch, with `thrust` T (N, > 0); or a
    compiled `Model` (`thrust` None).

    **Returns:** a jax array of shape (..., 3, 3) (equal to `jacobian(vehicle, thrust)`).
    """
    model = as_model(system, thrust, "jacobian_x0")
    c, U0 = model.coefficients, model.U0
    z = jnp.zeros_like(U0)
    return jnp.stack(
        [
            jnp.stack([2 * c.alpha * U0, z, z], axis=-1),
            jnp.stack([z, c.G * U0, c.H * U0], axis=-1),
            jnp.stack([z, c.I * U0, c.J * U0], axis=-1),
        ],
        axis=-2,
    )


def eigenvalues(matrix):
    """Eigenvalues of a real square matrix (complex), by `jnp.linalg.eigvals`.

    **Arguments:** `matrix` of shape (..., n, n), for example a `jacobian`.

    **Returns:** the n eigenvalues (complex, in `eigvals`'s order), shape (..., n).
    """
    return jnp.linalg.eigvals(matrix)


def sway_yaw_trace_det(c: Coefficients):
    """(G + J, G J - H I): trace and determinant of the sway-yaw block of Eq. 14 per unit
    U0, the two quantities of Eq. 15. The one place they are written."""
    return c.G + c.J, c.G * c.J - c.H * c.I


def _quadratic_roots(t, d):
    """The roots of s^2 - t s + d (complex), the one with the larger real part first."""
    t = t + 0j
    disc = jnp.sqrt(t**2 - 4 * d)
    return jnp.stack([(t + disc) / 2, (t - disc) / 2], axis=-1)


class StabilityCriteria(eqx.Module):
    """The two quantities of Eq. 15: x0 is stable exactly when `G_plus_J < 0` and `GJ_minus_HI > 0`.

    They are the (non-dimensional, per unit U0) trace and determinant of the sway-yaw
    block of Eq. 14, so the verdict does not depend on the thrust. `stable` gives the
    verdict (a boolean array of the vehicles' batch shape). Built by `stability_criteria`.
    """

    G_plus_J: Any
    GJ_minus_HI: Any

    @property
    def stable(self):
        return (self.G_plus_J < 0) & (self.GJ_minus_HI > 0)

    def __repr__(self):
        return module_repr(self, {"stable": self.stable})


def criteria_of(c: Coefficients) -> StabilityCriteria:
    """Eq. 15 from reduced coefficients."""
    t, d = sway_yaw_trace_det(c)
    return StabilityCriteria(G_plus_J=t, GJ_minus_HI=d)


def stability_criteria(vehicle: Vehicle) -> StabilityCriteria:
    """Eq. 15 for a vehicle.

    **Arguments:** `vehicle` one vehicle or a batch (any batch shape).

    **Returns:** `StabilityCriteria` (`G_plus_J`, `GJ_minus_HI` in 1/m, jax arrays of the
    batch shape, and the verdict `stable`).
    """
    check_vehicle(vehicle, "stability_criteria")
    return criteria_of(reduced_coefficients(vehicle))


def sway_yaw_eigenvalues(system: Vehicle | Model, thrust=None):
    """The two eigenvalues of the sway-yaw block of Eq. 14, in closed form (complex, 1/s).

    U0 times the roots of s^2 - (G + J) s + (G J - H I). The surge eigenvalue is
    2 alpha U0 < 0. Ordered so that the first has the larger real part.

    **Arguments:** `system` one vehicle or a batch, with `thrust` T (N, > 0); or a
    compiled `Model` (`thrust` None).

    **Returns:** a complex jax array of shape (..., 2).
    """
    model = as_model(system, thrust, "sway_yaw_eigenvalues")
    t, d = sway_yaw_trace_det(model.coefficients)
    return model.U0[..., None] * _quadratic_roots(t, d)


def per_length_trace_det(c: Coefficients, length):
    """(t, d) = (L (G + J), L^2 (G J - H I)): the sway-yaw block per body length travelled."""
    t, d = sway_yaw_trace_det(c)
    return length * t, length**2 * d


def margin_of(c: Coefficients, length):
    """-max Re(lambda) L / U0 of the sway-yaw eigenvalues at x0 from reduced coefficients."""
    return -jnp.max(_quadratic_roots(*per_length_trace_det(c, length)).real, axis=-1)


def stability_margin(vehicle: Vehicle):
    """-max Re(lambda) L / U0 of the sway-yaw eigenvalues at x0: > 0 means straight-line stable.

    Non-dimensional (per body length travelled), independent of the thrust; the roots of
    s^2 - t s + d with t = L (G + J), d = L^2 (G J - H I).

    **Arguments:** `vehicle` one vehicle or a batch.

    **Returns:** the margin (dimensionless), a jax array of the batch shape.
    """
    check_vehicle(vehicle, "stability_margin")
    return vehicle_margin(vehicle)


def vehicle_margin(vehicle: Vehicle):
    """`stability_margin` of a checked vehicle (the package's inner calls)."""
    return margin_of(_reduced_coefficients(vehicle), vehicle.hull.length)


def margin_constraints_of(c: Coefficients, length, margin):
    """(c1, c2) = (-(t + 2 m), d + m t + m^2) from reduced coefficients (see `margin_constraints`)."""
    t, d = per_length_trace_det(c, length)
    return jnp.stack([-(t + 2 * margin), d + margin * t + margin**2], axis=-1)


def margin_constraints(vehicle: Vehicle, margin):
    """The smooth Routh-Hurwitz quantities (c1, c2) of the shifted sway-yaw matrix.

    Both eigenvalues of `L [[G, H], [I, J]]` have real part < -m exactly when
    `c1 = -(t + 2 m) > 0` and `c2 = d + m t + m^2 > 0` (the trace and determinant of the
    matrix shifted by m); so `margin_constraints(v, m) > 0` (both) exactly when
    `stability_margin(v) > m`. Smooth everywhere, unlike the eigenvalues.

    **Arguments:** `vehicle` one vehicle or a batch; `margin` m (dimensionless, per body length; finite; 0 gives the
    two criteria of Eq. 15 scaled by L and L^2).

    **Returns:** (c1, c2), a jax array of shape (..., 2).
    """
    check_vehicle(vehicle, "margin_constraints")
    return vehicle_margin_constraints(vehicle, check("margin", margin, "", None))


def vehicle_margin_constraints(vehicle: Vehicle, margin):
    """`margin_constraints` of a checked vehicle and margin (the package's inner calls)."""
    return margin_constraints_of(_reduced_coefficients(vehicle), vehicle.hull.length, margin)
