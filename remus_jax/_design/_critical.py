"""Critical rudder scales, stability maps and eigenvalue gradients: the design measure as a
function of the rudder. (Fig. 14, the equilibria against a rudder scale, is
`remus_jax.bifurcation_diagram`, by continuation.)

The design variables are the scales on the nominal rudder area Sfin and arm xfin
(`remus_jax.scale_rudder`); the hull's share of the coefficients is kept.
"""


import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .. import _aot
from .._validate import check_bounds_pair, check_count, check_single
from .._errors import ParameterError
from .._stability import stability_criteria, sway_yaw_eigenvalues, vehicle_margin
from .._vehicle import Vehicle, scaled_rudder

__all__ = ["eigenvalue_gradients", "critical_scale", "stability_map"]


def eigenvalue_gradients(vehicle: Vehicle, thrust):
    """d lambda / d(Sfin, xfin) of the two sway-yaw eigenvalues at x0, by JAX autodiff.

    Defined where the eigenvalues are distinct; where they meet use
    `margin_constraints`, which stays smooth.

    **Arguments:** `vehicle` a single vehicle (its rudder is where the derivative is
    taken); `thrust` T (N, > 0).

    **Returns:** a complex jax array of shape (2, 2): row i is eigenvalue i (ordered as
    `remus_jax._stability.sway_yaw_eigenvalues`), columns are d/d area (1/(s m^2)) and d/d arm
    (1/(s m)).
    """
    check_single(vehicle, "eigenvalue_gradients")

    def eig(p):
        v = eqx.tree_at(lambda v: (v.rudder.area, v.rudder.arm), vehicle, (p[0], p[1]))
        return sway_yaw_eigenvalues(v, thrust)

    p = jnp.stack([vehicle.rudder.area, vehicle.rudder.arm])
    return jax.jacfwd(eig, holomorphic=False)(p)


# --------------------------------------------------------------------------------------
# Critical factors and sweeps


_WHICH = ("arm", "area")  # the codes of `which` in the one compiled program of both


def _scaled(vehicle, code, k, scale=scaled_rudder):
    """The vehicle with the arm (code 0) or the area (code 1) of its rudders (or of the fin
    pair `scale` scales: `scale(vehicle, area_scale, arm_scale)`) scaled by k; `code` traced,
    so both scales are one program (the other factor is 1, exactly as if not given)."""
    return scale(vehicle, area_scale=jnp.where(code == 1, k, 1.0), arm_scale=jnp.where(code == 0, k, 1.0))


def _check_which(which):
    if which not in _WHICH:
        raise ParameterError("which", 'must be "arm" or "area"', which)


def nearest_crossing(f, ks, centre=1.0):
    """The sign change of the scalar function `f` on the grid `ks` nearest to `centre`, and
    the crossing in it by bisection (traced: one compiled program). Returns (found, exact,
    the grid point of the bracket, the bisection's root, its success); a NaN value of `f`
    brackets nothing."""
    d = jax.vmap(f)(ks)
    change = jnp.sign(d[:-1]) * jnp.sign(d[1:]) <= 0
    i = jnp.argmin(jnp.where(change, jnp.abs(ks[:-1] - centre), jnp.inf))  # the first of the nearest, as np.argmin
    found, exact = jnp.any(change), d[i] == 0.0
    lower, upper = ks[i], ks[i + 1]

    def bisect(_):
        # The bracket's orientation decided here, as optimistix's flip="detect" decides it, and
        # the function turned to rise across it: Bisection(flip=False) then takes the same
        # steps, without "detect"'s bracket check, an eqx.error_if host callback that keeps the
        # program out of JAX's persistent cache (compiled again in every process).
        falls = f(lower) > f(upper)
        solver = optx.Bisection(rtol=1e-14, atol=1e-14, flip=False)
        sol = optx.root_find(lambda k, _: jnp.where(falls, -f(k), f(k)), solver, (lower + upper) / 2,
                             options=dict(lower=lower, upper=upper), max_steps=200, throw=False)
        return sol.value, sol.result == optx.RESULTS.successful

    # Bisection needs a bracket: it runs only where there is one (and no grid point is the root).
    k, ok = jax.lax.cond(found & ~exact, bisect, lambda _: (lower, jnp.asarray(True)), None)
    return found, exact, lower, k, ok


