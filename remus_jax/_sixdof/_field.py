"""The 6-DOF vector field, written once (docs/sixdof.md, "Equations of motion"):
`forces` (tau of S2: S4 + S5 + S6 + S7 + S8 + S9, in scalar form), `accelerations`
(M^-1 tau), the kinematics S10, S11 with the current S12, and `rates6` on the 12
components. `matrix_forces` is a second writing of tau (matrices M, C_RB(nu), C_A(nu),
the damping matrix and the restoring vector) used only to test the first.

State (12 components, a tuple: each a scalar of one trajectory or an (n,) array of a
batch): (u, v, w, p, q, r, x_N, y_E, z_D, phi, theta, psi), the body velocities relative
to the water. The rudder angle dr and the stern-plane angle ds (rad) are inputs.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp

from .._current import CalmWater, earth_velocity3
from .._integrate._field import fin_angle
from ._model import Model6

__all__ = ["forces", "matrix_forces", "accelerations", "kinematics6", "rates6", "SixDofField", "COS_LIMIT",
           "N_STATES"]

#: The number of states of the 6-DOF model.
N_STATES = 12

#: |cos theta| below this (cos 89.9 deg) is the Euler singularity's neighbourhood: the
#: 6-DOF field stops a trajectory there (`SixDofField`; status `euler_singular`).
COS_LIMIT = float(jnp.cos(jnp.deg2rad(89.9)))


def _zero_if_none(x):
    return 0.0 if x is None else x


def forces(model: Model6, nu: tuple, phi, theta, dr=None, ds=None) -> tuple:
    """tau of S2 (docs/sixdof.md, "Equations of motion"), scalar form: (X, Y, Z, K, M, N)
    on the right of M nu' = tau.

    **Arguments:** `model` a `Model6`; `nu` the six body velocities relative to the water
    (u, v, w, p, q, r) (a tuple of scalars or arrays); `phi`, `theta` roll and pitch
    (rad); `dr`, `ds` the rudder and stern-plane angles (rad; None: 0).

    **Returns:** the tuple (X, Y, Z, K, M, N) (N, N m), shaped as the components.
    """
    c = model
    u, v, w, p, q, r = nu
    m, zg = c.m, c.zg
    mzg = m * zg
    # S4: rigid-body Coriolis and centripetal terms (CG at (0, 0, zg))
    X = m * v * r - m * w * q - mzg * p * r
    Y = m * w * p - m * u * r - mzg * q * r
    Z = m * u * q - m * v * p + mzg * (p * p + q * q)
    K = -(c.Izz - c.Iyy) * q * r + mzg * (u * r - w * p)
    Mm = -(c.Ixx - c.Izz) * r * p + mzg * (v * r - w * q)
    N = -(c.Iyy - c.Ixx) * p * q
    # S5: added-mass Coriolis and Munk terms, expanded
    X = X + c.a22 * v * r + c.a26 * r * r - c.a33 * w * q - c.a35 * q * q
    Y = Y + c.a33 * w * p + c.a35 * p * q - c.a11 * u * r
    Z = Z + c.a11 * u * q - c.a22 * v * p - c.a26 * r * p
    K = K + (c.a22 - c.a33) * v * w + (c.a26 + c.a35) * (w * r - v * q) + (c.a55 - c.a66) * q * r
    Mm = Mm + (c.a33 - c.a11) * u * w + c.a35 * u * q + c.a26 * v * p + (c.a66 - c.a44) * r * p
    N = N - (c.a22 - c.a11) * u * v - c.a26 * u * r - c.a35 * w * p + (c.a44 - c.a55) * p * q
    # S6: hydrostatics (CB at the origin)
    sth, cth, sphi, cphi = jnp.sin(theta), jnp.cos(theta), jnp.sin(phi), jnp.cos(phi)
    wb = c.W - c.B
    X = X - wb * sth
    Y = Y + wb * cth * sphi
    Z = Z + wb * cth * cphi
    K = K - zg * c.W * cth * sphi
    Mm = Mm - zg * c.W * sth
    # S7: hydrodynamic damping and lift (hydro-only totals, the fins' angle of attack included)
    X = X + c.Xuu * u * jnp.abs(u)
    Y = Y + c.Yvv * v * jnp.abs(v) + c.Yrr * r * jnp.abs(r) + c.Yuv * u * v + c.Yur * u * r
    Z = Z + c.Zww * w * jnp.abs(w) + c.Zqq * q * jnp.abs(q) + c.Zuw * u * w + c.Zuq * u * q
    K = K + c.Kpp * p * jnp.abs(p)
    Mm = Mm + c.Mww * w * jnp.abs(w) + c.Mqq * q * jnp.abs(q) + c.Muw * u * w + c.Muq * u * q
    N = N + c.Nvv * v * jnp.abs(v) + c.Nrr * r * jnp.abs(r) + c.Nuv * u * v + c.Nur * u * r
    # S8: the fins' deflection (Yuudr = Gr, Nuudr = Gr xr, Zuuds = -Gs, Muuds = Gs xs)
    uu = u * jnp.abs(u)
    fr = c.Gr * uu * _zero_if_none(dr)
    fs = c.Gs * uu * _zero_if_none(ds)
    Y = Y + fr
    N = N + c.xr * fr
    Z = Z - fs
    Mm = Mm + c.xs * fs
    # S9: propulsion
    X = X + c.thrust
    K = K + c.K_prop
    return X, Y, Z, K, Mm, N


def accelerations(model: Model6, tau: tuple) -> tuple:
    """nu' = M^-1 tau (S2) on components: (u', v', w', p', q', r').

    **Arguments:** `model` a `Model6`; `tau` the six components of `forces`.

    **Returns:** the tuple of the six accelerations (m/s^2, rad/s^2).
    """
    Mi = model.M_inv
    return tuple(sum(Mi[..., i, j] * tau[j] for j in range(6)) for i in range(6))


def kinematics6(nu: tuple, phi, theta, psi, current=None, t=None) -> tuple:
    """S10, S11 with the current S12: (x_N', y_E', z_D', phi', theta', psi') from the
    relative body velocities `nu` (u, v, w, p, q, r) and the Euler angles (rad).

    **Arguments:** `nu` the tuple of six components; `phi`, `theta`, `psi` the Euler angles
    (rad); `current` a `Current3D`, a horizontal current or None (calm water); `t` the time
    (s; unused by a steady current).

    **Returns:** the tuple of six rates (m/s, rad/s).
    """
    u, v, w, p, q, r = nu
    cN, cE, cD = earth_velocity3(CalmWater() if current is None else current, t)
    sphi, cphi = jnp.sin(phi), jnp.cos(phi)
    sth, cth = jnp.sin(theta), jnp.cos(theta)
    spsi, cpsi = jnp.sin(psi), jnp.cos(psi)
    xd = cpsi * cth * u + (cpsi * sth * sphi - spsi * cphi) * v + (spsi * sphi + cpsi * cphi * sth) * w + cN
    yd = spsi * cth * u + (cpsi * cphi + sphi * sth * spsi) * v + (sth * spsi * cphi - cpsi * sphi) * w + cE
    zd = -sth * u + cth * sphi * v + cth * cphi * w + cD
    tth = sth / cth
    phid = p + sphi * tth * q + cphi * tth * r
    thd = cphi * q - sphi * r
    psid = (sphi * q + cphi * r) / cth
    return xd, yd, zd, phid, thd, psid


def rates6(model: Model6, t, y: tuple, current=None, dr=None, ds=None) -> tuple:
    """The 6-DOF vector field (docs/sixdof.md, "Equations of motion"): the time
    derivative of the 12 components `y`.

    **Arguments:** `model` a `Model6`; `t` the time (s); `y` the tuple of 12 components
    (u, v, w, p, q, r, x_N, y_E, z_D, phi, theta, psi), velocities relative to the water;
    `current` a `Current3D`, a horizontal `Current` or None (calm water; only the
    kinematics feel it, S12); `dr`, `ds` the rudder and stern-plane angles (rad; None: 0).

    **Returns:** the tuple of the 12 rates.
    """
    nu = tuple(y[:6])
    phi, theta, psi = y[9], y[10], y[11]
    acc = accelerations(model, forces(model, nu, phi, theta, dr, ds))
    return acc + kinematics6(nu, phi, theta, psi, current, t)


class SixDofField(eqx.Module):
    """The 6-DOF vector field as a field of the integration methods
    (`AbstractBatchMethod.solve`), as `ModelField` is the horizontal model's: callable as
    `field(t, y, args)` on a tuple of 12 components (`args` unused), elementwise over one
    trajectory's scalars or a batch's (n,) arrays.

    **Arguments** (its fields): `model` a `Model6`; `current` a `Current3D`, a horizontal
    current or `CalmWater` (default); `rudder`, `planes` the rudder and stern-plane
    angles (rad): None (zero), a number, or a function `(t, y) -> angle` of one
    trajectory's time and (12,) state (which must keep within the fins' maximum
    deflection itself).

    Near the Euler singularity (|cos theta| < `COS_LIMIT`, theta within 0.1 deg of +-90
    deg) the field is zero: the trajectory stops there, and the integration reports
    `Status.euler_singular` (docs/sixdof.md, "The Euler singularity").
    """

    model: Model6
    current: Any = eqx.field(default_factory=CalmWater)
    rudder: Any = None
    planes: Any = None

    def __call__(self, t, y: tuple, args=None) -> tuple:
        d = rates6(self.model, t, y, self.current, fin_angle(self.rudder, t, y), fin_angle(self.planes, t, y))
        stopped = jnp.cos(y[10]) < COS_LIMIT
        return tuple(jnp.where(stopped, 0.0, x) for x in d)


def _skew(a):
    """S(a), the matrix of the cross product a x (.) of a 3-vector (components on the last axis)."""
    x, y, z = a[..., 0], a[..., 1], a[..., 2]
    o = jnp.zeros_like(x)
    return jnp.stack([jnp.stack([o, -z, y], -1), jnp.stack([z, o, -x], -1), jnp.stack([-y, x, o], -1)], -2)


def matrix_forces(model: Model6, nu, phi, theta, dr=0.0, ds=0.0):
    """tau of S2 written a second way, with matrices (for the tests of `forces`):
    tau = D(nu) nu + B(u) (dr, ds) + tau_prop + g(phi, theta) - C_RB(nu) nu - C_A(nu) nu,
    C_RB = [[m S(w), -m S(w) S(r_g)], [m S(r_g) S(w), -S(I w)]] and
    C_A = [[0, -S(A11 v + A12 w)], [-S(A11 v + A12 w), -S(A21 v + A22 w)]] from the
    added-mass blocks of M, the restoring vector from the gravity and buoyancy vectors.

    **Arguments:** `model` a single `Model6`; `nu` (6,) relative body velocities; `phi`,
    `theta` (rad); `dr`, `ds` the fin angles (rad).

    **Returns:** tau (6,), a jax array.
    """
    c = model
    nu = jnp.asarray(nu)
    lin, ang = nu[:3], nu[3:]
    rg = jnp.stack([0.0 * c.zg, 0.0 * c.zg, c.zg])
    inertia = jnp.diag(jnp.stack([c.Ixx, c.Iyy, c.Izz]))
    S_w = _skew(ang)
    C_rb = jnp.block([[c.m * S_w, -c.m * S_w @ _skew(rg)], [c.m * _skew(rg) @ S_w, -_skew(inertia @ ang)]])
    m_rb = jnp.block([[c.m * jnp.eye(3), -c.m * _skew(rg)], [c.m * _skew(rg), inertia]])
    m_a = c.M - m_rb
    a_lin = m_a[:3, :3] @ lin + m_a[:3, 3:] @ ang
    a_ang = m_a[3:, :3] @ lin + m_a[3:, 3:] @ ang
    z3 = jnp.zeros((3, 3))
    C_a = jnp.block([[z3, -_skew(a_lin)], [-_skew(a_lin), -_skew(a_ang)]])
    u, v, w, p, q, r = (nu[i] for i in range(6))
    D = jnp.array([
        [c.Xuu * jnp.abs(u), 0, 0, 0, 0, 0],
        [0, c.Yvv * jnp.abs(v) + c.Yuv * u, 0, 0, 0, c.Yrr * jnp.abs(r) + c.Yur * u],
        [0, 0, c.Zww * jnp.abs(w) + c.Zuw * u, 0, c.Zqq * jnp.abs(q) + c.Zuq * u, 0],
        [0, 0, 0, c.Kpp * jnp.abs(p), 0, 0],
        [0, 0, c.Mww * jnp.abs(w) + c.Muw * u, 0, c.Mqq * jnp.abs(q) + c.Muq * u, 0],
        [0, c.Nvv * jnp.abs(v) + c.Nuv * u, 0, 0, 0, c.Nrr * jnp.abs(r) + c.Nur * u],
    ])
    fins = jnp.array([[0, 0], [c.Gr, 0], [0, -c.Gs], [0, 0], [0, c.Gs * c.xs], [c.Gr * c.xr, 0]])
    down = jnp.stack([-jnp.sin(theta), jnp.cos(theta) * jnp.sin(phi), jnp.cos(theta) * jnp.cos(phi)])
    f_g, f_b = c.W * down, -c.B * down
    g = jnp.concatenate([f_g + f_b, jnp.cross(rg, f_g)])
    prop = jnp.stack([c.thrust, 0.0 * c.thrust, 0.0 * c.thrust, c.K_prop, 0.0 * c.thrust, 0.0 * c.thrust])
    return (D @ nu + fins @ jnp.stack([jnp.asarray(dr, float), jnp.asarray(ds, float)]) * u * jnp.abs(u) + prop + g
            - C_rb @ nu - C_a @ nu)
