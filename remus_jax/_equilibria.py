"""Equilibria of the relative dynamics: Newton's method from many starts, their
linearisation and classification, and the steady turning circles (Eq. 17).

Every function here calls the one vector field (`remus_jax._fields.rates`) over a
compiled `Model`; none restates the equations of motion.
"""


import math
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _aot
from ._fields import rates
from ._validate import as_states, batch_length, check_count, check_deflection, check_scalar, check_vehicle
from ._model import Model
from ._results import Record, complex_pairs, result_field
from ._stability import as_model, jacobian
from ._vehicle import Vehicle

__all__ = ["TurningCircle", "turning_circle", "classify", "Equilibrium", "default_starts", "find_equilibria"]


class TurningCircle(Record):
    """The steady path of a turning equilibrium (Eq. 17).

    `radius` R = sqrt(us^2 + vs^2)/|rs| (m); `period` 2 pi/|rs| (s); `drift_angle`
    atan2(vs, us) (rad), the angle from the body x axis to the velocity through the
    water (positive to starboard); `direction` "starboard" for rs > 0, "port" for rs < 0.
    """

    radius: float
    period: float
    drift_angle: float
    direction: str = eqx.field(static=True)


def turning_circle(state) -> TurningCircle | None:
    """Eq. 17 for an equilibrium.

    **Arguments:** `state` the equilibrium (us, vs, rs) (m/s, m/s, rad/s; further
    components are ignored).

    **Returns:** its `TurningCircle` (radius m, period s, drift angle rad, direction), or
    None when rs = 0 (a straight path).
    """
    u, v, r = (float(x) for x in np.asarray(state)[:3])
    if r == 0.0 or abs(r) < 1e-14 * max(1.0, math.hypot(u, v)):
        return None
    return TurningCircle(
        radius=math.hypot(u, v) / abs(r),
        period=2 * math.pi / abs(r),
        drift_angle=math.atan2(v, u),
        direction="starboard" if r > 0 else "port",
    )


def classify(eigs) -> tuple[str, bool]:
    """The kind of an equilibrium of a 3-state system from its eigenvalues, and whether it is stable.

    Kinds: "stable node", "stable focus" (a complex pair), "saddle", "saddle-focus",
    "unstable node", "unstable focus", "non-hyperbolic" (a real part within 1e-9 of
    the spectral radius of zero: linearisation decides nothing).

    **Arguments:** `eigs` the three eigenvalues (complex, 1/s) of its Jacobian.

    **Returns:** `(kind, stable)`: one of the kinds above and whether it is asymptotically
    stable (every real part < 0).
    """
    eigs = np.asarray(eigs, dtype=complex)
    scale = max(float(np.max(np.abs(eigs))), 1e-300)
    tol = 1e-9 * scale
    if np.any(np.abs(eigs.real) <= tol):
        return "non-hyperbolic", False
    complex_pair = bool(np.any(np.abs(eigs.imag) > tol))
    n_unstable = int(np.sum(eigs.real > 0))
    if n_unstable == 0:
        return ("stable focus" if complex_pair else "stable node"), True
    if n_unstable == eigs.size:
        return ("unstable focus" if complex_pair else "unstable node"), False
    return ("saddle-focus" if complex_pair else "saddle"), False


class Equilibrium(Record):
    """An equilibrium (u, v, r) of the relative dynamics, with its linearisation.

    `eigenvalues` of the Jacobian (complex, 1/s); `kind` and `stable` from
    `classify`; `turning_circle` (Eq. 17) when r != 0; `residual` the max-norm of
    the vector field there (m/s^2, rad/s^2).
    """

    _ORDER: ClassVar[tuple] = ("u", "v", "r", "stable", "kind", "eigenvalues", "turning_circle", "residual")

    u: float
    v: float
    r: float
    eigenvalues: tuple[complex, ...] = result_field(("eigenvalues", complex_pairs))
    kind: str = eqx.field(static=True)
    stable: bool
    turning_circle: TurningCircle | None
    residual: float

    @property
    def state(self) -> np.ndarray:
        return np.array([self.u, self.v, self.r])


