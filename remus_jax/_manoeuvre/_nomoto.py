"""The first-order Nomoto model of the yaw response: from the linearisation at x0, and
fitted to a simulated zig-zag (docs/manoeuvres.md, "The Nomoto model")."""


from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _aot
from .._errors import ParameterError
from .._fields import rates
from .._validate import check_count, check_vehicle
from .._model import Model, compile_checked
from .._results import Result, result_field
from .._vehicle import Vehicle
from ._history import _padded_pieces, check_single_test, history_samples
from ._setup import _single
from ._zigzag import ZigZagTest

__all__ = ["NomotoModel", "nomoto", "fit_nomoto", "fit_first_order"]


class NomotoModel(Result):
    """The first-order Nomoto model of the yaw response, T r' + r = K dr (docs/manoeuvres.md,
    "The Nomoto model"), as `nomoto` and `fit_nomoto` return it.

    `source` says where it comes from ("linearisation", or "zig-zag 10/10 fit", say);
    `K` (1/s: steady yaw rate per rad of rudder) and `T` (s; negative for a vehicle
    without straight-line stability). From the linearisation (`nomoto`) also the
    second-order model's `T1`, `T2` (complex for a complex pair of sway-yaw
    eigenvalues; T1 T2 = 1/det, T1 + T2 = -trace/det) and `T3` (its zero), with
    T = T1 + T2 - T3; from a fit (`fit_nomoto`) the `rms_residual` of r' (rad/s^2), the
    `r_squared` (the fraction of the variance of r' the model explains: near 1 where the
    first-order model describes the response) and the number of samples. Sign
    convention of the package: positive dr turns to port, so
    K < 0 for a stable vehicle with stern rudders (and K > 0 on the unstable branch
    through x0 of an unstable one). The fields a source does not give are None;
    `to_dict()` gives those it does (a complex time constant as [real, imag];
    `remus_jax._results.Result`). An equinox Module (`source` and `samples` static), so
    `jax.jit` and `jax.vmap` of `nomoto` return one.
    """

    _SHAPE_FIELD: ClassVar[str] = "K"

    K: Any
    T: Any
    source: str = eqx.field(static=True)
    T1: Any = result_field(optional=True, default=None)
    T2: Any = result_field(optional=True, default=None)
    T3: Any = result_field(optional=True, default=None)
    rms_residual: Any = result_field(optional=True, default=None)
    r_squared: Any = result_field(optional=True, default=None)
    samples: Any = result_field(optional=True, default=None, static=True)


@eqx.filter_jit
def _nomoto_terms(model: Model):
    """(K, T, T1, T2, T3, det A, a21 b1 - a11 b2) of the linearisation at x0, in jnp
    (differentiable; see `nomoto`), one compiled program."""
    c, U0 = model.coefficients, model.U0
    a11, a12, a21, a22 = U0 * c.G, U0 * c.H, U0 * c.I, U0 * c.J
    b1, b2 = U0**2 * c.P, U0**2 * c.Q
    tr, det = a11 + a22, a11 * a22 - a12 * a21
    num0 = a21 * b1 - a11 * b2
    K, T3 = num0 / det, b2 / num0
    # The eigenvalues of A without cancellation: the larger in modulus, big, then det/big;
    # T_i = -1/lambda_i (T1 the faster).
    s = jnp.sqrt(tr**2 - 4 * det + 0j)
    big = (tr + jnp.where(tr >= 0, 1.0, -1.0) * s) / 2
    return K, -tr / det - T3, -1 / big, -big / det, T3, det, num0


