"""Pseudo-arclength continuation of equilibria in one parameter, written once with JAX autodiff.

For a residual `F(x, p, args)` (x a 1-D array of n states, p a scalar parameter; the
caller writes F, every derivative comes from `jax.jacfwd`) the solution set of
`F(x, p) = 0` is, away from singular points, a curve in the (n+1)-dimensional space of
`y = (x, p)`. It is followed by the pseudo-arclength method of Keller (1977):

- **tangent**: the null vector `t` of the n x (n+1) augmented Jacobian `A = [F_x | F_p]`,
  from the bordered system `[A; t_prev^T] t = e_(n+1)`, normalised, so that its
  orientation stays continuous (`t . t_prev > 0`);
- **predictor**: `y_pred = y + ds t`;
- **corrector**: Newton (`optimistix.Newton`) on `[F(y); t . (y - y_pred)] = 0`;
- **step control**: a step is accepted when the corrector converged and the tangent turned
  by less than `max_angle`; then `ds` grows (by 1.5, up to `ds_max`) if Newton needed at
  most `fast_steps` iterations. A rejected step halves `ds`; below `ds_min` the march stops.

The whole march is one `jax.lax.while_loop` over a preallocated (max_points, n+1) buffer:
a curve is one compiled call, and `continuation` vmaps it over a batch of starts and `args`.
The method's settings (steps, tolerances, buffer sizes) are one value, `PseudoArclength(...)`.

Each point carries the eigenvalues of `F_x` (stable iff every real part is < 0) and two
test functions (Allgower & Georg 1990, ch. 8; Kuznetsov 2004, ch. 10):

- **fold** (limit point): the p-component of the oriented tangent, `t_p`, changes sign. A
  fold is located by Newton on the minimally augmented system of Govaerts (2000),
  `[F(x, p); g(x, p)] = 0`, where `g` is the last component of the solution of the
  bordered system `[[F_x, b], [c^T, 0]] [v; g] = [0; 1]` (b, c approximate left and right
  null vectors of F_x); `g = 0` exactly where F_x is singular, and `g` is differentiated
  by JAX through the linear solve.
- **branch point** (simple bifurcation): `tau = det [A; t^T]` changes sign. It is located
  by bisection of tau along the branch (pseudo-arclength between the two points, each
  evaluation a corrector solve; first derivatives only), then refined by Newton on the
  regular extended system `[F + beta psi; A^T psi; psi . psi - 1] = 0` when that
  converges nearby. At the branch point the null space of A is two-dimensional; the
  second branch starts in the null direction orthogonal to the branch's own tangent
  (`switch_branch`).
- **corner** (a non-smooth branch point): the corrector converges but the tangent still
  jumps by more than `max_angle` at the smallest step. The march crosses it and records
  it (`BranchPoint.kind == "corner"`) where the tangent lines before and after meet.

The default tolerances need float64 (`jax.config.update("jax_enable_x64", True)`); the
functions refuse to run in float32.

Where F is only once differentiable (the REMUS drag `v|v|` at v = 0, docs/continuation.md)
the corrector, the tangent, both test functions and the corners use F_x only; the fold
locator and the branch-point refinement use F_xx, with JAX's one-sided convention
(d|v|/dv = 0 at v = 0), and are exact only where F is smooth.
"""


import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import _aot
from ._errors import ParameterError
from ._validate import as_states, check_bounds_pair, check_count, check_scalar, require_float64
from ._status import Status

__all__ = [
    "Fold",
    "BranchPoint",
    "Branch",
    "PseudoArclength",
    "continuation",
    "switch_branch",
]

# How a march ends (`remus_jax.Status` codes; `Branch.status` the code, `Branch.status_name`
# its name): `p_bound` reached a bound of p (the last point lies on it); `max_points` the
# buffer of `max_points` points is full; `x_bound` the next point left the box `x_bounds`
# (it is not stored); `step_too_small` the corrector failed (or the tangent turned too far)
# at ds_min; `start_failed` no equilibrium found at the start (or no tangent there);
# `max_steps_reached` `max_steps` step attempts, accepted or rejected, were used; `closed`
# the curve came back to its first point (a closed branch). -1 while the march runs.
_ENDS = (Status.p_bound, Status.max_points, Status.closed)  # the normal ends (`Branch.ok`)
_RUNNING = -1

Residual = Callable[[jax.Array, jax.Array, Any], jax.Array]


# --------------------------------------------------------------------------------------
# Results


def _fmt(a) -> str:
    return np.array2string(np.asarray(a), precision=10, separator=", ", max_line_width=200)


class Fold(eqx.Module):
    """A fold (limit point, saddle-node) of a branch: F(x, p) = 0 with F_x singular.

    `x` (n,), `p`: the located point; `residual` the max-norm of F there; `sigma_min` the
    smallest singular value of F_x there (0 at an exact fold); `converged` whether the
    Newton solve of the minimally augmented system converged; `index` i: the fold lies
    between points i and i+1 of its branch.
    """

    x: np.ndarray
    p: float
    residual: float
    sigma_min: float
    converged: bool
    index: int

    def __repr__(self) -> str:
        return (
            f"Fold(p={self.p:.12g}, x={_fmt(self.x)}, residual={self.residual:.2e}, "
            f"sigma_min={self.sigma_min:.2e}, converged={self.converged}, index={self.index})"
        )


