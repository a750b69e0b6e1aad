"""Linear tails: a trajectory that comes within a proven radius of a stable equilibrium
is finished in closed form by the linearisation there (docs/portraits.md).

The attractors and their radii are computed once per model (`linear_tails`); the lanes
integrator checks, after each accepted step, whether a trajectory is inside a ball, and
finishes it with `linear_tail`.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._fields import rates
from .._validate import check_tolerances
from .._model import Model

__all__ = ["LinearTails", "linear_tails", "tails_of", "linear_tail", "ball", "TAIL_FRACTION"]


class LinearTails(eqx.Module):
    """The stable equilibria of the relative dynamics as attractors for `simulate_final`'s
    linear tails (build with `linear_tails`). Leading axis: attractors.

    `state` (K, 3) the equilibria. A trajectory is finished by the linearisation once it
    is within `radius(t1 - t) = min(radius, radius0 exp(decay (t1 - t) / 2))` (2-norm,
    m/s and rad/s) of one of them, t1 - t being the time left. `eigenvalues` (K, 3),
    `eigenvectors` (K, 3, 3) and their `inverse` (K, 3, 3): of the Jacobian there
    (complex); `decay` (K,) = -max Re(eigenvalues). `path_radius` (K,): for a full state
    (position and heading too, `path_tail`), the radius within which the rest of the
    path is its closed form to within the error budget over `horizon` (inf where not
    computed).
    """

    state: Any
    radius: Any
    radius0: Any
    decay: Any
    eigenvalues: Any
    eigenvectors: Any
    inverse: Any
    path_radius: Any = None

    def ball(self, time_left):
        """The radius (K,) for `time_left` (s) to go."""
        return np.asarray(ball(jnp.asarray(self.radius), jnp.asarray(self.radius0), jnp.asarray(self.decay),
                                jnp.asarray(time_left, dtype=jnp.result_type(float))))

    def astuple(self, dtype):
        """The arrays the lanes integrator takes: (state, radius, radius0, decay,
        path_radius, eigenvalues, eigenvectors, inverse)."""
        cdtype = jnp.complex64 if jnp.dtype(dtype) == jnp.float32 else jnp.complex128
        path = np.full(np.shape(self.radius), np.inf) if self.path_radius is None else self.path_radius
        real = [jnp.asarray(x, dtype) for x in (self.state, self.radius, self.radius0, self.decay, path)]
        return tuple(real) + tuple(jnp.asarray(x, cdtype) for x in (self.eigenvalues, self.eigenvectors, self.inverse))


def ball(rho_max, rho0, decay, time_left):
    """The tail's radius with `time_left` to go: min(rho_max, rho0 exp(decay time_left / 2))."""
    return jnp.minimum(rho_max, rho0 * jnp.exp(0.5 * decay * time_left))


#: The linear tail's error budget, as a fraction of the smallest component of the error
#: scale atol + rtol |y*| at the equilibrium.
TAIL_FRACTION = 0.01

#: How much the nonlinearity may slow the decay inside the ball (a fraction of sigma).
_SLOWING = 0.1

# The eight sign patterns: the Hessian of Eq. 11 is constant where u, v, r keep their signs.
_SIGNS = np.array([[a, b, c] for a in (1.0, -1.0) for b in (1.0, -1.0) for c in (1.0, -1.0)])


@jax.jit
def _derivatives(points, model):
    """Jacobians and Hessians of Eq. 11 at each of `points` (m, 3)."""

    def field(y):
        return rates(model, y)

    return jax.vmap(lambda y: (jax.jacfwd(field)(y), jax.hessian(field)(y)))(points)


def linear_tails(vehicle, thrust, equilibria, *, rtol: float, atol: float,
                 fraction: float = TAIL_FRACTION) -> LinearTails | None:
    """Attractors for linear tails: every stable equilibrium of `equilibria` (from
    `remus_jax.find_equilibria`) with the ball inside which the rest of a trajectory is
    its linearisation's to within `fraction` of the error scale `atol + rtol |y*|`
    (smallest component) at the end of the horizon.

    **Arguments:**

    - `vehicle`, `thrust`: the model; `equilibria`: from `remus_jax.find_equilibria`.
    - `rtol`, `atol`: the tolerances of the integration the tails finish.
    - `fraction`: the tails' share of the error scale (default 1 %).

    **Returns:** a `LinearTails`, or None when no equilibrium is a usable attractor.

    The bound. Write y = y* + delta, delta' = J delta + g(delta). Eq. 11 is quadratic
    wherever u, v and r keep their signs, so there g(delta) is exactly the quadratic form
    of its (constant) Hessians: |g(delta)| <= C |delta|^2 with C = sqrt(sum_i |H_i|^2) / 2,
    H_i taken in each of the eight sign patterns around y* (which covers the kinks of the
    |v| v and |r| r terms at an x0 attractor, where v = r = 0), as long as the ball does
    not reach a plane where a non-zero component of y* changes sign. With |exp(J t)| <=
    kappa exp(-a t) (kappa the condition number of the eigenvectors, a = -max Re lambda
    > 0), a state with |delta| <= rho decays at a rate of at least (1 - 0.1) a when
    kappa^2 C rho <= 0.1 a, and the variation-of-constants formula bounds the gap between
    the true and the linearised trajectory, a time tau later, by
    kappa^3 C rho^2 exp(-a tau) / ((1 - 0.2) a). So a trajectory with tau left to go
    is finished inside

        rho(tau) = min(rho_max, rho_0 exp(a tau / 2)),
        rho_0 = sqrt(fraction * scale * a / (2 kappa^3 C)),
        rho_max = min(0.1 a / (kappa^2 C), d / (2 kappa)),

    d the distance from y* to the nearest such sign-change plane; the factor 2 in rho_0
    covers the 1 / (1 - 0.2). Equilibria that are not stable or whose eigenvectors are
    degenerate are left out. Returns None when none is left.
    """
    from .._model import compile_checked
    from .._validate import check_single

    check_single(vehicle, "linear_tails")
    return tails_of(compile_checked(vehicle, thrust), equilibria, rtol=rtol, atol=atol, fraction=fraction)


