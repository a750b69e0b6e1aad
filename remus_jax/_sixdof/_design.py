"""Stern-plane design and the tail designed whole (docs/sixdof.md, "Stern-plane design").

The rudder design's problem (`remus_jax._design._rudder`) in the vertical plane: the
smallest change of the stern planes (area scale a, arm scale b, `scale_planes`) that gives
the heave-pitch block (w, q, theta) at the level trim a largest real part <= -margin (1/s)
at every speed of a grid. The constraint at each speed is the Routh-Hurwitz conditions of
the shifted cubic (`heave_pitch_terms(J, margin)`, the one writing of them): three smooth
polynomials in the Jacobian's entries, > 0 exactly when every eigenvalue has real part
< -margin. The trim is inside the constraint (its Newton solve differentiated by the
implicit function theorem, `remus_jax._sixdof._trim`), the thrust -Xu|u| U^2 at each speed,
the planes' deflection unlimited (the modes of the trim the equations have).

## The solver

`KKTNewton()` (default) is an active-set Newton method: from the nominal design it takes
the constraint most violated (by its value over its gradient's length, an estimate of the
distance to it), solves the KKT system with it active (`optimistix.Newton`), and where
that point violates another constraint, the KKT system with both active; then the next
constraint alone, for a few rounds. A KKT point is kept when it is verified: converged,
multipliers >= 0, every constraint met at every speed (every trim solved), inside the
bounds, positive curvature of the Lagrangian along the active constraints. Where no point
verifies, the augmented Lagrangian (`remus_jax._design._optimiser.augmented_lagrangian`,
optax L-BFGS; `KKTNewton.fallback`, or `solver=AugmentedLagrangian(...)` alone) solves the
problem. The margin of the returned design is always recomputed from the eigenvalues
(`jnp.linalg.eigvals`) at each grid speed, never assumed.

## Status

Per problem (`remus_jax.Status`): `success` a design with the margin; `infeasible` no
design within the bounds was found with the margin (the design returned is the augmented
Lagrangian's last, the least violation it reached); `not_converged` the design has the
margin but the solver did not meet its tolerances, or a trim at a grid speed failed.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._design._optimiser import AugmentedLagrangian, KKTNewton, augmented_lagrangian, general_solver
from .._design._rudder import DESIGN_METHODS, _gather, _prepare, _problems, _put, _take, _turn
from .._design._objective import AbstractObjective, Relative
from .._design._turn import TurnConstraint
from .._errors import ParameterError
from .._results import Result, finite_or_none, result_field
from .._stability import vehicle_margin, vehicle_margin_constraints
from .._status import Status
from .._validate import check, check_count, check_scalar
from .._vehicle import Vehicle, scaled_rudder
from ._model import check_six_dof
from ._stability import HEAVE_PITCH, _block, _jac, _model_at, heave_pitch_terms, scaled_planes
from ._trim import _DR, _DS, _free, _masked, _residual, _state, _trim_one, trim_model

__all__ = ["PlaneDesign", "optimise_planes", "TailDesign", "optimise_tail"]

_EPS = 1e-10
# The KKT solves of the active-set Newton method (each of one working set), and Newton's
# steps per solve.
_ROUNDS = 6
_STEPS = 40
# A margin is active where the design meets it within this (1/s); a speed's terms
# within -1e-12 count as met (the solvers keep them _EPS inside).
_ACTIVE = 1e-7
_MIN_BATCH = 8


# --------------------------------------------------------------------------------------
# The constraints


def _modes(vehicle, U, hold: bool):
    """(status, J) at speed U of a checked single 6-DOF vehicle: the trim (planes
    unlimited) and the Jacobian there (NaN where no trim). The trim is solved without
    derivatives and then followed by two Newton steps on its equations (`_residual`),
    whose derivatives in the vehicle are the implicit function theorem's to second
    order; where no trim converged they are NaN (never a refused linear solve)."""
    model = _model_at(vehicle, U)
    still = jax.lax.stop_gradient
    full, status = _trim_one(still(model), still(U), jnp.inf, hold)
    idx = jnp.asarray(_free(hold))
    full = still(full)
    for _ in range(2):
        def fn(z, full=full):
            return _residual(full.at[idx].set(z), model, U, hold)

        z = full[idx]
        full = full.at[idx].set(z - jnp.linalg.solve(jax.jacfwd(fn)(z), fn(z)))
    at = _masked(full, status)
    return status, _jac(trim_model(model, at), jnp.stack(_state(at)), at[_DR], at[_DS])


def _speed_terms(vehicle, U, margin, hold: bool):
    """(terms (3,), status, J) at speed U of a checked single 6-DOF vehicle: the shifted
    Routh-Hurwitz terms of its heave-pitch block at the trim (NaN where no trim)."""
    status, J = _modes(vehicle, U, hold)
    return heave_pitch_terms(J, margin), status, J


def _max_real(vehicle, speeds, hold: bool):
    """The largest real part of the heave-pitch eigenvalues (1/s, by `jnp.linalg.eigvals`)
    and the trim's status at each speed."""
    def one(U):
        status, J = _modes(vehicle, U, hold)
        top = jnp.max(jnp.real(jnp.linalg.eigvals(_block(J, HEAVE_PITCH))))
        return jnp.where(status == Status.success, top, jnp.nan), status

    return jax.vmap(one)(speeds)


