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
import jax
import jax.numpy as jnp

from .._current import CalmWater, earth_velocity3
from .._integrate._field import fin_angle
from ._model import BLOCKS, Model6

__all__ = ["forces", "matrix_forces", "accelerations", "kinematics6", "rates6", "SixDofField", "COS_LIMIT",
           "N_STATES"]

#: The number of states of the 6-DOF model.
N_STATES = 12

#: |cos theta| below this (cos 89.9 deg) is the Euler singularity's neighbourhood: the
#: 6-DOF field stops a trajectory there (`SixDofField`; status `euler_singular`).
COS_LIMIT = float(jnp.cos(jnp.deg2rad(89.9)))


def _once(fn, *args) -> tuple:
    """`fn(*args)` (a tuple of arrays) computed once per evaluation of the field and kept
    in memory for every output that uses it. XLA fuses each of the field's outputs into a
    loop of its own and computes in each again what they share: the sines and cosines
    (its costliest part: about 40 evaluations of sin or cos in the compiled field instead
    of 6) and tau. A conditional is not fused into its users, so its results are computed
    once; both branches are `fn`, so its predicate (any runtime value) does not matter,
    and the values are `fn`'s.
    """
    key = jnp.ravel(jnp.asarray(args[0]))[0]
    return tuple(jax.lax.cond(key == key, fn, fn, *args))


def _sincos(*angles) -> tuple:
    """(sin a, cos a) of each of `angles`, in order."""
    return tuple(f(a) for a in angles for f in (jnp.sin, jnp.cos))


def _trig(*angles) -> tuple:
    """(sin, cos) of each of the Euler angles given ((phi, theta) or (phi, theta, psi)):
    what the hydrostatics and the kinematics share, computed once per evaluation of the
    field (`_once`)."""
    return _once(_sincos, *angles)


def forces(model: Model6, nu: tuple, phi, theta, dr=None, ds=None) -> tuple:
    """tau of S2 (docs/sixdof.md, "Equations of motion"), scalar form: (X, Y, Z, K, M, N)
    on the right of M nu' = tau.

    **Arguments:** `model` a `Model6`; `nu` the six body velocities relative to the water
    (u, v, w, p, q, r) (a tuple of scalars or arrays); `phi`, `theta` roll and pitch
    (rad); `dr`, `ds` the rudder and stern-plane angles (rad; None: 0).

    **Returns:** the tuple (X, Y, Z, K, M, N) (N, N m), shaped as the components.
    """
    return _forces(model, nu, _trig(phi, theta), dr, ds)


def _forces(c: Model6, nu: tuple, trig: tuple, dr, ds) -> tuple:
    """`forces` with the attitude's sines and cosines given (`_trig`): the one writing of
    tau, each product of two velocities formed once."""
    u, v, w, p, q, r = nu
    sphi, cphi, sth, cth = trig
    m, zg = c.m, c.zg
    mzg = m * zg
    vr, wq, pr, wp, ur, qr, uq, vp = v * r, w * q, p * r, w * p, u * r, q * r, u * q, v * p
    uw, pq, uv = u * w, p * q, u * v
    au, av, aw, ap, aq, ar = (jnp.abs(x) for x in nu)
    uu = u * au
    # S4: rigid-body Coriolis and centripetal terms (CG at (0, 0, zg))
    X = m * vr - m * wq - mzg * pr
    Y = m * wp - m * ur - mzg * qr
    Z = m * uq - m * vp + mzg * (p * p + q * q)
    K = -(c.Izz - c.Iyy) * qr + mzg * (ur - wp)
    Mm = -(c.Ixx - c.Izz) * pr + mzg * (vr - wq)
    N = -(c.Iyy - c.Ixx) * pq
    # S5: added-mass Coriolis and Munk terms, expanded
    X = X + c.a22 * vr + c.a26 * r * r - c.a33 * wq - c.a35 * q * q
    Y = Y + c.a33 * wp + c.a35 * pq - c.a11 * ur
    Z = Z + c.a11 * uq - c.a22 * vp - c.a26 * pr
    K = K + (c.a22 - c.a33) * v * w + (c.a26 + c.a35) * (w * r - v * q) + (c.a55 - c.a66) * qr
    Mm = Mm + (c.a33 - c.a11) * uw + c.a35 * uq + c.a26 * vp + (c.a66 - c.a44) * pr
    N = N - (c.a22 - c.a11) * uv - c.a26 * ur - c.a35 * wp + (c.a44 - c.a55) * pq
    # S6: hydrostatics (CB at the origin)
    wb = c.W - c.B
    cs = cth * sphi
    X = X - wb * sth
    Y = Y + wb * cs
    Z = Z + wb * (cth * cphi)
    K = K - zg * c.W * cs
    Mm = Mm - zg * c.W * sth
    # S7: hydrodynamic damping and lift (hydro-only totals, the fins' angle of attack included)
    ww, qq = w * aw, q * aq
    X = X + c.Xuu * uu
    Y = Y + c.Yvv * (v * av) + c.Yrr * (r * ar) + c.Yuv * uv + c.Yur * ur
    Z = Z + c.Zww * ww + c.Zqq * qq + c.Zuw * uw + c.Zuq * uq
    K = K + c.Kpp * (p * ap)
    Mm = Mm + c.Mww * ww + c.Mqq * qq + c.Muw * uw + c.Muq * uq
    N = N + c.Nvv * (v * av) + c.Nrr * (r * ar) + c.Nuv * uv + c.Nur * ur
    # S8: the fins' deflection (Yuudr = Gr, Nuudr = Gr xr, Zuuds = -Gs, Muuds = Gs xs)
    if dr is not None:
        fr = c.Gr * uu * dr
        Y = Y + fr
        N = N + c.xr * fr
    if ds is not None:
        fs = c.Gs * uu * ds
        Z = Z - fs
        Mm = Mm + c.xs * fs
    # S9: propulsion
    X = X + c.thrust
    K = K + c.K_prop
    return X, Y, Z, K, Mm, N