def tails_of(model: Model, equilibria, *, rtol: float, atol: float, fraction: float = TAIL_FRACTION,
             horizon: float | None = None):
    """`linear_tails` for a compiled single model; with `horizon` (s) also the path radius
    (see `path_tail`)."""
    check_tolerances(rtol, atol)
    if not (np.isfinite(fraction) and 0 < fraction <= 1):
        raise ParameterError("fraction", "must be in (0, 1]", fraction)
    equilibria = tuple(equilibria)
    # An equilibrium is what remus_jax.find_equilibria returns, read by its `state` (u, v, r)
    # (this layer does not import the equilibria module above it).
    if not all(np.shape(getattr(e, "state", None)) == (3,) for e in equilibria):
        raise ParameterError("equilibria", "must be Equilibrium objects (remus_jax.find_equilibria)")
    U0 = float(model.U0)
    rows = []
    for e in equilibria:
        y = np.asarray(e.state, dtype=float)
        probes = np.concatenate([y[None], y + 1e-9 * U0 * _SIGNS])
        J, H = _derivatives(jnp.asarray(probes), model)
        J, H = np.asarray(J)[0], np.asarray(H)[1:]  # H: (pattern, i, j, k)
        lam, V = np.linalg.eig(J)
        a = -float(np.max(lam.real))
        if not a > 0:
            continue
        V = V / np.linalg.norm(V, axis=0)
        kappa = float(np.linalg.cond(V))
        if not (np.isfinite(kappa) and kappa < 1e8):
            continue
        C = 0.5 * np.sqrt(np.sum(np.max(np.linalg.norm(H, ord=2, axis=(2, 3)), axis=0) ** 2))
        if not (np.isfinite(C) and C > 0):
            continue
        nonzero = np.abs(y)[np.abs(y) > 1e-12 * U0]
        d = float(np.min(nonzero)) if nonzero.size else np.inf
        scale = float(np.min(atol + rtol * np.abs(y)))
        rho0 = np.sqrt(fraction * scale * a / (2.0 * kappa**3 * C))
        rho_max = min(_SLOWING * a / (kappa**2 * C), d / (2.0 * kappa))
        path = np.inf
        if horizon is not None:
            # The path's budget: `fraction` of the position error scale atol + rtol L. Its
            # first-order closed form (path_tail) leaves out, from a start within rho,
            # (i) second-order terms of the heading's decaying part eta and of delta, at
            # most (kappa rho)^2 (|w*| / (2 a^2) + 1 / a) / (2 a) over all time (|eta(t)|
            # <= kappa rho exp(-a t) / a, |delta(t)| <= kappa rho exp(-a t)), and (ii) the
            # linear tail's own gap integrated: a heading error of at most
            # kappa^3 C rho^2 / (0.8 a^2), which moves the position by |w*| times it over the
            # horizon, and the gap itself, kappa^3 C rho^2 / (0.8 a^2) again.
            w = float(np.hypot(y[0], y[1]))
            per_rho2 = (kappa**2 * (w / (2 * a**2) + 1 / a) / (2 * a)
                        + kappa**3 * C / (0.8 * a**2) * (1.0 + w * float(horizon)))
            path = min(float(np.sqrt(fraction * (atol + rtol * float(model.length)) / per_rho2)), rho_max)
        rows.append((y, rho_max, min(rho0, rho_max), a, lam, V, np.linalg.inv(V), path))
    if not rows:
        return None
    return LinearTails(*(np.stack([r[i] for r in rows]) for i in range(8)))