def _with_value(fn):
    """`fn` returning its value twice, (value, value): for `jax.jacfwd(..., has_aux=True)`,
    the derivative and the value from one trace."""
    def both(x):
        value = fn(x)
        return value, value

    return both


class _Problem(eqx.Module):
    """A design problem in the form the solvers take: `designed(vehicle, x)` the vehicle
    of the scales x; the constraints, each >= 0 (less `_EPS`): first `n_fixed` that do not
    depend on the speed (`extra(vehicle, x)`: the horizontal margin, the turning diameter),
    then three per speed of `speeds` (the shifted heave-pitch terms)."""

    vehicle: Any
    speeds: Any
    margin: Any
    extra: Any  # a function (vehicle, x) -> (n_fixed,) constraints, or None
    designed: Any = eqx.field(static=True)
    n_fixed: int = eqx.field(static=True)
    hold: bool = eqx.field(static=True)

    def _terms(self, x, U):
        terms, status, _ = _speed_terms(self.designed(self.vehicle, x), U, self.margin, self.hold)
        return terms, status

    def all(self, x):
        """Every constraint (less `_EPS`) and whether every trim was solved."""
        terms, status = jax.vmap(lambda U: self._terms(x, U))(self.speeds)
        c = terms.reshape(-1)
        if self.n_fixed:
            c = jnp.concatenate([self.extra(self.vehicle, x), c])
        return c - _EPS, jnp.all(status == Status.success)

    def local(self, x, rows):
        """The constraints `rows` (an int array, traced), their gradients and Hessians in
        x: (m,), (m, n), (m, n, n), each row one trim (forward-over-forward derivatives)."""
        def one(j):
            k = jnp.maximum(j - self.n_fixed, 0)
            U = self.speeds[k // 3]

            def value(xx):
                term = self._terms(xx, U)[0][k % 3]
                if self.n_fixed:
                    term = jnp.where(j < self.n_fixed, self.extra(self.vehicle, xx)[jnp.minimum(j, self.n_fixed - 1)],
                                     term)
                return term - _EPS

            def grad(xx):
                g, c = jax.jacfwd(_with_value(value), has_aux=True)(xx)
                return g, (g, c)

            H, (g, c) = jax.jacfwd(grad, has_aux=True)(x)
            return c, g, H

        return jax.vmap(one)(rows)


# --------------------------------------------------------------------------------------
# The active-set KKT Newton method


def _kkt(problem: _Problem, f, lo, hi, free, x_start):
    """The active-set Newton method (module docstring): a working set of one or two
    constraints, its KKT system solved by Newton's method, the set changed by what the
    design found violates (or by a negative multiplier), for `_ROUNDS` solves at most.
    Returns (x, verified, Newton steps)."""
    free_np = np.asarray(free)
    dtype = x_start.dtype
    mask = jnp.asarray(free_np, dtype=dtype)
    n = x_start.shape[0]
    fixed = jnp.asarray(~free_np)
    eye = jnp.eye(n, dtype=dtype)
    fixed_rows = eye[np.flatnonzero(~free_np)]

    def look(x):
        """Every constraint's distance estimate c / |grad c|, the constraints, and whether
        every trim was solved (one trace of `problem.all`)."""
        def fn(x):
            c, ok = problem.all(x)
            return c, (c, ok)

        J, (c, ok) = jax.jacfwd(fn, has_aux=True)(x)
        return c / jnp.maximum(jnp.linalg.norm(J * mask, axis=1), 1e-300), c, ok

    def newton(rows, use, x0):
        """Newton's method on the KKT system of the constraints `rows` (2,) where `use`
        (2,) (an unused slot's multiplier held at 0). Returns (x, mu, ok, steps)."""
        w = use.astype(dtype)

        def system(x, mu, first):
            c, G, H = problem.local(x, rows)
            Gm = G * mask[None, :] * w[:, None]
            gf = jax.grad(f)(x)
            mu = jnp.where(first, jnp.linalg.lstsq(Gm.T, gf * mask)[0] * w, mu)
            hess = jax.hessian(f)(x) - jnp.einsum("i,ijk->jk", mu * w, H)
            r = jnp.concatenate([jnp.where(free_np, gf - Gm.T @ mu, x - x_start), jnp.where(use, c, mu)])
            top = jnp.concatenate([jnp.where(fixed[:, None], eye, hess * mask[None, :]),
                                   jnp.where(fixed[:, None], 0.0, -Gm.T)], axis=1)
            bottom = jnp.concatenate([Gm, jnp.diag(1.0 - w)], axis=1)
            return r, jnp.concatenate([top, bottom]), c, Gm, hess, mu

        def body(carry):
            x, mu, k, done, bad, c, Gm, hess = carry
            r, Jr, c, Gm, hess, mu = system(x, mu, k == 0)
            step = jnp.linalg.solve(Jr, -r)
            bad = ~jnp.all(jnp.isfinite(step))
            small = jnp.max(jnp.abs(step[:n]) / (1.0 + jnp.abs(x))) <= 1e-13
            return (jnp.where(bad, x, x + step[:n]), jnp.where(bad, mu, mu + step[n:]), k + 1, small | bad, bad, c,
                    Gm, hess)

        zero = jnp.asarray(0, jnp.int32)
        init = (x0, jnp.zeros(2, dtype), zero, jnp.asarray(False), jnp.asarray(False), jnp.zeros(2, dtype),
                jnp.zeros((2, n), dtype), jnp.zeros((n, n), dtype))
        x, mu, k, done, bad, c, Gm, hess = jax.lax.while_loop(lambda c: (c[2] < _STEPS) & ~c[3], body, init)
        converged = done & ~bad & jnp.all(jnp.where(use, jnp.abs(c) <= 1e-9, True))
        # The Lagrangian's curvature along the active constraints: the Hessian projected on
        # their null space (and the fixed components'), the rest of the space at +1.
        A = jnp.concatenate([Gm, fixed_rows])
        P = eye - jnp.linalg.pinv(A) @ A
        curved = jnp.all(jnp.linalg.eigvalsh(P @ hess @ P + (eye - P)) > 0)
        return x, mu, converged & jnp.all(jnp.where(use, mu >= 0, True)) & curved, k

    d0, c0, trims0 = look(x_start)
    start_ok = jnp.all(c0 >= -1e-12) & trims0
    n_con = d0.shape[0]

    def body(carry):
        r, rows, use, x_anchor, best, found, steps = carry
        x, mu, ok, k = newton(rows, use, x_anchor)
        d, c, trims = look(x)
        inside = jnp.all(jnp.where(free_np, (x >= lo) & (x <= hi), x == x_start))
        good = ok & inside & jnp.all(c >= -1e-12) & trims & jnp.all(jnp.isfinite(x))
        # The next working set: a pair with a negative multiplier drops that constraint; a
        # single constraint adds the one its design violates most; a pair is replaced by that one.
        taken = (jnp.arange(n_con) == rows[0]) & use[0] | (jnp.arange(n_con) == rows[1]) & use[1]
        worst = jnp.argmin(jnp.where(taken, jnp.inf, jnp.where(jnp.isnan(d), -jnp.inf, d))).astype(jnp.int32)
        pair = use[0] & use[1]
        negative = pair & jnp.any(mu < 0)
        keep = rows[jnp.where(mu[0] < 0, 1, 0)]
        new_rows = jnp.where(negative, jnp.stack([keep, keep]),
                             jnp.where(pair, jnp.stack([worst, worst]), jnp.stack([rows[0], worst])))
        new_use = jnp.stack([jnp.asarray(True), ~pair & ~negative])
        anchor = jnp.where(jnp.all(jnp.isfinite(x)) & inside, x, x_anchor)
        return (r + 1, new_rows, new_use, anchor, jnp.where(good, x, best), good, steps + k)

    zero = jnp.asarray(0, jnp.int32)
    j0 = jnp.argmin(d0).astype(jnp.int32)
    init = (zero, jnp.stack([j0, j0]), jnp.array([True, False]), x_start, x_start, start_ok, zero)
    out = jax.lax.while_loop(lambda c: (c[0] < _ROUNDS) & ~c[5], body, init)
    return out[4], out[5], out[6]


# --------------------------------------------------------------------------------------
# Stern planes


class PlaneDesign(Result):
    """A stern-plane design from `optimise_planes` (arrays; a leading axis for a batch of
    problems, item i `result[i]`; docs/sixdof.md, "Stern-plane design").

    **Arguments** (its fields): `area_scale`, `arm_scale` the scales on the nominal planes'
    Sfin and xfin; `area` (m^2), `arm` (m) the designed planes'; `objective` the measure of
    change there; `margin` the margin asked (1/s); `speeds` (n_speeds,) the grid (m/s);
    `max_real` (n_speeds,) the largest real part of the heave-pitch eigenvalues at each
    grid speed (1/s, `jnp.linalg.eigvals` at the design's trim; NaN where no trim);
    `margin_achieved` minus their largest; `feasible` margin_achieved >= margin (to 1e-9
    1/s); `active` (n_speeds,) where the margin is met with equality (to 1e-7 1/s);
    `method` "kkt_newton" or "augmented_lagrangian" (`DESIGN_METHODS`); `iterations`
    Newton steps (total) or outer iterations; `status` (module docstring of
    `remus_jax._sixdof._design`).
    """

    area_scale: Any
    arm_scale: Any
    area: Any
    arm: Any
    objective: Any
    margin: Any
    speeds: Any
    max_real: Any
    margin_achieved: Any
    feasible: Any
    active: Any
    method: Any = result_field(("method", lambda v: DESIGN_METHODS[int(v)]))
    iterations: Any = result_field()
    status: Any = result_field(status=True)


def _planes_of(vehicle, x):
    return scaled_planes(vehicle, x[0], x[1])


def _al(problem: _Problem, f, lo, hi, free, x_start, general: AugmentedLagrangian):
    """The augmented Lagrangian on every constraint: (x, outer iterations, done)."""
    x, k, done, _, _ = augmented_lagrangian(f, lambda x: problem.all(x)[0], lo, hi, jnp.asarray(free), x_start,
                                            max_outer=general.max_outer, max_inner=general.max_inner, feas_tol=1e-12,
                                            xtol=1e-10)
    return x, done, k


def _solved(problem: _Problem, f, lo, hi, free, x_start, general):
    """The design of one problem: KKT Newton (`general` None) or the augmented Lagrangian.
    Returns (x, converged, iterations, method code)."""
    if general is None:
        x, ok, k = _kkt(problem, f, lo, hi, free, x_start)
        return x, ok, k, KKTNewton.code
    x, ok, k = _al(problem, f, lo, hi, free, x_start, general)
    return x, ok, k, AugmentedLagrangian.code


def _vertical(problem: _Problem, x):
    """The design's vehicle, the largest real part of its heave-pitch eigenvalues at each
    grid speed (recomputed by `jnp.linalg.eigvals`), minus their largest (the margin
    achieved), and the worst trim status (0: every trim solved)."""
    designed = problem.designed(problem.vehicle, x)
    top, trims = _max_real(designed, problem.speeds, problem.hold)
    return designed, top, -jnp.max(top), jnp.max(trims)


def _status(trims, feasible, converged):
    """A design's status: the trims' where one failed, else `infeasible` where the design
    misses a constraint, `not_converged` where it meets them unverified, else `success`."""
    return jnp.where(trims != Status.success, trims,
                     jnp.where(feasible, jnp.where(converged, Status.success, Status.not_converged),
                               Status.infeasible)).astype(jnp.int32)


def _plane_design(vehicle, margin, speeds, lo, hi, free, f, hold, general):
    problem = _Problem(vehicle=vehicle, speeds=speeds, margin=margin, extra=None, designed=_planes_of, n_fixed=0,
                       hold=hold)
    x, ok, k, method = _solved(problem, f, lo, hi, free, jnp.ones(2, dtype=lo.dtype), general)
    designed, top, achieved, trims = _vertical(problem, x)
    feasible = (trims == Status.success) & (achieved >= margin - 1e-9)
    result = PlaneDesign(
        area_scale=x[0], arm_scale=x[1], area=designed.planes.area, arm=designed.planes.arm, objective=f(x),
        margin=jnp.asarray(margin, x.dtype), speeds=speeds, max_real=top, margin_achieved=achieved, feasible=feasible,
        active=jnp.abs(top + margin) <= _ACTIVE, method=jnp.asarray(method, jnp.int32),
        iterations=jnp.asarray(k, jnp.int32), status=_status(trims, feasible, ok))
    return result, ok & feasible


@eqx.filter_jit
def _plane_batch(vehicles, margins, speeds, lo, hi, free, f, hold, general):
    return jax.vmap(lambda v, m: _plane_design(v, m, speeds, lo, hi, free, f, hold, general))(vehicles, margins)


# --------------------------------------------------------------------------------------
# The whole tail: rudders and stern planes together


def _tail_shared(vehicle, x):
    """The tail of the scales x = (rudder area, plane area, arm): one arm scale for both pairs."""
    return scaled_planes(scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[2]), x[1], x[2])