class BranchPoint(eqx.Module):
    """A branch point: F(x, p) = 0 with the augmented Jacobian [F_x | F_p] of rank n-1.

    `kind` is "simple" (found by a sign change of det [A; t^T], located by bisection along
    the branch and Newton on the regular extended system) or "corner" (the branch has a
    corner there, as where the REMUS turns meet x0; located where the tangent lines before
    and after the corner meet). `x` (n,), `p`: the located point; `residual` the max-norm
    of F there; `sigma_min` the smallest singular value of [F_x | F_p] there (0 at an exact
    branch point); `tangent` (n+1,) the tangent of the branch it was found on, projected
    onto the two smallest right singular vectors; `direction` (n+1,) the unit vector in
    their span orthogonal to `tangent`, along which `switch_branch` starts the other
    branch; `converged` whether the location converged (the extended system's Newton, or
    every corrector solve of the bisection); `index` i: it lies between points i and i+1
    of its branch.
    """

    x: np.ndarray
    p: float
    residual: float
    sigma_min: float
    tangent: np.ndarray
    direction: np.ndarray
    converged: bool
    index: int
    kind: str = eqx.field(default="simple", static=True)

    def __repr__(self) -> str:
        return (
            f"BranchPoint(kind={self.kind!r}, p={self.p:.12g}, x={_fmt(self.x)}, residual={self.residual:.2e}, "
            f"sigma_min={self.sigma_min:.2e}, direction={_fmt(self.direction)}, "
            f"converged={self.converged}, index={self.index})"
        )


class Branch(eqx.Module):
    """A continued branch of equilibria: m points (x_i, p_i), in the order of the march.

    `x` (m, n), `p` (m,); `tangent` (m, n+1) the unit tangents (oriented along the march);
    `eigenvalues` (m, n) of F_x (complex); `stable` (m,) whether every real part is < 0;
    `fold_test` (m,) the p-component of the tangent and `bp_test` (m,) det [F_x F_p; t^T]
    (the test functions whose sign changes mark folds and branch points); `folds` and
    `branch_points` the located singular points; `status` how the march ended (a
    `remus_jax.Status` code, an int, as every result holds it; `status_name` its name);
    `n_attempts` the number of steps tried;
    `events_truncated` whether more folds or branch points were detected than
    `max_events` and only the first were located.
    """

    x: np.ndarray
    p: np.ndarray
    tangent: np.ndarray
    eigenvalues: np.ndarray
    stable: np.ndarray
    fold_test: np.ndarray
    bp_test: np.ndarray
    folds: tuple[Fold, ...]
    branch_points: tuple[BranchPoint, ...]
    status: int
    n_attempts: int
    events_truncated: bool

    def __len__(self) -> int:
        return int(self.p.shape[0])

    @property
    def ok(self) -> bool:
        """Whether the march ended normally: on a p bound, a full buffer or a closed curve."""
        return self.status in _ENDS

    @property
    def status_name(self) -> str:
        """The name of `status` (`remus_jax.Status`), e.g. "p_bound"."""
        return Status(self.status).name

    def __repr__(self) -> str:
        m = len(self)
        lines = [f"Branch(status={self.status_name!r}, points={m}, attempts={self.n_attempts}"]
        if m:
            lines.append(
                f"  p: {self.p[0]:.10g} -> {self.p[-1]:.10g} (range {self.p.min():.10g} .. {self.p.max():.10g})"
            )
            lines.append(f"  x[0]={_fmt(self.x[0])}  x[-1]={_fmt(self.x[-1])}")
            lines.append(f"  stable points: {int(self.stable.sum())} of {m}")
        for f in self.folds:
            lines.append(f"  {f!r}")
        for b in self.branch_points:
            lines.append(f"  {b!r}")
        if self.events_truncated:
            lines.append("  (more events detected than max_events; only the first were located)")
        return "\n".join(lines) + ")"


# --------------------------------------------------------------------------------------
# Static configuration and the pieces of the method


class _Config(NamedTuple):
    # Static (hashable) settings: a change recompiles. Everything else is a traced array.
    max_points: int
    max_steps: int
    corrector_steps: int
    fast_steps: int
    tol: float
    cos_max_angle: float
    max_events: int


class _Dyn(eqx.Module):
    # Traced settings: changing them reuses the compiled march.
    ds: jax.Array
    ds_min: jax.Array
    ds_max: jax.Array
    p_lo: jax.Array
    p_hi: jax.Array
    x_lo: jax.Array
    x_hi: jax.Array


def _split(F, args):
    return lambda y: F(y[:-1], y[-1], args)


def _augmented_jacobian(F, y, args):
    """A = [F_x | F_p] at y = (x, p), n x (n+1), by forward-mode autodiff."""
    return jax.jacfwd(_split(F, args))(y)


def _tangent(F, y, t_ref, args):
    """The unit null vector of A at y oriented along t_ref: [A; t_ref^T] t = e_(n+1)."""
    A = _augmented_jacobian(F, y, args)
    rhs = jnp.zeros(y.shape[0], y.dtype).at[-1].set(1.0)
    t = jnp.linalg.solve(jnp.concatenate([A, t_ref[None]], axis=0), rhs)
    return t / jnp.linalg.norm(t), A


def _bp_test(A, t):
    """tau = det [A; t^T]: non-zero on a regular branch, changes sign at a simple branch point."""
    return jnp.linalg.det(jnp.concatenate([A, t[None]], axis=0))


def _ok(sol, y):
    return (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(y))


def _solve_on_plane(F, anchor, normal, guess, args, cfg: _Config):
    """Newton on [F(y); normal . (y - anchor)] = 0 from `guess` (the pseudo-arclength corrector)."""

    def G(y, _):
        return jnp.concatenate([_split(F, args)(y), (normal @ (y - anchor))[None]])

    sol = optx.root_find(
        G, optx.Newton(rtol=cfg.tol, atol=cfg.tol), guess, max_steps=cfg.corrector_steps, throw=False
    )
    return sol.value, _ok(sol, sol.value), sol.stats["num_steps"]


# --------------------------------------------------------------------------------------
# The march


