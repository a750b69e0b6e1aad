"""The vector fields of the model, written once: Eq. 11 (with the rudder deflection),
Eq. 16 and the current (Eq. 8).

States have their components on the last axis (arrays), or are tuples of components
(the structure-of-arrays form of the batched integrators):

- relative state `nu_r = (u_r, v_r, r)`: surge and sway velocity relative to the water
  (m/s) and yaw rate (rad/s);
- full state `(u_r, v_r, r, x, y, psi)`: the relative state, then the earth-frame
  position (m) and heading (rad).

Under the paper's assumptions (steady, spatially uniform, irrotational current) the
relative dynamics are those of calm water (Eq. 11 with u, v replaced by u_r, v_r), and
the current enters the kinematics only. `current=None` means calm water. A current that
varies in time or space (`AbstractCurrent.eq2_terms`) adds Eq. 2's terms to the relative
dynamics, written once in `current_terms` (docs/theory.md, "Non-uniform and unsteady
current (Eq. 2, Eq. 3)"); they need the position and heading, so only the full state takes
such a current.

The rudder deflection dr (rad; positive dr turns the vehicle to port, docs/theory.md)
enters through `rudder`: None (the rudders at zero), a number, or a function
`rudder(t, y) -> dr` of the time and the state of one trajectory (for example an
autopilot or a manoeuvre's rudder schedule). `eq11_components` is the one place the
equations of motion are written; every other function here, and every other module,
calls it. The model's vector field has one public name, `rates` (of a compiled model;
`eq11` is Eq. 11 alone on reduced coefficients), and one as a field of the integration
methods, `vector_field`.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp

from ._current import AbstractCurrent, as_current
from ._errors import ParameterError
from ._model import BodyInertia, Coefficients, FinStall, Model

__all__ = [
    "eq11",
    "kinematics",
    "rates",
    "body_current",
    "ground_velocity",
    "relative_velocity",
]

#: What the model's field takes as its rudder deflection: None (zero), an angle (rad) or a
#: function `rudder(t, y) -> dr` of one trajectory's time and state (not the fin pair,
#: `remus_jax.Rudder`).
Deflection = Callable[[Any, Any], Any] | Any | None


def eq11_components(u, v, r, c: Coefficients, thrust, dr=None, stall: FinStall | None = None):
    """Eq. 11 (with Eq. 12's coefficients `c`) on components: (u', v', r').

    `dr` the rudder deflection (rad) or None; it adds `P u|u| dr` to v' and `Q u|u| dr`
    to r' (docs/theory.md, "Rudder deflection"; rudder drag in surge is neglected).

    `stall` (a `FinStall`, or None: no stall) caps the fin's lift where its effective
    angle of attack alpha = dr - (v + xfin r)/u exceeds the stall angle s in size
    (docs/manoeuvres.md, "Fin stall"). The linear fin force rho cLa Sfin u (|u| dr - v -
    xfin r) = rho cLa Sfin u^2 alpha (u > 0) is spread over the dr term above and the
    rudder's share inside the totals of G ... N (docs/theory.md, "The rudder split"), so the cap is
    added as a correction of the whole: rho cLa Sfin w at the rudder, w = u (clip(a, -s|u|,
    s|u|) - a) with a = |u| dr - (v + xfin r), which Eq. 12 turns into `P w` in v' and
    `Q w` in r'. Where the fin is not stalled w = 0 and nothing changes (bit for bit).
    """
    du = c.A * v * r + c.D * r**2 + c.alpha * u * jnp.abs(u) + thrust * c.inv_m11
    dv = c.G * u * v + c.H * u * r + c.K * v * jnp.abs(v) + c.M * r * jnp.abs(r)
    dr_ = c.I * u * v + c.J * u * r + c.L * v * jnp.abs(v) + c.N * r * jnp.abs(r)
    if dr is not None:
        uu = u * jnp.abs(u) * dr
        dv = dv + c.P * uu
        dr_ = dr_ + c.Q * uu
    if stall is not None:
        a = (0.0 if dr is None else jnp.abs(u) * dr) - (v + stall.arm * r)  # |u| alpha
        finite = stall.angle < jnp.inf
        # inf * 0 would be nan, and so would its gradient in the branch not taken: both wheres
        cap = jnp.where(finite, jnp.where(finite, stall.angle, 0.0) * jnp.abs(u), jnp.inf)
        w = u * (jnp.clip(a, -cap, cap) - a)
        stalled = w != 0
        dv = jnp.where(stalled, dv + c.P * w, dv)
        dr_ = jnp.where(stalled, dr_ + c.Q * w, dr_)
    return du, dv, dr_


def kinematics_components(u, v, r, psi, current: AbstractCurrent, t=None):
    """Eq. 16 with a current on components: (x', y', psi') from the relative state."""
    return heading_kinematics(u, v, r, jnp.cos(psi), jnp.sin(psi), current, t)


def heading_kinematics(u, v, r, cos_psi, sin_psi, current: AbstractCurrent, t=None):
    """Eq. 16 with a current on components, the heading given by its cosine and sine (an
    integrator may carry them as states, c' = -r s, s' = r c, instead of evaluating them):
    (x', y', psi')."""
    return earth_rates(u, v, r, cos_psi, sin_psi, current.velocity_at(t))


def earth_rates(u, v, r, cos_psi, sin_psi, water):
    """Eq. 16 plus the water's earth-frame velocity `water = (cx, cy)` at the vehicle
    (docs/theory.md, "Steady uniform current (Eq. 8, Eq. 18)"): (x', y', psi')."""
    cx, cy = water
    return u * cos_psi - v * sin_psi + cx, u * sin_psi + v * cos_psi + cy, r


def current_terms(inertia: BodyInertia, c: Coefficients, t, u, v, r, x, y, cos_psi, sin_psi,
                  current: AbstractCurrent, ground, local=None):
    """Eq. 2's terms of a current that varies in time or space, as additions to
    (u_r', v_r', r') (docs/theory.md, "Non-uniform and unsteady current (Eq. 2, Eq. 3)").

    The water's acceleration along the vehicle's path, a = R^T (d_t V_c + G V_g) with V_g
    the ground velocity, and the rate of strain Sigma = R^T (G + G^T)/2 R (Eq. 3) give the
    forces X_c = (m_F - m) a_x - (Sigma p)_x, Y_c = (m_F - m) a_y - (Sigma p)_y and the
    moment N_c = -m xg a_y, p = ((m_F + a11) u_r, (m_F + a22) v_r + a26 r) the translational
    impulse of the body and its displaced fluid; solved like Eq. 10 (Eq. 12's E, F). A
    uniform current skips the gradient, a steady one the time derivative (decided when
    the program is traced).

    **Arguments:** `inertia` the model's `BodyInertia`; `c` its `Coefficients`; `t` the
    time (s); `u`, `v`, `r` the relative state; `x`, `y` the earth-frame position (m);
    `cos_psi`, `sin_psi` the heading's; `current` the current; `ground` the vehicle's
    earth-frame ground velocity (x', y') (`earth_rates`); `local` the current's time
    derivative and gradient at (t, x, y) when already evaluated (the last two of
    `AbstractCurrent.velocity_and_derivatives`), or None.

    **Returns:** the additions (du, dv, dr) to (u_r', v_r', r').
    """
    gn, ge = ground
    here = jnp.stack([x, y], axis=-1)
    an = ae = 0.0
    if not current.steady:
        dt = current.time_derivative(t, here) if local is None else local[0]
        an, ae = dt[..., 0], dt[..., 1]
    mf = inertia.displaced
    ux = vy = 0.0  # -(Sigma p), body frame
    if not current.uniform:
        g = current.gradient(t, here) if local is None else local[1]
        gnn, gne, gen, gee = g[..., 0, 0], g[..., 0, 1], g[..., 1, 0], g[..., 1, 1]
        an = an + gnn * gn + gne * ge
        ae = ae + gen * gn + gee * ge
        sxy = 0.5 * (gne + gen)
        cc, ss, cs = cos_psi * cos_psi, sin_psi * sin_psi, cos_psi * sin_psi
        sig_xx = cc * gnn + 2.0 * cs * sxy + ss * gee
        sig_yy = ss * gnn - 2.0 * cs * sxy + cc * gee
        sig_xy = (cc - ss) * sxy + cs * (gee - gnn)
        px = (mf + inertia.a11) * u
        py = (mf + inertia.a22) * v + inertia.a26 * r
        ux = -(sig_xx * px + sig_xy * py)
        vy = -(sig_xy * px + sig_yy * py)
    ax = cos_psi * an + sin_psi * ae  # R^T a, body frame
    ay = -sin_psi * an + cos_psi * ae
    excess = mf - inertia.m  # the vehicle's inertia less the Froude-Krylov force
    xc = excess * ax + ux
    yc = (excess * ay + vy) / (inertia.m + inertia.a22)
    nc = -inertia.mxg * ay / inertia.i66
    det = 1.0 - c.E * c.F
    return xc * c.inv_m11, (yc - c.E * nc) / det, (nc - c.F * yc) / det


def rates_components(model: Model, t, y: tuple, current: AbstractCurrent, dr=None) -> tuple:
    """The time derivative of a state given as a tuple of 3 or 6 components; a current
    with Eq. 2 terms (`AbstractCurrent.eq2_terms`) adds `current_terms` and needs the 6."""
    u, v, r = y[0], y[1], y[2]
    d = eq11_components(u, v, r, model.coefficients, model.thrust, dr, model.stall)
    eq2 = current.eq2_terms
    if eq2 and len(y) != 6:
        raise ParameterError("current", f"{type(current).__name__} varies in time or space: its Eq. 2 terms need the "
                             "position and heading, so the state must have 6 components (u_r, v_r, r, x, y, psi)",
                             type(current).__name__)
    if len(y) == 3:
        return d
    if not eq2:
        return d + kinematics_components(u, v, r, y[5], current, t)
    if model.inertia is None:
        raise ParameterError("model", "has no BodyInertia for a current's Eq. 2 terms (build it with "
                             "remus_jax.compile_model)", type(model).__name__)
    x, yy, psi = y[3], y[4], y[5]
    cos_psi, sin_psi = jnp.cos(psi), jnp.sin(psi)
    local = None
    if current.uniform:
        water = water_velocity(current, t, x, yy)
    else:  # the velocity and its derivatives in one call (one lookup of a grid's cell)
        water, *local = current.velocity_and_derivatives(t, jnp.stack([x, yy], axis=-1))
        water = (water[..., 0], water[..., 1])
    kin = earth_rates(u, v, r, cos_psi, sin_psi, water)
    extra = current_terms(model.inertia, model.coefficients, t, u, v, r, x, yy, cos_psi, sin_psi, current, kin[:2],
                          local)
    return tuple(a + b for a, b in zip(d, extra)) + kin


def water_velocity(current: AbstractCurrent, t, x, y):
    """The current's earth-frame velocity (cx, cy) at time `t` and position (x, y) (m),
    on components: `velocity_at(t)` for a uniform current, `earth_velocity` else."""
    if current.uniform:
        return current.velocity_at(t)
    c = current.earth_velocity(t, jnp.stack([x, y], axis=-1))
    return c[..., 0], c[..., 1]


def edge_status(current: AbstractCurrent, t, y: tuple, status):
    """A batch of trajectories' statuses with the gridded fields' edge rule (docs/currents.md,
    "Portraits and manoeuvres in a current"): `remus_jax.currents.grid_status`, the one
    rule, applied to each trajectory's final state alone (where a method keeps no saved
    path): a trajectory stopped by its integration (`max_steps_reached`, `non_finite` or
    `solver_failed`) where the field has no velocity gets `Status.land` (20) if it stopped
    on land and `Status.left_grid` (19) if it stopped at a refusing grid's edge (the state
    and a probe just ahead along its ground velocity are looked at). Pure JAX: it runs
    inside the jitted batch. A current without grids leaves every status as it is.

    **Arguments:** `current` the current (one, shared by the batch); `t` the time (s) at
    which the grids are looked at, one or (n,) (a steady grid: any); `y` the final full states as a
    tuple of 6 components, each (n,); `status` (n,) the integration's codes.

    **Returns:** the codes (n,), int32.
    """
    from ._flows_io import _grids, grid_status

    if not _grids(current):
        return status
    finals = jnp.stack(y, axis=-1)
    ts = jnp.broadcast_to(jnp.asarray(t, finals.dtype), jnp.shape(status))  # one time, or one per trajectory
    return jax.vmap(lambda f, s, t1: grid_status(current, t1[None], f[None, 3:5], f, s))(
        finals, status, ts).astype(jnp.int32)


def rudder_angle(rudder: Deflection, t, y):
    """The deflection `rudder` asks for at (t, y): None, a number, or `rudder(t, y)`."""
    if rudder is None:
        return None
    if callable(rudder):
        return rudder(t, y)
    return rudder


def rates(model: Model, y, t=0.0, current: AbstractCurrent | None = None, rudder: Deflection = None):
    """The time derivative of the state `y` (..., 3) or (..., 6) under `model`.

    **Arguments:**

    - `model`: a `remus_jax.Model` (`remus_jax.compile_model`).
    - `y`: relative state(s) (u_r, v_r, r) or full state(s) (u_r, v_r, r, x, y, psi).
    - `t`: the time (s), for a time-varying current or rudder.
    - `current`: a current (`AbstractCurrent`) or None (calm water). A steady uniform one
      enters the kinematics only; one that varies in time or space adds Eq. 2's terms
      (`AbstractCurrent.eq2_terms`; docs/theory.md, "Non-uniform and unsteady current
      (Eq. 2, Eq. 3)") and needs the 6 components.
    - `rudder`: the rudder deflection dr (rad): None, a number, or `rudder(t, y) -> dr`.

    **Returns:** an array shaped like `y`.
    """
    if not isinstance(model, Model):
        raise ParameterError("model", "must be a remus_jax.Model (remus_jax.compile_model)", type(model).__name__)
    y = jnp.asarray(y)
    n = y.shape[-1] if y.ndim else 0
    if n not in (3, 6):
        raise ParameterError("y", "last axis must have 3 (u_r, v_r, r) or 6 (u_r, v_r, r, x, y, psi) components",
                             tuple(y.shape))
    comps = tuple(y[..., i] for i in range(n))
    return jnp.stack(rates_components(model, t, comps, as_current(current), rudder_angle(rudder, t, y)), axis=-1)


def vector_field(t, y, args):
    """`rates` as a diffrax vector field: `args = (model, current, rudder)`; `y` an
    array (n_state,) or a tuple of components (the structure-of-arrays form)."""
    model, current, rudder = args
    if isinstance(y, tuple):
        dr = None if rudder is None else rudder_angle(rudder, t, jnp.stack(y, axis=-1))
        return rates_components(model, t, y, current, dr)
    return rates(model, y, t, current, rudder)


def eq11(nu, c: Coefficients, thrust, dr=None):
    """Eq. 11: (u', v', r') of the relative state for reduced coefficients.

    **Arguments:** `nu` relative state(s) (u_r, v_r, r) (m/s, m/s, rad/s), shape (..., 3);
    `c` the `Coefficients` (`remus_jax.reduced_coefficients`); `thrust` T (N); `dr` the
    rudder deflection (rad; default None, no deflection).

    **Returns:** (u', v', r') (m/s^2, m/s^2, rad/s^2), a jax array shaped like `nu`.
    """
    nu = jnp.asarray(nu)
    _check_last_axis("nu", nu, 3)
    if not isinstance(c, Coefficients):
        raise ParameterError("c", "must be remus_jax.results.Coefficients (remus_jax.reduced_coefficients)", type(c).__name__)
    return jnp.stack(eq11_components(nu[..., 0], nu[..., 1], nu[..., 2], c, thrust, dr), axis=-1)


def _check_last_axis(field, y, n):
    if jnp.ndim(y) < 1 or jnp.shape(y)[-1] != n:
        raise ParameterError(field, f"last axis must have {n} components", tuple(jnp.shape(y)))


def _check_heading(psi, nu):
    """The heading(s) must broadcast against the states' leading axes."""
    try:
        jnp.broadcast_shapes(jnp.shape(psi), jnp.shape(nu)[:-1])
    except ValueError:
        raise ParameterError("psi", f"shape must broadcast with the states' leading axes {tuple(jnp.shape(nu)[:-1])}",
                             tuple(jnp.shape(psi))) from None


def kinematics(nu_r, psi, current: AbstractCurrent | None = None, t=None):
    """Eq. 16 with a current: the earth-frame rates from the relative state and heading.

    **Arguments:** `nu_r` relative state(s) (u_r, v_r, r), shape (..., 3); `psi` the
    heading(s) (rad), broadcasting against `nu_r`'s leading axes; `current` a current or
    None (calm water, default); `t` the time (s; matters only for a `CurrentPath`).

    **Returns:** (x', y', psi') (m/s, m/s, rad/s), a jax array of shape (..., 3).
    """
    nu_r = jnp.asarray(nu_r)
    _check_last_axis("nu_r", nu_r, 3)
    _check_heading(psi, nu_r)
    return jnp.stack(kinematics_components(nu_r[..., 0], nu_r[..., 1], nu_r[..., 2], psi, as_current(current), t),
                     axis=-1)


def body_current(psi, current: AbstractCurrent | None, t=None):
    """Body-frame current at heading `psi` (Eq. 8): Uc cos(beta_c - psi), Uc sin(beta_c - psi).

    **Arguments:** `psi` heading(s) (rad, any shape); `current` a current or None (calm
    water: zeros); `t` the time (s; for a `CurrentPath`).

    **Returns:** the pair `(u_c, v_c)` (m/s), jax arrays of `psi`'s shape (broadcast with
    a batch of currents).
    """
    return as_current(current).body(jnp.asarray(psi), t)


def ground_velocity(nu_r, psi, current: AbstractCurrent | None, t=None):
    """Ground-referenced body velocities (u, v, r) = nu_r + nu_c at heading `psi`.

    **Arguments:** `nu_r` relative velocities (u_r, v_r, r), shape (..., 3); `psi` the
    heading(s) (rad), broadcasting against `nu_r`'s leading axes; `current` a current or
    None; `t` the time (s; for a `CurrentPath`).

    **Returns:** (u, v, r) over ground (m/s, m/s, rad/s), a jax array shaped like `nu_r`.
    """
    nu_r = jnp.asarray(nu_r)
    _check_last_axis("nu_r", nu_r, 3)
    _check_heading(psi, nu_r)
    uc, vc = body_current(psi, current, t)
    return jnp.stack([nu_r[..., 0] + uc, nu_r[..., 1] + vc, nu_r[..., 2]], axis=-1)


def relative_velocity(nu, psi, current: AbstractCurrent | None, t=None):
    """Relative body velocities (u_r, v_r, r) = nu - nu_c at heading `psi` (the inverse of
    `ground_velocity`).

    **Arguments:** `nu` ground-referenced velocities (u, v, r), shape (..., 3); `psi`,
    `current`, `t` as for `ground_velocity`.

    **Returns:** (u_r, v_r, r) (m/s, m/s, rad/s), a jax array shaped like `nu`.
    """
    nu = jnp.asarray(nu)
    _check_last_axis("nu", nu, 3)
    _check_heading(psi, nu)
    uc, vc = body_current(psi, current, t)
    return jnp.stack([nu[..., 0] - uc, nu[..., 1] - vc, nu[..., 2]], axis=-1)