def _tail_separate(vehicle, x):
    """The tail of the scales x = (rudder area, rudder arm, plane area, plane arm)."""
    return scaled_planes(scaled_rudder(vehicle, area_scale=x[0], arm_scale=x[1]), x[2], x[3])


def _relative(x):
    """The whole tail's measure of change: sum (x_i - 1)^2 over its scales."""
    return jnp.sum((x - 1.0) ** 2)


class _TailConstraints(eqx.Module):
    """The constraints of the tail that do not depend on the speed: the rudders' shifted
    Routh-Hurwitz pair (c1, c2) of the 3-DOF criterion (`vehicle_margin_constraints`) at
    `margin`, and with a turning constraint its slack (`TurnConstraint.values`)."""

    margin: Any
    turn: TurnConstraint
    designed: Any = eqx.field(static=True)

    def __call__(self, vehicle, x):
        v = self.designed(vehicle, x)
        c = vehicle_margin_constraints(v, self.margin)
        if self.turn.constrained:
            c = jnp.concatenate([c, jnp.reshape(self.turn.max_diameter - self.turn.values(v, False), (1,))])
        return c


class TailDesign(Result):
    """A whole-tail design from `optimise_tail` (arrays; a leading axis for a batch;
    docs/sixdof.md, "Stern-plane design").

    **Arguments** (its fields): `rudder_area_scale`, `rudder_arm_scale`, `plane_area_scale`,
    `plane_arm_scale` the scales (with a shared arm the two arm scales are equal);
    `rudder_area`, `rudder_arm`, `plane_area`, `plane_arm` (m^2, m) the designed fins';
    `shared_arm` whether one arm scale moved both pairs; `objective` the sum of (scale -
    1)^2 over the free scales; `horizontal_margin` the rudders' margin asked
    (-max Re(lambda) L/U0 of the 3-DOF sway-yaw block) and `horizontal_margin_achieved`
    the design's, recomputed; `margin` the planes' margin asked (1/s), `speeds`,
    `max_real`, `margin_achieved` as `PlaneDesign`; `turning_diameter` (body lengths) and
    `turning_status` the design's steady turn at `turning_rudder` (rad), recomputed;
    `max_turning_diameter` (inf: not constrained); `feasible`; `method`; `iterations`;
    `status` (module docstring of `remus_jax._sixdof._design`).
    """

    rudder_area_scale: Any
    rudder_arm_scale: Any
    plane_area_scale: Any
    plane_arm_scale: Any
    rudder_area: Any
    rudder_arm: Any
    plane_area: Any
    plane_arm: Any
    shared_arm: Any
    objective: Any
    horizontal_margin: Any
    horizontal_margin_achieved: Any
    margin: Any
    speeds: Any
    max_real: Any
    margin_achieved: Any
    turning_diameter: Any = result_field(valid="turning_status")
    turning_status: Any = result_field(status=True)
    turning_rudder: Any = result_field(("turning_rudder_deg", "deg"))
    max_turning_diameter: Any = result_field(("max_turning_diameter", lambda v: finite_or_none(v)))
    feasible: Any = result_field()
    method: Any = result_field(("method", lambda v: DESIGN_METHODS[int(v)]))
    iterations: Any = result_field()
    status: Any = result_field(status=True)