class _Raw(eqx.Module):
    # Everything the jitted march returns (arrays only, so it vmaps).
    ys: jax.Array  # (max_points, n+1)
    ts: jax.Array  # (max_points, n+1)
    count: jax.Array
    status: jax.Array
    attempts: jax.Array
    eigenvalues: jax.Array  # (max_points, n)
    fold_test: jax.Array
    bp_test: jax.Array
    fold_y: jax.Array  # (max_events, n+1)
    fold_ok: jax.Array
    fold_valid: jax.Array
    fold_index: jax.Array
    fold_res: jax.Array
    fold_sigma: jax.Array
    bp_y: jax.Array
    bp_ok: jax.Array
    bp_valid: jax.Array
    bp_index: jax.Array
    bp_res: jax.Array
    bp_sigma: jax.Array
    bp_tangent: jax.Array
    bp_direction: jax.Array
    corner_y: jax.Array
    corner_valid: jax.Array
    corner_index: jax.Array
    corner_res: jax.Array
    corner_sigma: jax.Array
    corner_tangent: jax.Array
    corner_direction: jax.Array
    truncated: jax.Array


class _Corners(eqx.Module):
    # Non-smooth points crossed by the march (filled inside the loop).
    y: jax.Array  # (max_events, n+1) located points
    t_in: jax.Array  # (max_events, n+1) the tangent before the corner
    index: jax.Array  # (max_events,) the corner lies between points index and index+1
    count: jax.Array
    after: jax.Array  # (max_points,) point i was reached across a corner


def _corner_point(y_a, t_a, y_c, t_c):
    """Where the tangent lines y_a + s t_a and y_c + r t_c come closest (least squares).

    Both points lie within ~2 ds_min of the corner, so the error is of order ds_min^2 times
    the curvature of the two smooth pieces.
    """
    M = jnp.stack([t_a, -t_c], axis=1)
    s, r = jnp.linalg.solve(M.T @ M, M.T @ (y_c - y_a))
    return 0.5 * (y_a + s * t_a + y_c + r * t_c)


_START, _STEP, _CLIP = 0, 1, 2  # what an iteration of the march solves for