def accelerations(model: Model6, tau: tuple) -> tuple:
    """nu' = M^-1 tau (S2) on components: (u', v', w', p', q', r'), by the two 3x3 blocks
    of M^-1 (`remus_jax._sixdof._model.BLOCKS`: M couples (u, w, q) and (v, p, r) within
    each block only, for every vehicle the model accepts; the entries between the blocks
    are zero by construction, `compile_model6`).

    **Arguments:** `model` a `Model6`; `tau` the six components of `forces`.

    **Returns:** the tuple of the six accelerations (m/s^2, rad/s^2).
    """
    Mi = model.M_inv
    acc = [None] * 6
    for block in BLOCKS:
        for i in block:
            j, k, m = block
            acc[i] = Mi[..., i, j] * tau[j] + Mi[..., i, k] * tau[k] + Mi[..., i, m] * tau[m]
    return tuple(acc)


def kinematics6(nu: tuple, phi, theta, psi, current=None, t=None) -> tuple:
    """S10, S11 with the current S12: (x_N', y_E', z_D', phi', theta', psi') from the
    relative body velocities `nu` (u, v, w, p, q, r) and the Euler angles (rad).

    **Arguments:** `nu` the tuple of six components; `phi`, `theta`, `psi` the Euler angles
    (rad); `current` a `Current3D`, a horizontal current or None (calm water); `t` the time
    (s; unused by a steady current).

    **Returns:** the tuple of six rates (m/s, rad/s).
    """
    return _kinematics(nu, _trig(phi, theta, psi), current, t)


def _kinematics(nu: tuple, trig: tuple, current, t) -> tuple:
    """`kinematics6` with the Euler angles' sines and cosines given (`_trig` of phi, theta,
    psi): the rotation S10 written as Rz(psi) applied to the pitched and rolled velocity."""
    u, v, w, p, q, r = nu
    sphi, cphi, sth, cth, spsi, cpsi = trig
    cN, cE, cD = earth_velocity3(CalmWater() if current is None else current, t)
    # Ry(theta) Rx(phi) nu: its x component `along` and y component `side`, then Rz(psi)
    across = sphi * v + cphi * w
    along = cth * u + sth * across
    side = cphi * v - sphi * w
    xd = cpsi * along - spsi * side + cN
    yd = spsi * along + cpsi * side + cE
    zd = cth * across - sth * u + cD
    # S11: psi' = (sin phi q + cos phi r) / cos theta, phi' = p + sin theta psi'
    turn = sphi * q + cphi * r
    psid = turn / cth
    phid = p + sth * psid
    thd = cphi * q - sphi * r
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
    return _rates(model, t, y, _trig(y[9], y[10], y[11]), current, dr, ds)


def _rates(model: Model6, t, y: tuple, trig: tuple, current, dr, ds) -> tuple:
    """`rates6` with the Euler angles' sines and cosines given (`_trig` of phi, theta, psi);
    tau computed once (`_once`) for the six accelerations."""
    nu = tuple(y[:6])
    tau = _once(lambda *a: _forces(model, a[:6], a[6:10], a[10], a[11]), *nu, *trig[:4], dr, ds)
    return accelerations(model, tau) + _kinematics(nu, trig, current, t)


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
        trig = _trig(y[9], y[10], y[11])
        d = _rates(self.model, t, y, trig, self.current, fin_angle(self.rudder, t, y), fin_angle(self.planes, t, y))
        stopped = trig[3] < COS_LIMIT  # cos theta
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