def _tail_design(vehicle, margin, vertical_margin, turn, speeds, lo, hi, shared, hold, general):
    designed = _tail_shared if shared else _tail_separate
    extra = _TailConstraints(margin=margin, turn=turn, designed=designed)
    problem = _Problem(vehicle=vehicle, speeds=speeds, margin=vertical_margin, extra=extra, designed=designed,
                       n_fixed=2 + int(turn.constrained), hold=hold)
    free = (True,) * lo.shape[0]
    x, ok, k, method = _solved(problem, _relative, lo, hi, free, jnp.ones(lo.shape[0], dtype=lo.dtype), general)
    v, top, achieved, trims = _vertical(problem, x)
    horizontal = vehicle_margin(v)
    diameter, turn_status = turn.diameters(v, False)
    feasible = (trims == Status.success) & (achieved >= vertical_margin - 1e-9) & (horizontal >= margin - 1e-12)
    if turn.constrained:
        feasible = feasible & (turn_status == 0) & (diameter <= turn.max_diameter * (1 + 1e-12))
    scales = (x[0], x[2], x[1], x[2]) if shared else (x[0], x[1], x[2], x[3])
    dtype = x.dtype
    result = TailDesign(
        rudder_area_scale=scales[0], rudder_arm_scale=scales[1], plane_area_scale=scales[2],
        plane_arm_scale=scales[3], rudder_area=v.rudder.area, rudder_arm=v.rudder.arm, plane_area=v.planes.area,
        plane_arm=v.planes.arm, shared_arm=jnp.asarray(shared), objective=_relative(x),
        horizontal_margin=jnp.asarray(margin, dtype), horizontal_margin_achieved=horizontal,
        margin=jnp.asarray(vertical_margin, dtype), speeds=speeds, max_real=top, margin_achieved=achieved,
        turning_diameter=diameter, turning_status=jnp.asarray(turn_status, jnp.int32), turning_rudder=turn.rudder,
        max_turning_diameter=jnp.asarray(turn.max_diameter, dtype), feasible=feasible,
        method=jnp.asarray(method, jnp.int32), iterations=jnp.asarray(k, jnp.int32),
        status=_status(trims, feasible, ok))
    return result, ok & feasible


