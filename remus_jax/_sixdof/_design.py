"""Stern-plane design and the tail designed whole (docs/sixdof.md, "Stern-plane design").

The rudder design's problem (`remus_jax._design._rudder`) in the vertical plane: the
smallest change of the stern planes (area scale a, arm scale b, `scale_planes`) that gives
the heave-pitch block (w, q, theta) at the level trim a largest real part <= -margin (1/s)
at every speed of a grid. The constraint at each speed is the Routh-Hurwitz conditions of
the shifted cubic (`hurwitz_terms` of block + margin I, the one writing of them): three
smooth polynomials in the Jacobian's entries, > 0 exactly when every eigenvalue has real
part < -margin. The trim is inside the constraint: solved without derivatives, then one
Newton step on its equations (`_residual`) from that solution carries its first
derivatives in the scales (the implicit function theorem); the thrust -Xu|u| U^2 at
each speed, the planes' deflection unlimited (the modes of the trim the equations have).

## The solver

Sequential quadratic programming (`_sqp`): at each iterate the constraints and their
gradients (`jax.jacfwd` through the trim's Newton step); the Lagrangian's Hessian the
objective's less the multipliers times the constraints' Hessians, these by central
differences of the exact gradients (step 1e-4, each at its own trim; error about 1e-8
relative), made positive definite (its eigenvalues floored); the quadratic subproblem
over the few scales solved exactly by trying every set of at most n active rows (constraints and bounds: the
feasible candidate of least value is the optimum of a strictly convex problem), a
violated constraint's linearisation relaxed (c + G d >= (1 - theta) c, the largest theta
of 1, 0.5, 0.2, 0.1, 0.03, 0.01, 0 that is feasible) where the full one has no solution
in the trust region (which grows where only theta = 0, no step, is left);
the step kept within a trust region (a box about the iterate) and accepted where the
l1 merit function falls by a tenth of what the quadratic model predicts (the region
grown where it predicted well, shrunk where not). A rejected step is first tried again
with its second-order correction (the least-norm move back onto the linearisations of the
subproblem's active constraints, from their values at the rejected point; Nocedal and
Wright, section 15.6): along a curved active constraint the plain steps are rejected (the
Maratos effect) and the region would shrink to a crawl. A design is verified where the steps
have vanished with every constraint met at every speed (every trim solved), inside the
bounds, and the Lagrangian curved upwards along the active constraints.

## Infeasibility, shown

Where no design verifies (and every trim of it was solved), the same method solves the
max-margin problem: the largest
shift t (1/s) for which the shifted terms can all be met within the bounds (variables
(a, b, t), objective -t), from the nominal planes. A problem is `infeasible` only where
that solve verifies and its t (`max_margin`, a local maximum from the nominal planes) is
below the margin asked; where t reaches the margin the design is solved again from the
max-margin planes (a feasible start). The whole tail the same way: variables (its scales,
t), the rudders' margin and the turning constraint kept as they are (not shifted), so its
`max_margin` is the largest vertical margin with those met; where they cannot be met the
solve does not verify, and nothing is shown. Its objective is -t + 1e-4 sum (x_i - 1)^2
(`_FLAT`): the rudders hardly move the heave-pitch modes, and without the small pull to
the nominal tail the maximum would be a ridge along the rudder area, not a point.

## Status

Per problem (`remus_jax.Status`): `success` a verified design; `infeasible` the max
margin within the bounds is below the margin asked (the scales returned are the
max-margin design's); `not_converged` no design verified and infeasibility not shown,
or a trim at a grid speed failed.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _aot
from .._design._objective import AbstractObjective, Relative
from .._design._rudder import _gather, _prepare, _problems, _put, _take, _turn
from .._design._turn import TurnConstraint
from .._errors import ParameterError
from .._results import Result, finite_or_none, result_field
from .._stability import hurwitz_terms, vehicle_margin, vehicle_margin_constraints
from .._status import Status
from .._validate import check, check_count, check_scalar
from .._vehicle import Vehicle, scaled_rudder
from ._model import check_six_dof
from ._stability import HEAVE_PITCH, _block, _jac, _model_at, scaled_planes
from ._trim import _B, _DR, _DS, _T, _THETA, _free, _guess, _residual, _solve, _state, trim_model

__all__ = ["PlaneDesign", "optimise_planes", "TailDesign", "optimise_tail"]

# Every constraint is kept this far inside (the solver meets c >= _EPS).
_EPS = 1e-10
# A constraint met within this counts as met (rounding of the trims).
_MET = 1e-12
# A margin is active where the design meets it within this (1/s).
_ACTIVE = 1e-7
# SQP iterations (one evaluation of the constraints each) at most.
_ITERATIONS = 60
# The relaxations of a violated constraint's linearisation, tried together (largest feasible taken).
_THETAS = (1.0, 0.5, 0.2, 0.1, 0.03, 0.01, 0.0)
# Converged: every step component below this, relative to 1 + |x|.
_STEP_TOL = 1e-10
# Central-difference step of the constraints' Hessians (per unit scale, or 1/s for the shift).
_H = 1e-4
# The max-margin problem's shift lies in (-_SHIFT_BOUND, _SHIFT_BOUND) (1/s).
_SHIFT_BOUND = 50.0
# The whole tail's max-margin objective -t + _FLAT sum (x_i - 1)^2: the rudder area hardly
# moves the heave-pitch modes, and the small pull to the nominal tail makes the maximum
# unique (t changes by O(_FLAT^2) at a smooth maximum, not at all where constraints bind).
_FLAT = 1e-4
# Batches above this many problems are solved in chunks of it (`_chunked`).
_LARGE = 1024


# --------------------------------------------------------------------------------------
# The constraints


def _starts(vehicle, speeds, hold: bool):
    """The neutral guess of each speed's trim (`_guess`, (n_speeds, 9)): where the first
    trims start."""
    return jax.vmap(lambda U: _guess(_model_at(vehicle, U), U, hold))(speeds)


def _trims(vehicle, speeds, hold: bool, warm):
    """The level trims (planes unlimited) of a checked single vehicle at each speed,
    (n_speeds, 9) trim vectors and whether each converged: Newton (`_solve`) from `warm`
    (n_speeds, 9; B and, unless the speed is held, T the model's)."""
    free = _free(hold)
    idx = jnp.asarray(free)

    def one(U, w):
        model = _model_at(vehicle, U)
        known = w.at[_B].set(model.B) if hold else w.at[_B].set(model.B).at[_T].set(model.thrust)
        full, ok = _solve(model, U, known, known[idx], free, hold)
        return full, ok & (jnp.abs(full[_THETA]) < 0.5 * jnp.pi * (1 - 1e-6))

    return jax.vmap(one)(speeds, warm)


def _shifted_terms(vehicle, U, full, shift, hold: bool):
    """The Routh-Hurwitz terms (3,) of the heave-pitch block + shift I at the trim near
    `full` (constant, a converged trim), and the block (3, 3): one Newton step on the trim
    equations from it, so that the terms' first derivatives in the vehicle are the implicit
    function theorem's (exact at the trim)."""
    model = _model_at(vehicle, U)
    idx = jnp.asarray(_free(hold))
    full = jax.lax.stop_gradient(full)

    def fn(z):
        return _residual(full.at[idx].set(z), model, U, hold)

    z = full[idx]
    full = full.at[idx].set(z - jnp.linalg.solve(jax.jacfwd(fn)(z), fn(z)))
    block = _block(_jac(trim_model(model, full), jnp.stack(_state(full)), full[_DR], full[_DS]), HEAVE_PITCH)
    return jnp.stack(hurwitz_terms(block + shift * jnp.eye(3, dtype=block.dtype))), block


class _Problem(eqx.Module):
    """A design problem in the form `_sqp` takes. Its variables y: the scales x (`designed(
    vehicle, x)` the vehicle of them), and with `free_shift` the shift t last (the max-margin
    problem; else the shift is `margin`). Its constraints, each >= 0 (less `_EPS`): first
    `n_fixed` that do not depend on the speed (`extra(vehicle, x)`: the rudders' margin, the
    turning diameter), then three per speed of `speeds` (the shifted heave-pitch terms)."""

    vehicle: Any
    speeds: Any
    margin: Any
    extra: Any  # a function (vehicle, x) -> (n_fixed,) constraints, or None
    designed: Any = eqx.field(static=True)
    n_fixed: int = eqx.field(static=True)
    hold: bool = eqx.field(static=True)
    free_shift: bool = eqx.field(static=True, default=False)

    def split(self, y):
        return (y[:-1], y[-1]) if self.free_shift else (y, self.margin)

    def starts(self, y):
        return _starts(self.designed(self.vehicle, self.split(y)[0]), self.speeds, self.hold)

    def trims(self, y, warm):
        return _trims(self.designed(self.vehicle, self.split(y)[0]), self.speeds, self.hold, warm)

    def values(self, y, trims):
        """Every constraint (less `_EPS`) at y, the trims near `trims` (differentiable in y),
        and the heave-pitch blocks (n_speeds, 3, 3)."""
        x, shift = self.split(y)
        v = self.designed(self.vehicle, x)
        c, blocks = jax.vmap(lambda U, full: _shifted_terms(v, U, full, shift, self.hold))(self.speeds, trims)
        c = c.reshape(-1)
        if self.n_fixed:
            c = jnp.concatenate([self.extra(self.vehicle, x), c])
        return c - _EPS, blocks


def _max_real(blocks, trims_ok):
    """The largest real part of the heave-pitch eigenvalues (1/s, `jnp.linalg.eigvals` of
    the blocks) at each speed (NaN where the trim failed), minus their largest (the margin
    achieved), and the worst trim status (0: every trim solved)."""
    top = jnp.where(trims_ok, jnp.max(jnp.real(jnp.linalg.eigvals(blocks)), axis=-1), jnp.nan)
    return top, -jnp.max(top), jnp.where(trims_ok, Status.success, Status.not_converged).astype(jnp.int32)


# --------------------------------------------------------------------------------------
# Sequential quadratic programming over a few bounded variables


def _subsets(m: int, n: int) -> np.ndarray:
    """Every set of at most n of m rows as a (K, n) int array padded with -1 (the first
    row: the empty set)."""
    sets = [c for k in range(min(n, m) + 1) for c in itertools.combinations(range(m), k)]
    out = np.full((len(sets), n), -1, dtype=np.int32)
    for i, s in enumerate(sets):
        out[i, :len(s)] = s
    return out


def _qp(H, g, A, bs, subsets):
    """min 1/2 d'H d + g'd subject to A d >= b, H positive definite, for each row b of
    `bs` (T, m) (the relaxations: one matrix, several right-hand sides), by trying every
    set of at most n active rows (`subsets`): each candidate the minimum on its rows'
    equality (its KKT system, one factorisation for every b), the feasible one of least
    value the optimum (the optimum is the minimum on a set of at most n independent active
    rows, and every feasible candidate is a feasible point). Returns (d (T, n),
    multipliers (T, m), feasible (T,))."""
    n = H.shape[0]
    S = jnp.asarray(subsets)

    def candidate(s):
        use = s >= 0
        k = jnp.maximum(s, 0)
        As = jnp.where(use[:, None], A[k], 0.0)
        K = jnp.block([[H, -As.T], [As, jnp.diag(jnp.where(use, 0.0, 1.0))]])
        rhs = jnp.concatenate([jnp.broadcast_to(-g[:, None], (n, bs.shape[0])),
                               jnp.where(use[:, None], bs[:, k].T, 0.0)])
        sol = jnp.linalg.solve(K, rhs)
        return sol[:n].T, sol[n:].T

    d, lam = jax.vmap(candidate)(S)  # (K, T, n), (K, T, n)
    slack = d @ A.T - bs[None]
    tol = 1e-9 * (jnp.abs(bs)[None] + jnp.abs(d) @ jnp.abs(A).T) + 1e-15
    feasible = (jnp.all(slack >= -tol, axis=-1) & jnp.all(jnp.isfinite(d), axis=-1)
                & jnp.all(jnp.isfinite(lam), axis=-1))
    value = 0.5 * jnp.einsum("kti,ij,ktj->kt", d, H, d) + d @ g
    i = jnp.argmin(jnp.where(feasible, value, jnp.inf), axis=0)  # (T,)
    t = jnp.arange(bs.shape[0])
    use = S[i] >= 0
    mu = jax.vmap(lambda si, li, ui: jnp.zeros(A.shape[0], d.dtype).at[jnp.maximum(si, 0)].add(
        jnp.where(ui, li, 0.0)))(S[i], lam[i, t], use)
    return d[i, t], mu, feasible[i, t]


def _sqp(problem: _Problem, f, lo, hi, y0, start):
    """min f(y) s.t. problem.values(y) >= 0, lo <= y <= hi (module docstring, "The
    solver"), from y0 inside the bounds, the trims first solved from `start` (n_speeds, 9).
    One evaluation of the constraints (trims, values, gradients and Hessians) per
    iteration, at the trial point: accepted where the l1 merit function falls by at least a
    tenth of the quadratic model's prediction, the trust region (a box of half-width
    `delta` about the iterate, inside the bounds) grown where the model predicted well and
    shrunk where it did not. Returns (y, verified, iterations, the heave-pitch blocks at y
    (n_speeds, 3, 3), trims converged)."""
    n = y0.shape[0]
    dtype = y0.dtype
    eye = jnp.eye(n, dtype=dtype)
    grad_f, hess_f = jax.grad(f), jax.hessian(f)
    thetas = jnp.asarray(_THETAS, dtype)
    m = problem.n_fixed + 3 * problem.speeds.shape[0]
    n_speeds = problem.speeds.shape[0]
    subsets = _subsets(m + 2 * n, n)

    def local(y, warm):
        """The trims at y from `warm`, the constraints c (m,), their gradients G (m, n),
        dG (n, m, n) (dG[j] the central difference of G along y_j: the constraints'
        Hessians) and the heave-pitch blocks."""
        def cg(yy):
            trims, ok = problem.trims(yy, warm)

            def both(z):
                out = problem.values(z, trims)
                return out[0], out

            G, (c, blocks) = jax.jacfwd(both, has_aux=True)(yy)
            return trims, jnp.all(ok), c, G, blocks

        # y and y +- _H e_j, each at its own trims (solved from `warm`): one vmapped call.
        trims, ok, c, G, blocks = jax.vmap(cg)(jnp.concatenate([y[None], y + _H * eye, y - _H * eye]))
        return trims[0], ok[0], c[0], G[0], (G[1:n + 1] - G[n + 1:]) / (2 * _H), blocks[0]

    def violation(c):
        return jnp.sum(jnp.maximum(0.0, -c))

    def step(y, c, G, dG, mu, rho, delta):
        """The QP step at y within the trust region: (d, multipliers, feasible unrelaxed,
        rho, the model's predicted fall of the merit)."""
        H = hess_f(y) - jnp.einsum("i,jik->jk", mu, dG)
        w, V = jnp.linalg.eigh(0.5 * (H + H.T))
        Hp = (V * jnp.maximum(w, 1e-8 * jnp.maximum(1.0, jnp.max(jnp.abs(w))))) @ V.T
        gf = grad_f(y)
        A = jnp.concatenate([G, eye, -eye])
        low, high = jnp.maximum(lo, y - delta), jnp.minimum(hi, y + delta)

        bs = jax.vmap(lambda theta: jnp.concatenate([jnp.where(c < 0, -theta * c, -c), low - y, y - high]))(thetas)
        ds, mus, feasible = _qp(Hp, gf, A, bs, subsets)
        j = jnp.argmax(feasible)
        d, mu_new = ds[j], mus[j][:m]
        mu_new = jnp.where(jnp.all(jnp.isfinite(mu_new)), mu_new, mu)
        rho = jnp.maximum(rho, 1.5 * jnp.max(mu_new) + 1e-12)
        predicted = -(gf @ d + 0.5 * d @ Hp @ d) + rho * (violation(c) - violation(c + G @ d))
        return d, mu_new, feasible[0], rho, predicted, j == thetas.shape[0] - 1

    zero_c = (jnp.zeros(m, dtype), jnp.zeros((m, n), dtype), jnp.zeros((n, m, n), dtype),
              jnp.zeros((n_speeds, 3, 3), dtype))

    def body(s):
        k = s["k"]
        first = k == 0
        p = jnp.where(first, s["y"], s["y"] + s["d"])
        trims, ok, c, G, dG, blocks = local(p, s["trims"])
        finite = ok & jnp.all(jnp.isfinite(c)) & jnp.all(jnp.isfinite(G)) & jnp.all(jnp.isfinite(dG))
        merit_p = f(p) + s["rho"] * violation(c)
        near = jnp.max(jnp.abs(s["d"]) / (1.0 + jnp.abs(s["y"]))) <= 1e-6  # Newton's region: the full step
        ratio = (s["merit"] - merit_p) / jnp.maximum(s["predicted"], 1e-300)
        accept = finite & (first | (ratio >= 0.1) | near)
        keep = lambda new, old: jnp.where(accept, new, old)  # noqa: E731
        y, c_trial = keep(p, s["y"]), c
        trims, c, G, dG, blocks = (keep(trims, s["trims"]), keep(c, s["c"]), keep(G, s["G"]), keep(dG, s["dG"]),
                                   keep(blocks, s["blocks"]))
        size = jnp.max(jnp.abs(s["d"]))
        # A rejected step (not itself corrected) is tried once more with its second-order
        # correction: the least-norm move back onto the linearisations of the constraints
        # active in its quadratic subproblem (multiplier > 0), from their values at the
        # trial point; the trust region and the predicted fall stay those of the step.
        soc = ~first & ~accept & finite & ~s["soc"]
        active = s["mu"] > 0
        second = jnp.where(active, c_trial - (s["c"] + s["G"] @ s["d"]), 0.0)
        corrected = jnp.clip(y + s["d"] - jnp.linalg.pinv(jnp.where(active[:, None], s["G"], 0.0)) @ second,
                             lo, hi) - y
        corrected = jnp.where(jnp.all(jnp.isfinite(corrected)), corrected, s["d"])
        # (blocked: no relaxation but the last had a solution in the region, no step: grow it)
        delta = jnp.where(first | soc, s["delta"],
                          jnp.where(s["blocked"] | (accept & (ratio >= 0.75)), 2.0 * s["delta"],
                                    jnp.where(accept, s["delta"], 0.25 * size)))
        delta = jnp.minimum(delta, 4.0)
        d, mu, feasible, rho, predicted, blocked = step(y, c, G, dG, s["mu"], s["rho"], delta)
        d = jnp.where(soc, corrected, d)
        mu, rho, predicted = (jnp.where(soc, s["mu"], mu), jnp.where(soc, s["rho"], rho),
                              jnp.where(soc, s["predicted"], predicted))
        small = ~soc & (jnp.max(jnp.abs(d) / (1.0 + jnp.abs(y))) <= _STEP_TOL)
        ok_y = keep(ok, s["ok"])
        done = feasible & small & ok_y & jnp.all(c >= -_MET)
        return dict(k=k + 1, y=y, d=d, trims=trims, ok=ok_y, c=c, G=G, dG=dG, blocks=blocks, mu=mu, rho=rho,
                    delta=delta, merit=f(y) + rho * violation(c), predicted=predicted, blocked=blocked, done=done,
                    stuck=(~first & ~accept & ~soc & (delta < 1e-14)) | (first & ~finite), soc=soc)

    init = dict(k=jnp.asarray(0, jnp.int32), y=y0, d=jnp.zeros(n, dtype), trims=start, ok=jnp.asarray(False),
                c=zero_c[0], G=zero_c[1], dG=zero_c[2], blocks=zero_c[3], mu=jnp.zeros(m, dtype),
                rho=jnp.asarray(1.0, dtype), delta=jnp.asarray(0.25, dtype), merit=jnp.asarray(0.0, dtype),
                predicted=jnp.asarray(0.0, dtype), blocked=jnp.asarray(False), done=jnp.asarray(False),
                stuck=jnp.asarray(False), soc=jnp.asarray(False))
    s = jax.lax.while_loop(lambda s: (s["k"] < _ITERATIONS) & ~s["done"] & ~s["stuck"], body, init)
    y, c, G, dG, mu = s["y"], s["c"], s["G"], s["dG"], s["mu"]
    # Verified: converged inside the bounds, every constraint met, and the Lagrangian curved
    # upwards along the active rows (constraints with a multiplier, bounds reached).
    inside = jnp.all((y >= lo) & (y <= hi))
    bound = jnp.concatenate([jnp.where((y <= lo)[:, None], eye, 0.0), jnp.where((y >= hi)[:, None], eye, 0.0)])
    rows = jnp.concatenate([jnp.where((mu > 0)[:, None], G, 0.0), bound])
    P = eye - jnp.linalg.pinv(rows) @ rows
    H = hess_f(y) - jnp.einsum("i,jik->jk", mu, dG)
    curved = jnp.all(jnp.linalg.eigvalsh(P @ (0.5 * (H + H.T)) @ P + (eye - P)) > 0)
    verified = s["done"] & inside & jnp.all(c >= -_MET) & s["ok"] & curved & jnp.all(jnp.isfinite(y))
    return y, verified, s["k"], s["blocks"], s["ok"]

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
    `max_margin` the largest margin reachable within the bounds (1/s, by the max-margin
    solve) where it was computed (no design verified at first), else NaN; `iterations`
    the SQP iterations; `status` (module docstring of `remus_jax._sixdof._design`).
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
    max_margin: Any
    iterations: Any = result_field()
    status: Any = result_field(status=True)


def _planes_of(vehicle, x):
    return scaled_planes(vehicle, x[0], x[1])


def _plane_problem(vehicle, margin, speeds, hold, free_shift=False):
    return _Problem(vehicle=vehicle, speeds=speeds, margin=margin, extra=None, designed=_planes_of, n_fixed=0,
                    hold=hold, free_shift=free_shift)


def _plane_result(vehicle, speeds, x, f, margin, iterations, max_margin, blocks, trims_ok, verified):
    """The PlaneDesign of the scales x (status `success` where verified and feasible, else
    the trims' failure or `not_converged`) and whether it is feasible."""
    designed = _planes_of(vehicle, x)
    top, achieved, trims = _max_real(blocks, trims_ok)
    feasible = (trims == Status.success) & (achieved >= margin - 1e-9)
    result = PlaneDesign(
        area_scale=x[0], arm_scale=x[1], area=designed.planes.area, arm=designed.planes.arm, objective=f(x),
        margin=jnp.asarray(margin, x.dtype), speeds=speeds, max_real=top, margin_achieved=achieved,
        feasible=feasible, active=jnp.abs(top + margin) <= _ACTIVE, max_margin=jnp.asarray(max_margin, x.dtype),
        iterations=jnp.asarray(iterations, jnp.int32), status=_status(trims, verified & feasible))
    return result, feasible


def _status(trims, ok):
    """The trims' status where one failed, else `success` where `ok`, else `not_converged`."""
    return jnp.where(trims != Status.success, trims,
                     jnp.where(ok, Status.success, Status.not_converged)).astype(jnp.int32)


@eqx.filter_jit
def _plane_batch(vehicles, margins, starts, max_margins, speeds, lo, hi, f, hold):
    """The designs of a batch (`_sqp` from `starts`): (PlaneDesign, verified)."""
    def one(v, m, x0, mm):
        problem = _plane_problem(v, m, speeds, hold)
        x, verified, k, blocks, trims_ok = _sqp(problem, f, lo, hi, x0, problem.starts(x0))
        result, feasible = _plane_result(v, speeds, x, f, m, k, mm, blocks, trims_ok, verified)
        return result, verified & feasible

    return jax.vmap(one)(vehicles, margins, starts, max_margins)


def _max_margin(problem: _Problem, objective, lo, hi):
    """The max-margin problem's solve (module docstring, "Infeasibility, shown") from the
    nominal scales and the shift -1 1/s (met by them unless unstable beyond it), the shift
    within +-`_SHIFT_BOUND`: (the scales, verified, iterations, blocks, trims converged)."""
    bound = jnp.asarray([_SHIFT_BOUND], lo.dtype)
    y0 = jnp.concatenate([jnp.ones_like(lo), -jnp.ones(1, lo.dtype)])
    y, verified, k, blocks, trims_ok = _sqp(problem, objective, jnp.concatenate([lo, -bound]),
                                            jnp.concatenate([hi, bound]), y0, problem.starts(y0))
    return y[:-1], verified, k, blocks, trims_ok


def _shown(result, margin, verified, trims_ok):
    """The max-margin design's result with its `max_margin` (NaN where the solve did not
    verify) and `infeasible` where that is below `margin`; and the max margin."""
    top = jnp.where(verified, result.margin_achieved, jnp.nan)
    shown = verified & trims_ok & (result.margin_achieved < margin - 1e-9)
    status = jnp.where(shown, Status.infeasible, result.status).astype(jnp.int32)
    return eqx.tree_at(lambda r: (r.max_margin, r.status), result, (top, status)), top


@eqx.filter_jit
def _plane_max_margin_batch(vehicles, margins, speeds, lo, hi, f, hold):
    """The max-margin designs of a batch (module docstring, "Infeasibility, shown"):
    (PlaneDesign of the max-margin planes, `infeasible` where shown, the planes (n, 2),
    the max margin (n,; NaN where the solve did not verify), verified (n,))."""
    def one(v, m):
        x, verified, k, blocks, trims_ok = _max_margin(_plane_problem(v, m, speeds, hold, free_shift=True),
                                                       lambda y: -y[-1], lo, hi)
        result, _ = _plane_result(v, speeds, x, f, m, k, jnp.nan, blocks, trims_ok, jnp.asarray(False))
        result, top = _shown(result, m, verified, trims_ok)
        return result, x, top, verified

    return jax.vmap(one)(vehicles, margins)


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
    `max_turning_diameter` (inf: not constrained); `feasible`; `max_margin` the largest
    vertical margin (1/s) reachable within the bounds with the rudders' margin and the
    turning constraint met (the max-margin solve, module docstring "Infeasibility, shown")
    where it was computed (no design verified at first), else NaN; `iterations` the SQP
    iterations; `status` `success` (a verified design), `infeasible` (`max_margin` below
    the vertical margin asked: the scales returned are the max-margin design's),
    `not_converged` (none verified and infeasibility not shown) or a trim's failure.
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
    max_margin: Any = result_field()
    iterations: Any = result_field()
    status: Any = result_field(status=True)


def _tail_problem(vehicle, margin, vertical_margin, turn, speeds, shared, hold, free_shift=False):
    designed = _tail_shared if shared else _tail_separate
    extra = _TailConstraints(margin=margin, turn=turn, designed=designed)
    return _Problem(vehicle=vehicle, speeds=speeds, margin=vertical_margin, extra=extra, designed=designed,
                    n_fixed=2 + int(turn.constrained), hold=hold, free_shift=free_shift)


def _tail_result(vehicle, x, margin, vertical_margin, turn, speeds, shared, iterations, max_margin, blocks, trims_ok,
                 verified):
    """The TailDesign of the scales x (status as `_plane_result`'s) and whether it is feasible."""
    designed = _tail_shared if shared else _tail_separate
    v = designed(vehicle, x)
    top, achieved, trims = _max_real(blocks, trims_ok)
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
        max_margin=jnp.asarray(max_margin, dtype), iterations=jnp.asarray(iterations, jnp.int32),
        status=_status(trims, verified & feasible))
    return result, feasible


def _tail_design(vehicle, margin, vertical_margin, turn, x0, max_margin, speeds, lo, hi, shared, hold):
    problem = _tail_problem(vehicle, margin, vertical_margin, turn, speeds, shared, hold)
    x, verified, k, blocks, trims_ok = _sqp(problem, _relative, lo, hi, x0, problem.starts(x0))
    result, feasible = _tail_result(vehicle, x, margin, vertical_margin, turn, speeds, shared, k, max_margin, blocks,
                                    trims_ok, verified)
    return result, verified & feasible


@eqx.filter_jit
def _tail_batch(vehicles, per_problem, starts, max_margins, speeds, lo, hi, shared, hold):
    """The whole-tail designs of a batch (`_sqp` from `starts`): (TailDesign, verified)."""
    margins, vertical_margins, turns = per_problem
    return jax.vmap(lambda v, m, vm, t, x0, mm: _tail_design(v, m, vm, t, x0, mm, speeds, lo, hi, shared, hold))(
        vehicles, margins, vertical_margins, turns, starts, max_margins)


@eqx.filter_jit
def _tail_max_margin_batch(vehicles, per_problem, speeds, lo, hi, shared, hold):
    """The max-margin whole tails of a batch (module docstring, "Infeasibility, shown"):
    the largest shift t of the heave-pitch terms with the rudders' margin and the turning
    constraint met, within the bounds. (TailDesign of the max-margin tail, `infeasible`
    where shown, its scales (n, n_scales), the max margin (n,; NaN where the solve did not
    verify), verified (n,))."""
    margins, vertical_margins, turns = per_problem

    def one(v, m, vm, t):
        x, verified, k, blocks, trims_ok = _max_margin(
            _tail_problem(v, m, vm, t, speeds, shared, hold, free_shift=True),
            lambda y: _FLAT * _relative(y[:-1]) - y[-1], lo, hi)
        result, _ = _tail_result(v, x, m, vm, t, speeds, shared, k, jnp.nan, blocks, trims_ok, jnp.asarray(False))
        result, top = _shown(result, vm, verified, trims_ok)
        return result, x, top, verified

    return jax.vmap(one)(vehicles, margins, vertical_margins, turns)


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


def _chunked(run, tree, idx):
    """`run(*items)` of items `idx` of a batch (numpy), in chunks of at most `_LARGE`
    problems, each padded as `_take` (a power of two: few shapes compile), the outputs
    joined: one program for every chunk of a large batch, whose vmapped loops then run as
    long as each chunk's slowest problem rather than the whole batch's."""
    outs = [_head(run(*_take(tree, part)), part.size) for part in np.split(idx, range(_LARGE, idx.size, _LARGE))]
    return outs[0] if len(outs) == 1 else jax.tree.map(lambda *a: jnp.concatenate(a), *outs)


def _head(tree, n: int):
    """The first `n` problems of a padded batch's outputs."""
    return jax.tree.map(lambda a: a[:n], tree)


def _outs(kind):
    """The output structures of a kind's design and max-margin programs (for `_aot.call`,
    known without tracing): (result, verified) and (result, scales, max margin, verified)."""
    blank = kind(**{f.name: 0 for f in dataclasses.fields(kind)})
    return jax.tree.structure((blank, 0)), jax.tree.structure((blank, 0, 0, 0))


def _design_all(name, batch, max_margin_batch, problems, margins, n: int, n_scales: int, statics):
    """Every problem of a batch designed (`batch(*problems, starts, max_margins, *statics)`
    from the nominal scales), the max-margin solve (`max_margin_batch(*problems,
    *statics)`) where none verified, and the design solved again from the max-margin
    scales where those reach `margins` (module docstring, "Infeasibility, shown"). Both
    programs run through `remus_jax._aot` (exported once where the CLI's cache is on, as
    `name` and `name + "_max"`)."""
    dtype = margins.dtype
    starts, unknown = np.ones((n, n_scales), dtype=dtype), np.full(n, np.nan, dtype=dtype)
    out, out_max = _outs(PlaneDesign if name == "plane6" else TailDesign)

    def designs(idx):
        return _chunked(lambda *items: _aot.call(name, batch, *items, *statics, out=out),
                        (*problems, starts, unknown), idx)

    result, ok = designs(np.arange(n))
    # (where a trim failed at the design, the trim branch is the trouble, not the margin: no max-margin solve)
    redo = np.flatnonzero(~np.asarray(ok) & np.all(np.isfinite(np.asarray(result.max_real)), axis=-1))
    if redo.size:
        best, x, top, verified = _chunked(
            lambda *items: _aot.call(name + "_max", max_margin_batch, *items, *statics, out=out_max), problems, redo)
        result = _put(result, redo, best)
        reach = np.asarray(verified) & (np.asarray(top) >= margins[redo])
        again = redo[reach]
        if again.size:  # a design exists: solved again from the max-margin scales (a feasible start)
            starts[again], unknown[again] = np.asarray(x)[reach], np.asarray(top)[reach]
            result = _put(result, again, designs(again)[0])
    return result


def optimise_planes(vehicles: Vehicle, margin=0.05, *, max_speed, min_speed=0.5, n_speeds: int = 8,
                    objective: AbstractObjective = Relative(), area_bounds=(0.25, 4.0), arm_bounds=(0.25, 4.0),
                    hold_speed: bool = False) -> PlaneDesign:
    """The minimal stern-plane change (area scale a, arm scale b, `scale_planes`) that gives
    the heave-pitch block (w, q, theta) at the level trim a largest real part <= -margin
    (1/s) at every speed of linspace(min_speed, max_speed, n_speeds) (docs/sixdof.md,
    "Stern-plane design"): the Routh-Hurwitz conditions of the shifted cubic at each speed,
    the trim inside them (implicit function theorem), solved by sequential quadratic
    programming (module docstring of `remus_jax._sixdof._design`); for one problem or a
    batch (one vmapped, jitted call).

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

    **Returns:** a `PlaneDesign` (scalar fields for one problem; a leading axis for a
    batch). Where no design verifies, the max-margin solve gives `max_margin`; a problem
    is `infeasible` only where that is below `margin` (its scales then the max-margin
    planes', finite, `feasible` False).

    **Raises:** `remus_jax.ParameterError` naming the field.
    """
    m, lo, hi, free, f = _prepare(margin, objective, area_bounds, arm_bounds)
    lo, hi = np.where(free, lo, 1.0).astype(lo.dtype), np.where(free, hi, 1.0).astype(hi.dtype)
    check_six_dof(vehicles, "optimise_planes")
    speeds = jnp.asarray(_speed_grid(min_speed, max_speed, n_speeds))
    hold = _check_hold(hold_speed)
    vehicles, n, one = _problems(vehicles, margin, None, None, "optimise_planes")
    margins = np.broadcast_to(m, (n,)).astype(lo.dtype)

    result = _design_all("plane6", _plane_batch, _plane_max_margin_batch, (vehicles, margins), margins, n, 2,
                         (speeds, lo, hi, f, hold))
    return _gather(result, 0) if one else result


def optimise_tail(vehicles: Vehicle, margin=0.0, vertical_margin=0.05, *, max_speed, min_speed=0.5,
                  n_speeds: int = 8, shared_arm: bool = True, max_turning_diameter=None, turning_rudder=None,
                  area_bounds=(0.25, 4.0), arm_bounds=(0.25, 4.0), hold_speed: bool = False) -> TailDesign:
    """The tail designed whole (docs/sixdof.md, "Stern-plane design"): the least change of
    the rudders and the stern planes together, sum (scale - 1)^2, that gives the rudders the
    3-DOF straight-line margin `margin` (-max Re(lambda) L/U0 >= margin, the criterion of
    `remus_jax.optimise_rudder`, its Routh-Hurwitz pair), the heave-pitch block a largest
    real part <= -vertical_margin (1/s) at every speed of the grid (as `optimise_planes`),
    and optionally a steady turning diameter within `max_turning_diameter` (as
    `optimise_rudder`); for one problem or a batch, by the SQP of `optimise_planes`.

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

    **Returns:** a `TailDesign` (scalar fields for one problem; a leading axis for a batch).
    Where no design verifies, the max-margin solve (the largest vertical margin with the
    rudders' margin and the turning constraint met, within the bounds) gives `max_margin`;
    a problem is `infeasible` only where that is below `vertical_margin` (its scales then
    the max-margin tail's), and a solve that does not verify leaves it `not_converged`.

    **Raises:** `remus_jax.ParameterError` naming the field.
    """
    m, (alo, klo), (ahi, khi), _, _ = _prepare(margin, Relative(), area_bounds, arm_bounds)
    vm = np.asarray(check("vertical_margin", vertical_margin, "must be >= 0 (1/s)", lambda v: v >= 0), dtype=float)
    check_six_dof(vehicles, "optimise_tail")
    speeds = jnp.asarray(_speed_grid(min_speed, max_speed, n_speeds))
    hold = _check_hold(hold_speed)
    if not isinstance(shared_arm, (bool, np.bool_)):
        raise ParameterError("shared_arm", "must be True or False", shared_arm)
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
    kinds = ("area", "area", "arm") if shared_arm else ("area", "arm", "area", "arm")
    dtype = jnp.result_type(float)
    lo = np.asarray([alo if k == "area" else klo for k in kinds], dtype=dtype)
    hi = np.asarray([ahi if k == "area" else khi for k in kinds], dtype=dtype)
    vms = np.broadcast_to(vm, (n,)).astype(dtype)
    per_problem = (np.broadcast_to(m, (n,)).astype(dtype), vms, turns)
    result = _design_all("tail6", _tail_batch, _tail_max_margin_batch, (vehicles, per_problem), vms, n, lo.shape[0],
                         (speeds, lo, hi, bool(shared_arm), hold))
    return _gather(result, 0) if one else result