def _scaled_rates(s, args):
    # Non-dimensional states s = nu / U0: Eq. 11 is homogeneous of degree 2 in (u, v, r)
    # and T (and the rudder term u|u| dr), so the roots in s do not depend on the thrust
    # and the tolerances are relative.
    model, rudder = args
    return rates(model, s * model.U0, rudder=rudder) / model.U0**2


def newton_root(fn, y0, args, rtol, atol, max_steps):
    """`fn(y, args) = 0` by Newton's method (`optimistix.Newton`, not raising) from `y0`:
    the one Newton solve of the package's steady states (`equilibrium_from`, the steady
    turn's ratios of `remus_jax._turning`, the reverse spiral's polish), differentiable by
    the implicit function theorem (optimistix's default adjoint). Traceable.

    **Returns:** `(root, converged)`, converged when Newton succeeded with a finite root.
    """
    import optimistix as optx  # here, not at the top: a program read back (remus_jax._aot) needs none of it

    sol = optx.root_find(fn, optx.Newton(rtol=rtol, atol=atol), y0, args=args, max_steps=max_steps, throw=False)
    return sol.value, (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(sol.value))


def equilibrium_from(model: Model, s0, rudder, rtol, atol, max_steps):
    """The equilibrium of one model at rudder angle `rudder` that Newton's method reaches
    from `s0` (non-dimensional, nu/U0: `_scaled_rates`). Traceable, vmappable.

    **Returns:** `(nu, converged)`: the root in m/s, m/s, rad/s and whether Newton converged to it.
    """
    s, ok = newton_root(_scaled_rates, s0, (model, rudder), rtol, atol, max_steps)
    return s * model.U0, ok


def _solve_starts(model: Model, starts, rudder, rtol, atol, max_steps):
    """Newton from each start (nu/U0) for one model: roots nu, success, residual, eigenvalues."""

    def one(s0):
        nu, ok = equilibrium_from(model, s0, rudder, rtol, atol, max_steps)
        residual = jnp.max(jnp.abs(rates(model, nu, rudder=rudder)))
        return nu, ok, residual, jnp.linalg.eigvals(jacobian(model, nu=nu, rudder=rudder))

    return jax.vmap(one)(starts)


_solve_from_starts = eqx.filter_jit(_solve_starts)


@eqx.filter_jit
def _solve_from_starts_batch(models, starts, rudder, rtol, atol, max_steps):
    # One jitted call for a batch of models (leaves with a leading axis).
    return jax.vmap(lambda m: _solve_starts(m, starts, rudder, rtol, atol, max_steps))(models)


def default_starts(n_per_axis: int = 9) -> np.ndarray:
    """Starting points for the equilibrium search, non-dimensional (nu / U0).

    A grid over u/U0 in [-1.5, 1.5], v/U0 in [-1.5, 1.5], r/U0 in [-3, 3] (1/m) with
    `n_per_axis` points per axis, plus x0 itself.

    **Arguments:** `n_per_axis` the grid's points per axis (a whole number >= 2; default 9).

    **Returns:** a numpy array of shape (n_per_axis^3 + 1, 3), x0 = (1, 0, 0) first.
    """
    n_per_axis = check_count("n_per_axis", n_per_axis, 2)
    g = np.linspace(-1.5, 1.5, n_per_axis)
    gr = np.linspace(-3.0, 3.0, n_per_axis)
    grid = np.stack(np.meshgrid(g, g, gr, indexing="ij"), axis=-1).reshape(-1, 3)
    return np.concatenate([np.array([[1.0, 0.0, 0.0]]), grid])