def _march(F, guess, plane, orient, args, dyn: _Dyn, cfg: _Config) -> _Raw:
    """Solve for the first point on the hyperplane plane . (y - guess) = 0, then continue.

    A plain start has plane = e_p (x0 corrected at fixed p0) and orient = direction * e_p;
    a branch switch has plane = orient = +-the second null direction. Every iteration
    solves one system [F(y); normal . (y - anchor)] = 0, so the corrector is traced once:
    the start, a pseudo-arclength step (anchor y + ds t, normal t), or the last point put
    on a crossed p bound (anchor the chord's crossing of the bound, normal e_p).
    """
    n1 = guess.shape[0]
    e_p = jnp.zeros(n1, guess.dtype).at[-1].set(1.0)
    corners = _Corners(
        y=jnp.zeros((cfg.max_events, n1), guess.dtype),
        t_in=jnp.zeros((cfg.max_events, n1), guess.dtype),
        index=jnp.zeros(cfg.max_events, jnp.int32),
        count=jnp.array(0, jnp.int32),
        after=jnp.zeros(cfg.max_points, bool),
    )
    buffer = jnp.broadcast_to(guess, (cfg.max_points, n1))
    kappa0 = jnp.array(jnp.inf, guess.dtype)  # the turn per unit step of the last accepted step
    # (i, y, t, ds, status, attempts, ys, ts, corners, kappa, mode, chord); t is the
    # reference for the orientation of the next tangent.
    carry0 = (jnp.array(0), guess, orient, dyn.ds, jnp.array(_RUNNING), jnp.array(0), buffer, buffer, corners,
              kappa0, jnp.array(_START), guess)  # fmt: skip

    def cond(c):
        return c[4] == _RUNNING

    def body(c):
        i, y, t, ds, _, attempts, ys, ts, corners, kappa, mode, chord = c
        start, step, clip = mode == _START, mode == _STEP, mode == _CLIP
        anchor = jnp.where(start, y, jnp.where(clip, chord, y + ds * t))
        normal = jnp.where(start, plane, jnp.where(clip, e_p, t))
        y_new, ok, nsteps = _solve_on_plane(F, anchor, normal, anchor, args, cfg)
        t_new, _ = _tangent(F, y_new, t, args)
        ok = ok & jnp.all(jnp.isfinite(t_new))
        turned = step & (t_new @ t < cfg.cos_max_angle)
        angle = 2 * jnp.arcsin(jnp.minimum(jnp.linalg.norm(t_new - t) / 2, 1.0))
        # A corner: the corrector converges but the tangent still jumps when the step is
        # already at ds_min, by far more than the last accepted step's turn per unit step
        # predicts. On a smooth branch the turn is about curvature * ds and shrinks with
        # the step; only a non-smooth point keeps it. Cross it and record it.
        corner = ok & turned & (ds / 2 < dyn.ds_min) & (angle > 4 * kappa * ds) & (corners.count < cfg.max_events)
        ok = ok & (~turned | corner)

        # A step beyond a p bound is not stored: the next iteration puts the point on the
        # bound, by Newton at fixed p from the chord's crossing of it.
        p_new = y_new[-1]
        outside_p = (p_new > dyn.p_hi) | (p_new < dyn.p_lo)
        beyond = ok & step & outside_p
        bound = jnp.where(p_new > dyn.p_hi, dyn.p_hi, dyn.p_lo)
        w = jnp.clip((bound - y[-1]) / jnp.where(p_new == y[-1], 1.0, p_new - y[-1]), 0.0, 1.0)
        chord_next = (y + w * (y_new - y)).at[-1].set(bound)
        accepted = ok & ~beyond & ~(start & outside_p)

        # A closed curve: the step crossed the hyperplane through the first point, near it.
        y_first, t_first = ys[0], ts[0]
        closed = (
            accepted & step & (i >= 3)
            & ((y - y_first) @ t_first < 0)
            & ((y_new - y_first) @ t_first >= 0)
            & (jnp.linalg.norm(y_new - y_first) <= 2 * ds)
        )  # fmt: skip
        y_acc = jnp.where(closed, y_first, y_new)
        t_acc = jnp.where(closed, t_first, t_new)

        outside_x = jnp.any((y_acc[:-1] < dyn.x_lo) | (y_acc[:-1] > dyn.x_hi))
        store = accepted & ~outside_x
        ys = jnp.where(store, ys.at[i].set(y_acc), ys)
        ts = jnp.where(store, ts.at[i].set(t_acc), ts)
        record = store & corner
        k = corners.count
        corners = jax.tree.map(
            lambda new, old: jnp.where(record, new, old),
            _Corners(
                y=corners.y.at[k].set(_corner_point(y, t, y_new, t_new)),
                t_in=corners.t_in.at[k].set(t),
                index=corners.index.at[k].set(i - 1),
                count=k + 1,
                after=corners.after.at[i].set(True),
            ),
            corners,
        )
        i_next = jnp.where(store, i + 1, i)
        rejected = ~start & ~ok
        grow = jnp.where(step & accepted & (nsteps <= cfg.fast_steps), 1.5, 1.0)
        ds_next = jnp.where(rejected, ds / 2, jnp.minimum(ds * grow, dyn.ds_max))
        ds_next = jnp.where(record, dyn.ds, ds_next)  # past a corner, start again from ds
        attempts = attempts + 1
        status = jnp.select(
            [
                start & ~store,
                accepted & outside_x,
                closed,
                clip & store,
                store & (i_next >= cfg.max_points),
                rejected & (ds_next < dyn.ds_min),
                attempts >= cfg.max_steps,
            ],
            [Status.start_failed, Status.x_bound, Status.closed, Status.p_bound, Status.max_points,
             Status.step_too_small, Status.max_steps_reached],
            _RUNNING,
        )
        kappa = jnp.where(step & store & ~corner, angle / ds, kappa)
        mode_next = jnp.where(beyond, _CLIP, _STEP)
        y_next, t_next = jnp.where(store, y_acc, y), jnp.where(store, t_acc, t)
        return (i_next, y_next, t_next, ds_next, status, attempts, ys, ts, corners, kappa, mode_next, chord_next)

    count, _, _, _, status, attempts, ys, ts, corners, *_ = jax.lax.while_loop(cond, body, carry0)

    # Per point: eigenvalues of F_x and the two test functions.
    def per_point(y, t):
        A = _augmented_jacobian(F, y, args)
        return jnp.linalg.eigvals(A[:, :-1]), t[-1], _bp_test(A, t)

    eigs, fold_test, bp_test = jax.vmap(per_point)(ys, ts)

    # Sign changes between consecutive points; a branch point takes precedence (at a
    # pitchfork the branch through it also turns in p).
    valid_pair = (jnp.arange(cfg.max_points - 1) + 1 < count) & ~corners.after[1:]
    bp_pair = valid_pair & (jnp.sign(bp_test[:-1]) * jnp.sign(bp_test[1:]) < 0)
    fold_pair = valid_pair & ~bp_pair & (jnp.sign(fold_test[:-1]) * jnp.sign(fold_test[1:]) < 0)
    fold_idx = jnp.nonzero(fold_pair, size=cfg.max_events, fill_value=0)[0]
    bp_idx = jnp.nonzero(bp_pair, size=cfg.max_events, fill_value=0)[0]
    slots = jnp.arange(cfg.max_events)
    fold_valid = slots < jnp.sum(fold_pair)
    bp_valid = slots < jnp.sum(bp_pair)
    truncated = (jnp.sum(fold_pair) > cfg.max_events) | (jnp.sum(bp_pair) > cfg.max_events)

    def fold_at(j):
        return _locate_fold(F, ys[j], ys[j + 1], ts[j], ts[j + 1], args, cfg)

    def bp_at(j):
        return _locate_branch_point(F, ys[j], ys[j + 1], ts[j], bp_test[j], args, cfg)

    fold_y, fold_ok, fold_res, fold_sigma = jax.vmap(fold_at)(fold_idx)
    bp_y, bp_ok, bp_res, bp_sigma, bp_t, bp_dir = jax.vmap(bp_at)(bp_idx)
    corner_res, corner_sigma, corner_t, corner_dir = jax.vmap(lambda y, t: _null_space_info(F, y, t, args))(
        corners.y, corners.t_in
    )
    return _Raw(
        ys=ys, ts=ts, count=count, status=status, attempts=attempts,
        eigenvalues=eigs, fold_test=fold_test, bp_test=bp_test,
        fold_y=fold_y, fold_ok=fold_ok, fold_valid=fold_valid, fold_index=fold_idx,
        fold_res=fold_res, fold_sigma=fold_sigma,
        bp_y=bp_y, bp_ok=bp_ok, bp_valid=bp_valid, bp_index=bp_idx, bp_res=bp_res,
        bp_sigma=bp_sigma, bp_tangent=bp_t, bp_direction=bp_dir,
        corner_y=corners.y, corner_valid=jnp.arange(cfg.max_events) < corners.count, corner_index=corners.index,
        corner_res=corner_res, corner_sigma=corner_sigma, corner_tangent=corner_t, corner_direction=corner_dir,
        truncated=truncated,
    )  # fmt: skip