@eqx.filter_jit
def _critical(vehicle, code, ks):
    """G J - H I on the grid `ks`, the sign change nearest to the scale 1 and the crossing
    in it by bisection (`nearest_crossing`): one compiled program for either scale (`code`
    traced). Returns (found, exact, the grid point of the bracket, the bisection's root, its
    success)."""

    def det(k):
        return stability_criteria(_scaled(vehicle, code, k)).GJ_minus_HI

    return nearest_crossing(det, ks)


def critical_scale(vehicle: Vehicle, which: str = "arm", *, bounds=(0.05, 8.0), n_grid: int = 2001):
    """The rudder scale at which G J - H I crosses zero (the pitchfork of Fig. 14).

    `which` is "arm" (the paper's kappa on xfin) or "area" (on Sfin). The crossing nearest
    to the nominal scale 1 within `bounds` is bracketed on a vmapped grid of `n_grid`
    factors and located by bisection (`optimistix.Bisection`, tolerances 1e-14; within
    1e-10 of scipy's root of the numpy model in tests/test_design.py), both in one
    compiled program, the same for either scale.
    At the returned scale the trace G + J is negative for the REMUS presets, so it is the
    straight-line stability boundary (check with `remus_jax.stability_criteria`).

    **Arguments:** `vehicle` a single vehicle; `which` "arm" or "area"; `bounds` the
    (lower, upper) scales searched; `n_grid` the bracketing grid's size (>= 3).

    **Returns:** the critical scale (a float), or None when G J - H I does not change sign
    within `bounds`.
    """
    check_single(vehicle, "critical_scale")
    _check_which(which)
    lo, hi = check_bounds_pair("bounds", bounds)
    ks = np.linspace(lo, hi, check_count("n_grid", n_grid, 3)).astype(jnp.result_type(float))
    found, exact, at, k, ok = _aot.call("critical", _critical, vehicle, np.int32(_WHICH.index(which)), ks)
    if not bool(found):
        return None
    if bool(exact):
        return float(at)
    if not bool(ok):
        return None
    return float(k)


@eqx.filter_jit
def _map(vehicle, A, K):
    return jax.vmap(lambda a, k: vehicle_margin(scaled_rudder(vehicle, area_scale=a, arm_scale=k)))(A, K)


def stability_map(vehicle: Vehicle, area_scales, arm_scales) -> np.ndarray:
    """The margin (`stability_margin`) on a grid of rudder scales, in one vmapped call.

    **Arguments:** `vehicle` a single vehicle; `area_scales` (na,) factors on Sfin (>= 0)
    and `arm_scales` (nk,) factors on xfin, 1-D with at least 2 finite values each.

    **Returns:** a numpy array of shape (nk, na) (rows: arm scales), the margin
    -max Re(lambda) L / U0 at each (area, arm) pair; > 0 is straight-line stable.
    """
    check_single(vehicle, "stability_map")
    a = np.asarray(area_scales, dtype=float)
    k = np.asarray(arm_scales, dtype=float)
    if a.ndim != 1 or k.ndim != 1 or a.size < 2 or k.size < 2:
        raise ParameterError("area_scales, arm_scales", "must be 1-D with at least 2 values each")
    if np.any(a < 0) or not (np.all(np.isfinite(a)) and np.all(np.isfinite(k))):
        raise ParameterError("area_scales, arm_scales", "must be finite, area scales >= 0")
    A, K = np.meshgrid(a, k)
    dtype = jnp.result_type(float)
    out = _map(vehicle, jnp.asarray(A.ravel(), dtype=dtype), jnp.asarray(K.ravel(), dtype=dtype))
    return np.asarray(out).reshape(K.shape)