@eqx.filter_jit
def _tail_batch(vehicles, per_problem, speeds, lo, hi, shared, hold, general):
    margins, vertical_margins, turns = per_problem
    return jax.vmap(lambda v, m, vm, t: _tail_design(v, m, vm, t, speeds, lo, hi, shared, hold, general))(
        vehicles, margins, vertical_margins, turns)


def _speed_grid(min_speed, max_speed, n_speeds):
    """The grid linspace(min_speed, max_speed, n_speeds) (numpy float64), checked."""
    lo = check_scalar("min_speed", min_speed, "must be a speed > 0 (m/s)", lambda v: v > 0)
    hi = check_scalar("max_speed", max_speed, f"must be a speed (m/s) >= min_speed {lo:g}", lambda v: v >= lo)
    n = check_count("n_speeds", n_speeds, 1)
    if n > 1 and hi == lo:
        raise ParameterError("max_speed", f"must be > min_speed {lo:g} for a grid of {n} speeds", hi)
    return np.linspace(lo, hi, n).astype(jnp.result_type(float))


def _check_hold(hold_speed):
    if not isinstance(hold_speed, (bool, np.bool_)):
        raise ParameterError("hold_speed", "must be True or False", hold_speed)
    return bool(hold_speed)


def _head(result, n: int):
    """The first `n` problems of a padded batch's result."""
    return result if result.shape[0] == n else jax.tree.map(lambda a: a[:n], result)