def linear_tail(tails, which, y, tau):
    """y* + V exp(Lambda tau) V^-1 (y - y*), per lane, for the attractor `which`."""
    centre, _, _, _, _, lam, vec, vinv = tails
    k = jnp.maximum(which, 0)
    delta = (y - centre[k]).astype(vec.dtype)
    modal = jnp.einsum("nij,nj->ni", vinv[k], delta) * jnp.exp(lam[k] * tau[:, None].astype(lam.dtype))
    return centre[k] + jnp.real(jnp.einsum("nij,nj->ni", vec[k], modal)).astype(y.dtype)


def _integral_exp(a, tau):
    """(exp(a tau) - 1) / a, the integral of exp(a s) over [0, tau], stable as a -> 0."""
    x = a * tau
    small = jnp.abs(x) < 1e-6
    safe = jnp.where(small, 1.0, x)
    return tau * jnp.where(small, 1.0 + x / 2 + x * x / 6, (jnp.exp(safe) - 1.0) / safe)


def path_tail(tails, which, y, t_settled, times, current):
    """The full state at `times` (n, m) (each >= its lane's `t_settled`), in closed form,
    for trajectories inside an attractor's path radius at `t_settled` with full state `y`
    (n, 6) = (u_r, v_r, r, x, y, psi).

    With delta = y_rel - y* = V exp(Lambda tau) c (c = V^-1 delta(0)), the heading is
    psi = psi_s + r* tau + psi_inf + eta(tau), eta = sum_j d_j exp(lambda_j tau),
    d_j = V[2, j] c_j / lambda_j, psi_inf = -sum_j d_j (exact for the linear tail), and
    the position z = x + i y moves by z' = w e^{i psi} + c(t), w = u_r + i v_r, of which
    the first order in (delta, eta) is integrated exactly:
    z = z_s + e^{i (psi_s + psi_inf)} [w* E(i r*) + sum_j (V[0, j] + i V[1, j]) c_j
    E(lambda_j + i r*) + i w* sum_j d_j E(lambda_j + i r*)] + the water's displacement,
    E(a) = (exp(a tau) - 1)/a. The rest is second order (the path radius of
    `tails_of` bounds it).

    **Returns:** `(rel (n, m, 3), x (n, m), y (n, m), psi (n, m))`.
    """
    centre, _, _, _, _, lam, vec, vinv = tails
    k = jnp.maximum(which, 0)
    lam_k, vec_k, ystar = lam[k], vec[k], centre[k]  # (n, 3), (n, 3, 3), (n, 3)
    cdt = lam.dtype
    c = jnp.einsum("nij,nj->ni", vinv[k], (y[:, :3] - ystar).astype(cdt))  # (n, 3)
    tau = (times - t_settled[:, None]).astype(y.dtype)  # (n, m)
    taus = tau.astype(cdt)[..., None]  # (n, m, 1)
    # Four complex exponentials per save time: exp(lambda_j tau) and exp(i r* tau); the
    # integrals E(a) = (exp(a tau) - 1)/a are formed from them (E(0) = tau).
    growth = jnp.exp(lam_k[:, None, :] * taus)  # (n, m, 3)
    rstar = ystar[:, 2]
    turn = jnp.exp((1j * rstar).astype(cdt)[:, None] * tau)  # (n, m)
    modes = c[:, None, :] * growth
    rel = ystar[:, None, :] + jnp.real(jnp.einsum("nij,nmj->nmi", vec_k, modes)).astype(y.dtype)
    d = vec_k[:, 2, :] * c / lam_k  # (n, 3)
    psi_inf = -jnp.real(jnp.sum(d, axis=-1))  # (n,)
    eta = jnp.real(jnp.sum(d[:, None, :] * growth, axis=-1))
    psi = y[:, 5:6] + rstar[:, None] * tau + psi_inf[:, None] + eta
    wstar = (ystar[:, 0] + 1j * ystar[:, 1]).astype(cdt)  # (n,)
    ir = (1j * rstar).astype(cdt)[:, None]  # (n, 1)
    straight = jnp.abs(rstar)[:, None] * jnp.abs(tau) < 1e-6
    e0 = jnp.where(straight, tau.astype(cdt) * (1.0 + 0.5 * ir * tau), (turn - 1.0) / jnp.where(straight, 1.0, ir))
    ej = (growth * turn[..., None] - 1.0) / (lam_k[:, None, :] + ir[..., None])  # lambda_j + i r* != 0: Re < 0
    dw = (vec_k[:, 0, :] + 1j * vec_k[:, 1, :]) * c  # (n, 3)
    inner = wstar[:, None] * e0 + jnp.sum((dw + 1j * wstar[:, None] * d)[:, None, :] * ej, axis=-1)
    z = jnp.exp(1j * (y[:, 5] + psi_inf).astype(cdt))[:, None] * inner
    wx, wy = current.displacement(t_settled[:, None], times)
    x = y[:, 3:4] + jnp.real(z).astype(y.dtype) + wx
    yy = y[:, 4:5] + jnp.imag(z).astype(y.dtype) + wy
    return rel, x, yy, psi