def _locate_fold(F, y_a, y_b, t_a, t_b, args, cfg: _Config):
    """Newton on the minimally augmented system [F; g] = 0 (Govaerts 2000).

    Starts where the chord's p-tangent interpolates to zero; the borders b, c are the left
    and right singular vectors of F_x there for its smallest singular value.
    """
    w = t_a[-1] / (t_a[-1] - t_b[-1])
    y0 = y_a + w * (y_b - y_a)
    n = y0.shape[0] - 1
    U, _, Vh = jnp.linalg.svd(jax.jacfwd(_split(F, args))(y0)[:, :-1])
    b, c = U[:, -1], Vh[-1]
    border = jnp.concatenate(
        [jnp.concatenate([jnp.zeros((n, n), y0.dtype), b[:, None]], axis=1), jnp.append(c, 0.0)[None]], axis=0
    )
    rhs = jnp.zeros(n + 1, y0.dtype).at[-1].set(1.0)

    def H(y, _):
        Fx = jax.jacfwd(_split(F, args))(y)[:, :-1]
        M = border.at[:n, :n].set(Fx)
        g = jnp.linalg.solve(M, rhs)[-1]
        return jnp.append(_split(F, args)(y), g)

    sol = optx.root_find(H, optx.Newton(rtol=cfg.tol, atol=cfg.tol), y0, max_steps=4 * cfg.corrector_steps, throw=False)
    y = sol.value
    Fx = jax.jacfwd(_split(F, args))(y)[:, :-1]
    residual = jnp.max(jnp.abs(_split(F, args)(y)))
    sigma = jnp.linalg.svd(Fx, compute_uv=False)[-1]
    return y, _ok(sol, y), residual, sigma


_BISECTIONS = 56  # halvings of the step between the two points: below rounding for ds <= 1


def _locate_branch_point(F, y_a, y_b, t_a, tau_a, args, cfg: _Config):
    """Bisection of tau along the branch between y_a and y_b (pseudo-arclength s in [0, s_b]).

    The point at s is the corrector's solution on the hyperplane t_a . (y - y_a - s t_a) = 0,
    from the chord between the two current bracket points as the first guess (the
    corrector's Jacobian is singular at the branch point itself, so its Newton basin
    shrinks with the distance to it, and the guess must improve faster: the chord's error
    is of the order of the bracket squared). y_b is the point at s_b = t_a . (y_b - y_a).
    """
    s_b = t_a @ (y_b - y_a)

    def point(s, guess):
        anchor = y_a + s * t_a
        y, ok, _ = _solve_on_plane(F, anchor, t_a, guess, args, cfg)
        # A guess that already solves the system is kept: on a branch known exactly (a
        # trivial branch) it can sit on the branch point, where Newton's matrix is singular.
        solved = (jnp.max(jnp.abs(_split(F, args)(guess))) < cfg.tol) & (jnp.abs(t_a @ (guess - anchor)) < cfg.tol)
        y = jnp.where(solved, guess, y)
        t, A = _tangent(F, y, t_a, args)
        return y, ok | solved, _bp_test(A, t)

    def halve(_, c):
        s_lo, y_lo, s_hi, y_hi, all_ok = c
        s = 0.5 * (s_lo + s_hi)
        y, ok, tau = point(s, 0.5 * (y_lo + y_hi))
        same = jnp.sign(tau) == jnp.sign(tau_a)
        return (
            jnp.where(same, s, s_lo), jnp.where(same, y, y_lo),
            jnp.where(same, s_hi, s), jnp.where(same, y_hi, y), all_ok & ok,
        )  # fmt: skip

    c0 = (jnp.zeros_like(s_b), y_a, s_b, y_b, jnp.array(True))
    _, y_lo, _, y_hi, ok = jax.lax.fori_loop(0, _BISECTIONS, halve, c0)
    y = 0.5 * (y_lo + y_hi)  # the bracket is below rounding: its chord is on the branch
    # Near a branch point |F| is small off the branch too (the corrector's matrix is nearly
    # singular), so the bisection ends within about sqrt(tol) of it. Newton on the regular
    # extended system then pins it down; its answer is kept when it converges nearby.
    y_ref, ok_ref = _refine_branch_point(F, y, args, cfg)
    use = ok_ref & (jnp.linalg.norm(y_ref - y) <= jnp.linalg.norm(y_b - y_a))
    y = jnp.where(use, y_ref, y)
    return (y, use | ok, *_null_space_info(F, y, t_a, args))


def _refine_branch_point(F, y0, args, cfg: _Config):
    """Newton on [F + beta psi; A^T psi; psi . psi - 1] = 0 for (y, psi, beta), regular at a
    simple branch point, where psi is the left null vector of A = [F_x | F_p] and beta = 0
    (Kuznetsov 2004, ch. 10; Allgower & Georg 1990, ch. 8). Needs F_xx."""
    n1 = y0.shape[0]
    psi0 = jnp.linalg.svd(_augmented_jacobian(F, y0, args))[0][:, -1]

    def E(z, _):
        y, psi, beta = z[:n1], z[n1:-1], z[-1]
        A = _augmented_jacobian(F, y, args)
        return jnp.concatenate([_split(F, args)(y) + beta * psi, A.T @ psi, (psi @ psi - 1.0)[None]])

    z0 = jnp.concatenate([y0, psi0, jnp.zeros(1, y0.dtype)])
    sol = optx.root_find(E, optx.Newton(rtol=cfg.tol, atol=cfg.tol), z0, max_steps=4 * cfg.corrector_steps, throw=False)
    return sol.value[:n1], _ok(sol, sol.value)


def _null_space_info(F, y, t_a, args):
    """At a branch point y: max |F|, the smallest singular value of A, and the orthonormal
    pair (t1, t2) of its two-dimensional null space with t1 the projection of t_a."""
    A = _augmented_jacobian(F, y, args)
    _, sv, Vh = jnp.linalg.svd(A, full_matrices=True)
    N = Vh[-2:]  # the two-dimensional null space at a simple branch point
    coef = N @ t_a
    t1 = coef @ N
    t1 = t1 / jnp.linalg.norm(t1)
    t2 = jnp.array([-coef[1], coef[0]]) @ N
    t2 = t2 / jnp.linalg.norm(t2)
    residual = jnp.max(jnp.abs(_split(F, args)(y)))
    return residual, sv[-1], t1, t2