def _run(batch, vehicles, per_problem, n, one, solver, *args):
    """A batch of problems (numpy, padded to a power of two >= 8 so that few shapes
    compile): KKT Newton for all (unless `solver` is an AugmentedLagrangian), the augmented
    Lagrangian for those it cannot verify, together. `per_problem` a tuple of (n,) arrays
    (the margins, the turning constraint)."""
    general = general_solver(solver)
    padded = _take((vehicles, per_problem), np.arange(n))
    result, ok = batch(*padded, *args, general if isinstance(solver, AugmentedLagrangian) else None)
    result = _head(result, n)
    redo = np.flatnonzero(~np.asarray(ok)[:n]) if isinstance(solver, KKTNewton) else np.zeros(0, int)
    if redo.size:
        again, _ = batch(*_take((vehicles, per_problem), redo), *args, general)
        result = _put(result, redo, again)
    return _gather(result, 0) if one else result


def optimise_planes(vehicles: Vehicle, margin=0.05, *, max_speed, min_speed=0.5, n_speeds: int = 8,
                    objective: AbstractObjective = Relative(), area_bounds=(0.25, 4.0), arm_bounds=(0.25, 4.0),
                    solver: KKTNewton | AugmentedLagrangian = KKTNewton(), hold_speed: bool = False) -> PlaneDesign:
    """The minimal stern-plane change (area scale a, arm scale b, `scale_planes`) that gives
    the heave-pitch block (w, q, theta) at the level trim a largest real part <= -margin
    (1/s) at every speed of linspace(min_speed, max_speed, n_speeds) (docs/sixdof.md,
    "Stern-plane design"): the Routh-Hurwitz conditions of the shifted cubic at each speed,
    the trim inside them (implicit function theorem), solved by `solver` (module
    docstring of `remus_jax._sixdof._design`); for one problem or a batch (one vmapped,
    jitted call).

    **Arguments:**

    - `vehicles`: one 6-DOF vehicle (its planes the nominal design, scales 1, 1) or a batch
      (`remus_jax.stack_vehicles`), a problem each.
    - `margin` (1/s, >= 0): one number, or a 1-D array of one per problem.
    - `max_speed`, `min_speed` (m/s, 0 < min_speed <= max_speed), `n_speeds` (>= 1): the
      grid of speeds (the thrust -Xu|u| U^2 at each, or the speed held with `hold_speed`).
      The heave-pitch damping vanishes as U -> 0, so a margin holds only from some speed on.
    - `objective`: the measure of change of (a, b), a value of `remus_jax.objectives` as
      for `remus_jax.optimise_rudder` (default `Relative()`, (a - 1)^2 + (b - 1)^2).
    - `area_bounds`, `arm_bounds`: (lower, upper) on the scales, 0 < lower < upper.
    - `solver`: `remus_jax.KKTNewton()` (default) or `remus_jax.AugmentedLagrangian(...)`.

    **Returns:** a `PlaneDesign` (scalar fields for one problem; a leading axis for a
    batch). A problem with no design of the margin within the bounds has status
    `infeasible`, finite scales and `feasible` False.

    **Raises:** `remus_jax.ParameterError` naming the field.
    """
    m, lo, hi, free, f = _prepare(margin, objective, area_bounds, arm_bounds)
    check_six_dof(vehicles, "optimise_planes")
    speeds = _speed_grid(min_speed, max_speed, n_speeds)
    hold = _check_hold(hold_speed)
    general_solver(solver)
    vehicles, n, one = _problems(vehicles, margin, None, None, "optimise_planes")
    margins = np.broadcast_to(m, (n,))
    return _run(_plane_batch, vehicles, margins, n, one, solver, jnp.asarray(speeds), lo, hi,
                tuple(bool(b) for b in free), f, hold)