def nomoto(vehicle: Vehicle, thrust) -> NomotoModel:
    """The Nomoto model from the linearisation at x0 (Eq. 14 with the rudder input).

    Linearised at x0 = (U0, 0, 0), sway and yaw obey [v', r'] = A [v, r] + b dr with
    A = U0 [[G, H], [I, J]] (Eq. 14) and b = U0^2 [P, Q] (docs/theory.md, "Rudder
    deflection"), so r/dr = (b2 s + a21 b1 - a11 b2)/(s^2 - tr(A) s + det(A)) =
    K (1 + T3 s)/((1 + T1 s)(1 + T2 s)): K = (a21 b1 - a11 b2)/det A, T1 T2 = 1/det A,
    T1 + T2 = -tr A/det A, T3 = b2/(a21 b1 - a11 b2). Reduced to first order as in ship
    practice (Nomoto 1957): T = T1 + T2 - T3 (docs/manoeuvres.md, "The Nomoto model").

    Differentiable with respect to the vehicle's fields and the thrust (`jax.grad`,
    `jax.jit`, `jax.vmap` over vehicles; `NomotoModel` is a pytree): K and T are rational
    functions of the reduced coefficients and U0 = sqrt(-T/Xu|u|). Inside a traced
    function the fields are jax arrays and the singularity check below is skipped (K, T
    are then inf or NaN where it would raise).

    **Arguments:**

    - `vehicle`: one `Vehicle`.
    - `thrust`: T (N, > 0), a number.

    **Returns:** a `NomotoModel` of source "linearisation", with `T1`, `T2` (complex) and
    `T3`.

    **Raises:** `remus_jax.ParameterError` naming `vehicle` where det A = 0 or the rudder
    has no steady effect.
    """
    check_vehicle(vehicle, "nomoto")
    _single(vehicle, "nomoto")
    if np.ndim(thrust) != 0:
        raise ParameterError("thrust", "must be a number (N)", np.shape(thrust))
    K, T, T1, T2, T3, det, num0 = _aot.call("nomoto_terms", _nomoto_terms, compile_checked(vehicle, thrust))
    if any(isinstance(x, jax.core.Tracer) for x in (K, T, T1, T2, T3)):
        return NomotoModel(K=K, T=T, source="linearisation", T1=T1, T2=T2, T3=T3)
    if float(det) == 0 or float(num0) == 0:
        raise ParameterError("vehicle", "the linearisation at x0 is singular (det A = 0) or the rudder has no "
                             "steady effect: no Nomoto model")
    return NomotoModel(K=float(K), T=float(T), source="linearisation", T1=complex(T1), T2=complex(T2),
                       T3=float(T3))


def fit_nomoto(test: ZigZagTest, n_per_piece: int = 200) -> NomotoModel:
    """The Nomoto model fitted to a simulated zig-zag by integral least squares: K and T
    minimise the integral over the whole run, from t = 0 (the rudder's first command, at
    x0) to the third reversal (the end of the zig-zag), of (r' - (K dr - r)/T)^2 dt,
    every instant weighted equally (r' from the vector field). Written r' = a dr + b r,
    the problem is linear in (a, b) = (K/T, -1/T), with the same residuals, so it is
    solved exactly. The integral is taken piece by piece (each piece of the run, between
    two events, the rudder linear in time on it): `n_per_piece`-point Gauss-Legendre
    quadrature on each, the piece integrated again from its recorded start (as
    `manoeuvre_history` does), so the fit does not depend on how the run is sampled
    (docs/manoeuvres.md, "The Nomoto model").

    **Arguments:**

    - `test`: a completed `ZigZagTest` (status "success") from `zigzag_test`.
    - `n_per_piece`: quadrature nodes per piece (>= 2; default 200, where K and T have
      converged to 1e-9 relative: the integrand is C^1 on a piece, v|v| and r|r| having a
      jump in their second derivative where v or r changes sign, so the error falls as
      n^-3).

    **Returns:** a `NomotoModel` of source "zig-zag rudder/heading fit" ("zig-zag 10/10
    fit"), with its `rms_residual` (rad/s^2, the root mean square over time of the
    residual of r'), `r_squared` (1 - the residual's integral over that of the variance
    of r', time-weighted) and number of `samples` (nodes).

    **Raises:** `remus_jax.ParameterError` naming `test` where it is not a zig-zag from
    `zigzag_test` or did not complete, `n_per_piece` where it is below 2.
    """
    if not isinstance(test, ZigZagTest):
        raise ParameterError("test", "must be a ZigZagTest from remus_jax.zigzag_test", type(test).__name__)
    check_single_test(test, what="a ZigZagTest")
    if not test.ok:
        raise ParameterError("test", "the zig-zag did not complete", test.status_name)
    t, y, dr, w = _quadrature_samples(test, n_per_piece)
    model = test.pieces.model
    r_dot, a, b = (np.asarray(x) for x in _aot.call("fit", _fit_program, model, y, dr, w))
    K, T, rms = _first_order_result(a, b, dr, y[:, 2], r_dot, w)
    mean = np.sum(w * r_dot) / np.sum(w)
    return NomotoModel(K=K, T=T, source=f"zig-zag {test.name} fit", rms_residual=rms,
                       r_squared=float(1 - rms**2 * np.sum(w) / np.sum(w * (r_dot - mean) ** 2)), samples=int(t.size))