_march_jit = eqx.filter_jit(_march)
_RAW = jax.tree.structure(_Raw(*range(len(dataclasses.fields(_Raw)))))


@eqx.filter_jit
def _march_batch(F, guess, plane, orient, args, dyn, cfg):
    return eqx.filter_vmap(lambda g, pl, o, a: _march(F, g, pl, o, a, dyn, cfg))(guess, plane, orient, args)


# --------------------------------------------------------------------------------------
# Validation at the edge and conversion of results


def _options(solver, n, x0, *, p_bounds, x_bounds):
    """Check the problem's bounds (the solver checked itself when it was built), name the
    first bad one, and split the settings into static and traced."""
    if not isinstance(solver, PseudoArclength):
        raise ParameterError("solver", "must be a remus_jax.PseudoArclength(...)", type(solver).__name__)
    lo, hi = check_bounds_pair("p_bounds", p_bounds, positive=False)
    if x_bounds is None:
        x_lo, x_hi = np.full(n, -np.inf), np.full(n, np.inf)
    else:
        x_lo, x_hi = check_bounds_pair("x_bounds", x_bounds, positive=False, shape=(n,), finite=False)
        if x0 is not None and not np.all((x0 >= x_lo) & (x0 <= x_hi)):
            raise ParameterError("x0", "must lie within x_bounds", x0.tolist())
    s = solver
    cfg = _Config(
        max_points=s.max_points, max_steps=s.max_points * 20 if s.max_steps is None else s.max_steps,
        corrector_steps=s.corrector_steps, fast_steps=s.fast_steps, tol=s.tol,
        cos_max_angle=math.cos(s.max_angle), max_events=s.max_events,
    )  # fmt: skip
    f = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    dyn = _Dyn(ds=f(s.ds), ds_min=f(s.ds_min), ds_max=f(s.ds_max), p_lo=f(lo), p_hi=f(hi), x_lo=f(x_lo),
               x_hi=f(x_hi))
    return cfg, dyn, (lo, hi)


def _check_residual(F, x0, p0, args):
    if not callable(F):
        raise ParameterError("F", "must be a function F(x, p, args) -> array like x", type(F).__name__)
    try:
        out = jax.eval_shape(F, jnp.asarray(x0), jnp.asarray(p0, dtype=jnp.float64), args)
    except Exception as e:  # noqa: BLE001 - report any failure to trace F as a bad F
        raise ParameterError("F", f"cannot be evaluated as F(x, p, args): {type(e).__name__}: {e}") from None
    shape = getattr(out, "shape", None)
    if shape != x0.shape or not jnp.issubdtype(out.dtype, jnp.floating):
        raise ParameterError(
            "F",
            f"must return a float array of shape {x0.shape} (like x)",
            None if shape is None else (shape, str(out.dtype)),
        )


def _check_direction(direction):
    if direction not in (1, -1) or isinstance(direction, bool):
        raise ParameterError("direction", "must be +1 (increasing p) or -1", direction)
    return int(direction)


def _to_branch(raw: _Raw) -> Branch:
    r = jax.tree.map(np.asarray, raw)
    m = int(r.count)
    eigs = r.eigenvalues[:m]
    folds = tuple(
        Fold(
            x=r.fold_y[k, :-1].copy(), p=float(r.fold_y[k, -1]), residual=float(r.fold_res[k]),
            sigma_min=float(r.fold_sigma[k]), converged=bool(r.fold_ok[k]), index=int(r.fold_index[k]),
        )
        for k in range(r.fold_valid.shape[0]) if r.fold_valid[k]
    )  # fmt: skip
    bps = tuple(
        BranchPoint(
            x=r.bp_y[k, :-1].copy(), p=float(r.bp_y[k, -1]), residual=float(r.bp_res[k]),
            sigma_min=float(r.bp_sigma[k]), tangent=r.bp_tangent[k].copy(), direction=r.bp_direction[k].copy(),
            converged=bool(r.bp_ok[k]), index=int(r.bp_index[k]),
        )
        for k in range(r.bp_valid.shape[0]) if r.bp_valid[k]
    )  # fmt: skip
    corners = tuple(
        BranchPoint(
            x=r.corner_y[k, :-1].copy(), p=float(r.corner_y[k, -1]), residual=float(r.corner_res[k]),
            sigma_min=float(r.corner_sigma[k]), tangent=r.corner_tangent[k].copy(),
            direction=r.corner_direction[k].copy(), converged=True, index=int(r.corner_index[k]), kind="corner",
        )
        for k in range(r.corner_valid.shape[0]) if r.corner_valid[k]
    )  # fmt: skip
    bps = tuple(sorted(bps + corners, key=lambda b: b.index))
    code = int(r.status)
    return Branch(
        x=r.ys[:m, :-1].copy(), p=r.ys[:m, -1].copy(), tangent=r.ts[:m].copy(), eigenvalues=eigs.copy(),
        stable=np.all(eigs.real < 0, axis=-1), fold_test=r.fold_test[:m].copy(), bp_test=r.bp_test[:m].copy(),
        folds=folds, branch_points=bps, status=code,
        n_attempts=int(r.attempts), events_truncated=bool(r.truncated),
    )  # fmt: skip


def _e_p(n):
    return np.eye(n + 1)[-1]


# --------------------------------------------------------------------------------------
# Public functions