def optimise_tail(vehicles: Vehicle, margin=0.0, vertical_margin=0.05, *, max_speed, min_speed=0.5,
                  n_speeds: int = 8, shared_arm: bool = True, max_turning_diameter=None, turning_rudder=None,
                  area_bounds=(0.25, 4.0), arm_bounds=(0.25, 4.0),
                  solver: KKTNewton | AugmentedLagrangian = KKTNewton(), hold_speed: bool = False) -> TailDesign:
    """The tail designed whole (docs/sixdof.md, "Stern-plane design"): the least change of
    the rudders and the stern planes together, sum (scale - 1)^2, that gives the rudders the
    3-DOF straight-line margin `margin` (-max Re(lambda) L/U0 >= margin, the criterion of
    `remus_jax.optimise_rudder`, its Routh-Hurwitz pair), the heave-pitch block a largest
    real part <= -vertical_margin (1/s) at every speed of the grid (as `optimise_planes`),
    and optionally a steady turning diameter within `max_turning_diameter` (as
    `optimise_rudder`); for one problem or a batch.

    **Arguments:**

    - `vehicles`: one 6-DOF vehicle (its fins the nominal design) or a batch.
    - `margin` (>= 0): the rudders' margin (per body length, as `optimise_rudder`);
      `vertical_margin` (1/s, >= 0) the planes'; each one number or one per problem.
    - `max_speed`, `min_speed`, `n_speeds`: the grid of speeds (as `optimise_planes`).
    - `shared_arm`: True (default: REMUS's cruciform tail, both pairs on one arm) for one
      arm scale moving both pairs, the scales (rudder area, plane area, arm); False for
      four scales (rudder area, rudder arm, plane area, plane arm).
    - `max_turning_diameter` (body lengths, > 0, or None), `turning_rudder` (rad; default
      full rudder): the turning constraint of `optimise_rudder` (the 3-DOF steady turn).
    - `area_bounds`, `arm_bounds`: (lower, upper) on the area and the arm scales.
    - `solver`: `remus_jax.KKTNewton()` (default) or `remus_jax.AugmentedLagrangian(...)`.

    **Returns:** a `TailDesign` (scalar fields for one problem; a leading axis for a batch).

    **Raises:** `remus_jax.ParameterError` naming the field.
    """
    m, _, _, _, _ = _prepare(margin, Relative(), area_bounds, arm_bounds)
    vm = np.asarray(check("vertical_margin", vertical_margin, "must be >= 0 (1/s)", lambda v: v >= 0), dtype=float)
    check_six_dof(vehicles, "optimise_tail")
    speeds = _speed_grid(min_speed, max_speed, n_speeds)
    hold = _check_hold(hold_speed)
    if not isinstance(shared_arm, (bool, np.bool_)):
        raise ParameterError("shared_arm", "must be True or False", shared_arm)
    general_solver(solver)
    if np.ndim(vm) > 1:
        raise ParameterError("vertical_margin", "must be one number or a 1-D array of one per problem", np.shape(vm))
    per = {"margin": m} | ({"vertical_margin": vm} if np.ndim(vm) else {})
    sizes = {k: np.shape(v)[0] for k, v in per.items() if np.ndim(v) == 1}
    if len(set(sizes.values())) > 1:
        raise ParameterError(", ".join(sizes), "must agree on the number of problems", sizes)
    first = next(iter(sizes.values()), None)
    vehicles, n, one = _problems(vehicles, m if first is None else np.broadcast_to(m, (first,)),
                                 max_turning_diameter, turning_rudder, "optimise_tail")
    turns = _turn(vehicles, max_turning_diameter, turning_rudder, (n,))
    (alo, klo), (ahi, khi) = _prepare(margin, Relative(), area_bounds, arm_bounds)[1:3]
    kinds = ("area", "area", "arm") if shared_arm else ("area", "arm", "area", "arm")
    dtype = jnp.result_type(float)
    lo = np.asarray([alo if k == "area" else klo for k in kinds], dtype=dtype)
    hi = np.asarray([ahi if k == "area" else khi for k in kinds], dtype=dtype)
    per_problem = (np.broadcast_to(m, (n,)).astype(dtype), np.broadcast_to(vm, (n,)).astype(dtype), turns)
    return _run(_tail_batch, vehicles, per_problem, n, one, solver, jnp.asarray(speeds), lo, hi, bool(shared_arm),
                hold)