def _quadrature_samples(test, n_per_piece: int):
    """`(t, states, rudder, weights)` at the `n_per_piece` Gauss-Legendre nodes of each
    piece of a test's run, with the quadrature weights (s): sum(weights f) is the integral
    of f over the run, to the quadrature's accuracy."""
    n_per_piece = check_count("n_per_piece", n_per_piece, 2)
    x, wx = np.polynomial.legendre.leggauss(int(n_per_piece))
    ts, ys, drs = history_samples(test, (x + 1) / 2, False, 1e-10, 1e-12)
    pt = _padded_pieces(test)[1]
    w = np.diff(pt)[:, None] * (wx / 2)
    ts, ys, drs, w = (np.asarray(a).reshape(-1, *np.shape(a)[2:]) for a in (ts, ys, drs, w))
    keep = np.isfinite(ts)
    return ts[keep], ys[keep], drs[keep], w[keep]


def _first_order_ab(dr, r, r_dot, w):
    """(a, b) = (K/T, -1/T) of the weighted least squares of r' = a dr + b r (traceable)."""
    sw = jnp.sqrt(w)
    (a, b), *_ = jnp.linalg.lstsq(jnp.stack([sw * dr, sw * r], axis=-1), sw * r_dot)
    return a, b


@eqx.filter_jit
def _fit_program(model, y, dr, w):
    # fit_nomoto's arithmetic in one compiled program: r' from the vector field at the
    # samples, and the least squares.
    r_dot = jax.vmap(lambda yy, d: rates(model, yy, rudder=d)[2])(y, dr)
    return (r_dot, *_first_order_ab(dr, y[:, 2], r_dot, w))


_first_order_jit = jax.jit(_first_order_ab)


def _first_order_result(a, b, dr, r, r_dot, w):
    """`(K, T, rms residual of r')` of the least squares' (a, b), the rms weighted by `w`."""
    a, b = float(a), float(b)
    res = r_dot - (a * dr + b * r)
    return -a / b, -1 / b, float(np.sqrt(np.sum(w * res**2) / np.sum(w)))


def fit_first_order(dr, r, r_dot, weights=None):
    """Weighted least squares of r' = (K dr - r)/T over samples, minimising
    sum(weights residual^2) (equal weights by default): `(K, T, rms residual of r')`, the
    rms weighted the same way. Linear in (a, b) = (K/T, -1/T) with the same residuals,
    so solved exactly."""
    dr, r, r_dot = (np.asarray(a, float) for a in (dr, r, r_dot))
    w = np.ones_like(r_dot) if weights is None else np.asarray(weights, float)
    return _first_order_result(*_first_order_jit(dr, r, r_dot, w), dr, r, r_dot, w)