class PseudoArclength(eqx.Module):
    """The pseudo-arclength method of `continuation` and `switch_branch`, as a value: its
    step control, tolerances and buffer sizes (module docstring). Checked when built
    (a bad setting is a `remus_jax.ParameterError` naming it).

    **Arguments:**

    - `ds`: the first pseudo-arclength step, in the norm of y = (x, p); `ds_min`, `ds_max`
        its range under step control (`0 < ds_min <= ds <= ds_max`).
    - `max_points`: the size of the buffer, first point included (>= 2).
    - `max_steps`: the most step attempts, accepted or not (>= `max_points`; default None:
        20 `max_points`).
    - `tol`: the Newton tolerance (`rtol` and `atol` of `optimistix.Newton`) of the corrector
        and of the fold locator: points are equilibria with max |F| < tol.
    - `max_angle`: the largest angle (rad, in (0, pi/2]) the tangent may turn in one step; a
        larger turn rejects the step (it guards against jumping to another branch).
    - `corrector_steps`: the most Newton iterations per corrector solve (>= 2); `fast_steps`:
        a step that converged in at most this many grows `ds` by 1.5 (>= 1).
    - `max_events`: how many folds and how many branch points per branch are located (>= 1).

    `ds`, `ds_min` and `ds_max` are traced (a new value reuses the compiled march); the
    others are static (a new value recompiles).
    """

    ds: float = eqx.field(default=0.01, converter=functools.partial(check_scalar, "ds"))
    ds_min: float = eqx.field(default=1e-8, converter=functools.partial(check_scalar, "ds_min"))
    ds_max: float = eqx.field(default=0.1, converter=functools.partial(check_scalar, "ds_max"))
    max_points: int = eqx.field(default=400, converter=functools.partial(check_count, "max_points", minimum=2))
    max_steps: int | None = eqx.field(default=None, converter=lambda v: v if v is None else check_count("max_steps", v))
    tol: float = eqx.field(default=1e-10, converter=functools.partial(check_scalar, "tol"))
    max_angle: float = eqx.field(default=0.3, converter=functools.partial(check_scalar, "max_angle"))
    corrector_steps: int = eqx.field(default=12, converter=functools.partial(check_count, "corrector_steps",
                                                                             minimum=2))
    fast_steps: int = eqx.field(default=3, converter=functools.partial(check_count, "fast_steps"))
    max_events: int = eqx.field(default=8, converter=functools.partial(check_count, "max_events"))

    def __check_init__(self):
        if not self.ds > 0:
            raise ParameterError("ds", "must be > 0", self.ds)
        if not 0 < self.ds_min <= self.ds:
            raise ParameterError("ds_min", "must be > 0 and <= ds", self.ds_min)
        if not self.ds_max >= self.ds:
            raise ParameterError("ds_max", "must be >= ds", self.ds_max)
        if self.max_steps is not None and self.max_steps < self.max_points:
            raise ParameterError("max_steps", f"must be >= max_points ({self.max_points})", self.max_steps)
        if not 0 < self.tol < 1:
            raise ParameterError("tol", "must be in (0, 1)", self.tol)
        if not 0 < self.max_angle <= math.pi / 2:
            raise ParameterError("max_angle", "must be in (0, pi/2] (radians)", self.max_angle)


def continuation(
    F: Residual,
    x0,
    p0,
    args: Any = None,
    *,
    p_bounds,
    direction: int = 1,
    x_bounds=None,
    solver: PseudoArclength = PseudoArclength(),
) -> Branch | list[Branch]:
    """Follow the branch of equilibria F(x, p, args) = 0 through (x0, p0) by pseudo-arclength
    continuation, with the stability of each point, its folds and its branch points; or,
    for a batch of starts, each of their branches in one vmapped call.

    `x0` is first corrected at fixed p0 by `optimistix.Newton`; the march leaves it in the
    direction of increasing p (`direction=+1`) or decreasing p (`-1`). The march is one
    jitted `lax.while_loop`: a second call with the same F, static settings of `solver`
    and shapes reuses the compiled code, whatever x0, p0, the arrays in args, bounds and
    steps (define F once, not as a new lambda per call, and pass numbers in `args` as
    arrays: a Python number or bool there is static and recompiles when it changes). A
    failure inside the march is a status (`Branch.status`, a code), never an exception.

    **Arguments:**

    - `F`: the residual, `F(x, p, args) -> array like x`, written with `jax.numpy`; it
        must be differentiable once (twice for the fold locator).
    - `x0`: (n,) a state at or near an equilibrium at p0; or (b, n), a batch of b starts.
    - `p0`: the parameter at the start, within `p_bounds` (for a batch a number or (b,)).
    - `args`: any pytree passed to F (e.g. a vehicle); for a batch every array leaf has
        the leading axis b (e.g. a batch of vehicles, `remus_jax.stack_vehicles`).
    - `direction`: +1 or -1, the sign of dp at the start.
    - `p_bounds`: `(lo, hi)`, the range of p; a march that crosses a bound puts its last
        point on the bound (status `Status.p_bound`).
    - `x_bounds`: None or `(lo, hi)` (numbers or arrays of shape (n,)): a box for x; the
        march stops before the first point outside it (status `Status.x_bound`).
    - `solver`: a `PseudoArclength(...)`, the method's steps and tolerances.

    **Returns:** a `Branch`; for a batch a list of b `Branch`es, each with its own step
    control and status, equal to b separate calls (to rounding).

    **Raises:** `remus_jax.ParameterError` naming the field, for a bad input (before any
    tracing), and when float64 is not enabled.

    !!! cite "References"

        H. B. Keller (1977), "Numerical solution of bifurcation and nonlinear eigenvalue
        problems", in *Applications of Bifurcation Theory*, Academic Press, 359-384.
        E. L. Allgower and K. Georg (1990), *Numerical Continuation Methods*, Springer.
        W. Govaerts (2000), *Numerical Methods for Bifurcations of Dynamical Equilibria*,
        SIAM. Yu. A. Kuznetsov (2004), *Elements of Applied Bifurcation Theory*, 3rd ed.,
        Springer, ch. 10.
    """
    require_float64("continuation")
    try:
        batched = np.ndim(np.asarray(x0, dtype=float)) == 2
    except (TypeError, ValueError):
        raise ParameterError("x0", "must be an array of numbers of shape (n,) or (b, n)", x0) from None
    if batched:
        return _continuation_batch(F, x0, p0, args, p_bounds, direction, x_bounds, solver)
    x0 = as_states(x0, "x0", None, batch=False)
    p0 = check_scalar("p0", p0)
    direction = _check_direction(direction)
    cfg, dyn, (lo, hi) = _options(solver, x0.shape[0], x0, p_bounds=p_bounds, x_bounds=x_bounds)
    if not lo <= p0 <= hi:
        raise ParameterError("p0", f"must lie within p_bounds [{lo}, {hi}]", p0)
    _check_residual(F, x0, p0, args)
    n = x0.shape[0]
    guess = jnp.asarray(np.append(x0, p0))
    e_p = _e_p(n)
    # Through its exported program where F has a stable repr (a module-level value, as the
    # spiral curve's; a closure or lambda is traced as usual): remus_jax/_aot.py.
    raw = _aot.call("march", _march_jit, F, guess, jnp.asarray(e_p), jnp.asarray(direction * e_p), args, dyn, cfg,
                    out=_RAW)
    return _to_branch(raw)