def find_equilibria(
    system: Vehicle | Model,
    thrust=None,
    *,
    rudder=None,
    starts=None,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    max_steps: int = 100,
    dedup_tol: float = 1e-7,
) -> list[Equilibrium] | list[list[Equilibrium]]:
    """Every equilibrium of the 3-state relative dynamics reached from many starting points.

    Newton's method (`optimistix.Newton`) runs from each of `starts` (non-dimensional
    states nu/U0, shape (n, 3); default `default_starts`) as one vmapped, jitted
    solve (for a batch, one call for every vehicle). Converged roots are deduplicated
    (max-norm distance in nu/U0 below `dedup_tol`), linearised and classified. Sorted by
    r, so mirror pairs sit either side of x0.

    **Arguments:**

    - `system`: one vehicle, or a batch (every leaf with the same single leading axis n,
      `stack_vehicles`), with `thrust` T (N, > 0; for a batch one value or one per
      vehicle, shape (n,)); or a compiled `Model` (one or a batch; `thrust` None).
    - `rudder`: a fixed rudder deflection (rad, within `Rudder.max_deflection`); default
      none, the paper's fixed rudders.
    - `starts`: (n, 3) starting points nu/U0 (default `default_starts()`).
    - `rtol`, `atol`, `max_steps`: Newton's tolerances and step budget.
    - `dedup_tol`: roots closer than this (max norm, per unit U0) are one equilibrium.

    **Returns:** for one vehicle a list of `Equilibrium`, sorted by r; for a batch one
    such list per vehicle (n lists).
    """
    if isinstance(system, Vehicle):
        check_vehicle(system, "find_equilibria")
        n = batch_length(system, "vehicle", single=True)
        check_deflection(rudder, system)
        if n is not None and thrust is not None:
            thrust = jnp.broadcast_to(jnp.asarray(thrust, dtype=jnp.result_type(float)), (n,))
    model = as_model(system, thrust, "find_equilibria", checked=True)
    n = batch_length(model.U0, "model", single=True)
    starts = jnp.asarray(check_starts(starts), dtype=jnp.result_type(float))
    rudder = _check_rudder(rudder)
    max_steps = check_count("max_steps", max_steps)
    if n is None:
        arrays = _aot.call("solve_starts", _solve_from_starts, model, starts, rudder, rtol, atol, max_steps)
        return _collect(model, *(np.asarray(a) for a in arrays), dedup_tol=dedup_tol)
    arrays = [np.asarray(a) for a in _solve_from_starts_batch(model, starts, rudder, rtol, atol, max_steps)]
    return [_collect(jax.tree.map(lambda x: x[i], model), *(a[i] for a in arrays), dedup_tol=dedup_tol)
            for i in range(n)]


def _check_rudder(rudder):
    if rudder is None:
        return None
    return jnp.asarray(check_scalar("rudder", rudder, "must be one rudder deflection (rad), a finite number"),
                       dtype=jnp.result_type(float))


def _collect(model: Model, nu, ok, residual, eigs, *, dedup_tol) -> list[Equilibrium]:
    """Deduplicate and classify the roots found from many starts for one model."""
    U0 = float(model.U0)
    # A root must make the vector field vanish relative to its size at rest, T/(m + a11).
    scale = float(model.thrust) * float(model.coefficients.inv_m11)  # model.residual_scale, in Python floats
    good = ok & (residual <= 1e-9 * max(scale, 1e-300))
    found: list[tuple[np.ndarray, float, np.ndarray]] = []
    nu, residual, eigs = nu[good], residual[good], eigs[good]
    left = np.ones(len(nu), dtype=bool)
    while np.any(left):  # the first root left stands for every root within dedup_tol of it
        i = int(np.argmax(left))
        found.append((nu[i], float(residual[i]), eigs[i]))
        left &= np.max(np.abs(nu - nu[i]), axis=1) / U0 >= dedup_tol
    result = []
    for state, res, ev in sorted(found, key=lambda f: (f[0][2], f[0][1], f[0][0])):
        ev = tuple(sorted((complex(e) for e in ev), key=lambda e: (-e.real, -e.imag)))
        kind, stable = classify(ev)
        # Exact zeros for v and r below rounding (x0 and its neighbours).
        clean = np.where(np.abs(state) < 1e-13 * U0, 0.0, state)
        result.append(
            Equilibrium(
                u=float(clean[0]),
                v=float(clean[1]),
                r=float(clean[2]),
                eigenvalues=ev,
                kind=kind,
                stable=stable,
                turning_circle=turning_circle(clean),
                residual=res,
            )
        )
    return result


def check_starts(starts):
    return default_starts() if starts is None else as_states(starts, "starts", (3,), batch=True)