def _continuation_batch(F, x0, p0, args, p_bounds, direction, x_bounds, solver) -> list[Branch]:
    x0 = np.asarray(x0, dtype=float)
    if x0.shape[0] < 1 or x0.shape[1] < 1:
        raise ParameterError("x0", "must have shape (b, n) with b, n >= 1", x0.shape)
    if not np.all(np.isfinite(x0)):
        raise ParameterError("x0", "must be finite")
    b, n = x0.shape
    try:
        p0 = np.broadcast_to(np.asarray(p0, dtype=float), (b,)).copy()
    except (TypeError, ValueError):
        raise ParameterError("p0", f"must be a number or an array of shape ({b},)", p0) from None
    if not np.all(np.isfinite(p0)):
        raise ParameterError("p0", "must be finite", p0.tolist())
    direction = _check_direction(direction)
    leaves = [x for x in jax.tree.leaves(args) if eqx.is_array_like(x)]
    if any(np.ndim(x) < 1 or np.shape(x)[0] != b for x in leaves):
        raise ParameterError("args", f"every array leaf must have the leading batch axis of size {b}")
    cfg, dyn, (lo, hi) = _options(solver, n, None, p_bounds=p_bounds, x_bounds=x_bounds)
    if not np.all((p0 >= lo) & (p0 <= hi)):
        raise ParameterError("p0", f"must lie within p_bounds [{lo}, {hi}]", p0.tolist())
    if x_bounds is not None and not np.all((x0 >= np.asarray(dyn.x_lo)) & (x0 <= np.asarray(dyn.x_hi))):
        raise ParameterError("x0", "must lie within x_bounds")
    _check_residual(F, x0[0], p0[0], jax.tree.map(lambda a: a[0] if eqx.is_array_like(a) else a, args))
    guess = jnp.asarray(np.concatenate([x0, p0[:, None]], axis=1))
    e_p = jnp.broadcast_to(jnp.asarray(_e_p(n)), (b, n + 1))
    raw = _march_batch(F, guess, e_p, direction * e_p, args, dyn, cfg)
    return [_to_branch(jax.tree.map(lambda a: a[k], raw)) for k in range(b)]


def switch_branch(
    F: Residual,
    bp: BranchPoint,
    args: Any = None,
    *,
    p_bounds,
    eps: float = 1e-3,
    x_bounds=None,
    solver: PseudoArclength = PseudoArclength(),
) -> tuple[Branch, Branch]:
    """The other branch through a branch point, followed away from it in both directions.

    At a simple branch point the null space of [F_x | F_p] is two-dimensional, spanned by
    the tangent t1 of the branch it was found on and `bp.direction` t2 orthogonal to it.
    Each new branch starts at the corrector's solution on the hyperplane
    t2 . (y - y_bp - s eps t2) = 0 (s = +1, -1) and is continued along s t2. This needs no
    second derivatives (unlike the algebraic branching equation, Keller 1977), and finds
    the second branch whenever its tangent is not t1: for a pitchfork it is t2 itself, and
    at the REMUS pitchfork, where F is only once differentiable, it is oblique to both.

    **Arguments:**

    - `F`, `args`: as for `continuation`, the same as for the branch `bp` came from.
    - `bp`: a `BranchPoint` of a `Branch`.
    - `eps`: the distance from the branch point along t2 of the first point (> 0).
    - `p_bounds` (it must contain `bp.p`), `x_bounds` and `solver`: as for `continuation`.

    **Returns:** `(plus, minus)`, the branches started along +t2 and -t2.
    """
    require_float64("continuation")
    if not isinstance(bp, BranchPoint):
        raise ParameterError("bp", "must be a BranchPoint (from Branch.branch_points)", type(bp).__name__)
    eps = check_scalar("eps", eps)
    if not eps > 0:
        raise ParameterError("eps", "must be > 0", eps)
    x_bp = as_states(bp.x, "x0", None, batch=False)
    cfg, dyn, (lo, hi) = _options(solver, x_bp.shape[0], None, p_bounds=p_bounds, x_bounds=x_bounds)
    if not lo <= bp.p <= hi:
        raise ParameterError("p_bounds", f"must contain the branch point's p = {bp.p}", (lo, hi))
    _check_residual(F, x_bp, bp.p, args)
    y_bp = np.append(x_bp, bp.p)
    t2 = np.asarray(bp.direction, dtype=float)
    out = []
    for s in (1.0, -1.0):
        guess = jnp.asarray(y_bp + s * eps * t2)
        d = jnp.asarray(s * t2)
        out.append(_to_branch(_march_jit(F, guess, d, d, args, dyn, cfg)))
    return out[0], out[1]
