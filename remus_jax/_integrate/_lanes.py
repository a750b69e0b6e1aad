"""The "lanes" integrator: every trajectory of a batch with its own adaptive Tsit5 step,
all advanced together in a structure-of-arrays layout.

Built from diffrax's pieces and made step for step identical to
`diffrax.diffeqsolve(ODETerm(f), Tsit5(), stepsize_controller=PIDController(rtol, atol),
dt0=None)` for each trajectory:

- the Runge-Kutta step is Tsit5 with diffrax's own tableau (`diffrax.Tsit5.tableau`),
  first-same-as-last, written out over the components so that each stage is a handful of
  elementwise operations on arrays of one component of every trajectory;
- the first step is the one `diffeqsolve(..., dt0=None)` takes (0.01 s: diffeqsolve
  wraps the term for the direction of time, and `PIDController.init` then skips its
  Hairer-Norsett-Wanner selection, which applies to a plain `ODETerm` only);
- the step-size rule is `PIDController.adapt_step_size`'s integral controller, restated
  elementwise (safety 0.9; a step is kept when the RMS norm of `y_error / (atol + rtol
  max(|y0|, |y1|))` is < 1; the factor `0.9 err^(-1/5)` is clipped to [1, 10] for a kept
  step and to [0.2, 0.9] for a rejected one; a NaN error counts as infinite), with
  diffrax's clipping of the last step onto t1 (within 100 ULP).

Why restated rather than called: the vmapped `Tsit5().step` (its stages in an inner
`while_loop`) and the vmapped `PIDController.adapt_step_size` were both measured to be
markedly slower in this loop (docs/performance.md, "Phase portraits"). tests/test_lanes.py checks
that the step-size decision and the Tsit5 step are bitwise diffrax's on the same inputs,
and that whole trajectories (forwards, backwards, in a current) take the same accepted
and rejected steps as `diffeqsolve`, their accepted step times equal to 1e-12 when
`lanes_final` is compiled as one program, as every caller here compiles
it. (Run eagerly, its first vector-field evaluation executes op by op outside the loop,
rounds differently from a fused program, and the error estimate, a small difference of
stage increments, amplifies that rounding into a relative 1e-9 of the next step.)

Compaction: trajectories end at very different times (tails, events, their own t1),
and a lane that is done is still computed while the loop runs. So the loop runs at the
batch's width until at most a quarter of its lanes are still running, gathers those into
a loop a quarter as wide, and so on down to `COMPACT_MIN` lanes (`compact_widths`); the
finished lanes are written back in their places. Each lane's arithmetic does not depend
on its neighbours, so the results are those of one loop over all lanes: bitwise in the
tests (tests/test_lanes.py: tails, events, saves, at small and at a portrait's widths),
otherwise to rounding, since XLA may compile an elementwise operation of a narrower loop
differently (the RMS norm as a dot over the components did: it is a sum in order now;
a Monte Carlo of 1,024 samples in per-sample currents still differs in a few final
positions by 1e-14 m).

Beyond diffrax: a trajectory whose velocities leave `bound` is stopped (status 4), one
whose vector field stops being finite is stopped (status 2), one whose step size
underflows (no progress possible) is stopped (status 3), and with linear tails a
trajectory that enters the ball of a stable equilibrium is finished in closed form.

For manoeuvres (remus_jax._manoeuvre): each trajectory may carry its own arguments
(`args`, for example its rudder program) and vector field, its own end time `t1`,
and a terminal event, a function of the state whose first sign change stops the
trajectory there; the crossing is located after the loop by Newton's method
(bisection where it fails) on the step's own dense output
(diffrax's `Tsit5` interpolation of the stages), as diffrax's `Event` with a root
finder does.
"""

from __future__ import annotations

import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from .._current import CalmWater
from .._errors import ParameterError
from .._misc import pad_to_multiple, pad_tree_to_multiple
from ._field import ModelField
from ._status import LEFT_BOUNDS, MAX_STEPS, NON_FINITE, SOLVER_FAILED, SUCCESS
from ._tails import ball, linear_tail, path_tail

__all__ = ["lanes_final"]

_TABLEAU = diffrax.Tsit5.tableau
_A = tuple(tuple(float(x) for x in row) for row in _TABLEAU.a_lower)
_B_ERR = tuple(float(x) for x in _TABLEAU.b_error)
_C = tuple(float(x) for x in _TABLEAU.c)
# The tableau's rows embedded in a 7 x 7 lower-triangular matrix, as diffrax embeds them.
_A_FULL = np.zeros((7, 7))
for _i, _row in enumerate(_TABLEAU.a_lower):
    _A_FULL[_i + 1, : _i + 1] = _row
_SOLVER = diffrax.Tsit5()
# diffrax.PIDController's defaults (pcoeff 0, icoeff 1, dcoeff 0: an integral controller).
_SAFETY, _FACTORMIN, _FACTORMAX = 0.9, 0.2, 10.0
# 1 / error order: diffrax's exponent (icoeff + pcoeff + dcoeff) / error_order.
_INV_ORDER = 1.0 / 5


class _NotAnODETerm(diffrax.AbstractTerm):
    # Stands for diffeqsolve's WrapTerm when asking PIDController.init for the first step.
    def vf(self, t, y, args):
        raise NotImplementedError

    def contr(self, t0, t1, **kwargs):
        raise NotImplementedError

    def prod(self, vf, control):
        raise NotImplementedError


def tsit5_step(field, t0, h, y, f0, *, stages=False):
    """One Tsit5 step of the structure-of-arrays state `y` (a tuple of components) from
    `t0` by `h`, as diffrax's `AbstractRungeKutta.step` computes it: the stage increments
    k_j = f_j h kept in a buffer of all seven stages (zeros where not yet computed) and
    combined by a dot product with the tableau's rows (the same operations, in the same
    order, as diffrax's `vector_tree_dot`); first same as last. `f0` = field(t0, y).

    **Returns:** `(y1, y_error, f1)`, f1 = field(t0 + h, y1); with `stages`, also the
    seven stage increments (a tuple over stages of tuples over components), what
    diffrax's Tsit5 interpolation of the step takes.
    """
    n = len(y)
    dot = lambda w, k: jnp.tensordot(w, k, axes=1, precision=jax.lax.Precision.HIGHEST)  # noqa: E731
    ks = [jnp.zeros((7,) + jnp.shape(c), jnp.result_type(c)).at[0].set(c * h) for c in f0]
    for i in range(6):
        row = jnp.asarray(_A_FULL[i + 1], ks[0].dtype)
        yi = tuple(y[d] + dot(row, ks[d]) for d in range(n))
        f = field(t0 + _C[i] * h, yi)
        ks = [ks[d].at[i + 1].set(f[d] * h) for d in range(n)]
    # The last stage is at the new state (a_lower[5] are the solution's weights).
    y_err = tuple(dot(jnp.asarray(_B_ERR, ks[0].dtype), ks[d]) for d in range(n))
    if stages:  # per stage, per component: the increments diffrax's interpolation takes
        return yi, y_err, f, tuple(tuple(ks[d][j] for d in range(n)) for j in range(7))
    return yi, y_err, f


def tsit5_weights(theta):
    """The weights b_1..b_7(theta) of diffrax's Tsit5 interpolation at the fractions
    `theta` of a step, shape (7,) + theta.shape: diffrax's own polynomials, read off by
    interpolating the unit stages (so y(theta) = y0 + sum_j b_j k_j)."""
    unit = diffrax.Tsit5.interpolation_cls(t0=0.0, t1=1.0, y0=jnp.zeros(7, jnp.result_type(theta)), y1=None,
                                           k=jnp.eye(7, dtype=jnp.result_type(theta)))
    flat = jnp.ravel(theta)
    return jax.vmap(unit.evaluate)(flat).T.reshape((7,) + jnp.shape(theta))


def dense_state(t_a, h, y_a, ks, t):
    """The state at `t` inside the step from `t_a` by `h` (elementwise: one trajectory's
    scalars or a batch's (n,) components), by diffrax's Tsit5 interpolation of the
    step's stage increments `ks` (a tuple over stages of tuples over components)."""
    w = tsit5_weights((t - t_a) / jnp.where(h == 0, 1.0, h))  # h = 0: a lane that took no step
    return tuple(y_a[d] + sum(w[j] * kk[d] for j, kk in enumerate(ks)) for d in range(len(y_a)))


def _event_in_step(event, t_a, h, y_a, ks, args):
    """The event as a function of the fraction theta of one trajectory's step."""

    def g(theta):
        t = t_a + theta * h
        return event(t, dense_state(t_a, h, y_a, ks, t), args)

    return g


def locate_event(event, t_a, h, y_a, ks, args, iterations: int = 8):
    """The root theta in [0, 1] of the event inside one trajectory's step (scalars) on the
    step's dense output: Newton's method (the derivative by `jax.jvp` through the
    interpolation) from the secant of the step's end values, `iterations` steps (it
    converges quadratically: the event is smooth inside a step). **Returns:** `(theta,
    ok)`; `ok` False where Newton left the step or did not converge (then
    `bisect_event`)."""
    g = _event_in_step(event, t_a, h, y_a, ks, args)
    g0, g1 = g(jnp.zeros_like(h)), g(jnp.ones_like(h))
    guess = jnp.where(g0 != g1, jnp.clip(g0 / (g0 - g1), 0.0, 1.0), 1.0)

    def newton(_, theta):
        value, slope = jax.jvp(g, (theta,), (jnp.ones_like(theta),))
        return jnp.clip(theta - jnp.where(slope != 0, value / slope, 0.0), 0.0, 1.0)

    theta = jax.lax.fori_loop(0, iterations, newton, guess)
    scale = jnp.maximum(jnp.abs(g0), jnp.abs(g1))
    ok = jnp.isfinite(theta) & (jnp.abs(g(theta)) <= 1e-12 * scale)
    return theta, ok


def bisect_event(event, t_a, h, y_a, ks, args, iterations: int = 60):
    """The root theta by bisection on the dense output (one trajectory; the step brackets
    a sign change): 60 halvings, the root to rounding."""
    g = _event_in_step(event, t_a, h, y_a, ks, args)
    low_negative = g(jnp.zeros_like(h)) < 0

    def halve(_, bracket):
        lo, hi = bracket
        mid = 0.5 * (lo + hi)
        left = (g(mid) < 0) == low_negative  # the root is above mid
        return jnp.where(left, mid, lo), jnp.where(left, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iterations, halve, (jnp.zeros_like(h), jnp.ones_like(h)))
    return 0.5 * (lo + hi)


def adapt_step(t0, t1, y0, y1, y_error, rtol, atol):
    """`diffrax.PIDController(rtol, atol).adapt_step_size` with its defaults (an integral
    controller, RMS norm, no dtmin/dtmax), elementwise over trajectories: `(keep,
    next_t0, next_t1)` (tests/test_lanes.py checks it against diffrax's)."""
    y_error = tuple(jnp.where(jnp.isnan(e), jnp.inf, e) for e in y_error)
    # diffrax on an array state: a NaN anywhere in y1 takes y0's size for every component.
    nan = sum(jnp.isnan(a) for a in y1) > 0
    y1c = tuple(jnp.where(nan, b, a) for a, b in zip(y1, y0))
    scaled = [e / (atol + jnp.maximum(jnp.abs(a), jnp.abs(b)) * rtol) for e, a, b in zip(y_error, y0, y1c)]
    # lineax's rms_norm, as diffrax's PIDController takes it: sqrt(sum of squares) / sqrt(n),
    # the sum in order, elementwise (a dot over the components rounded differently at
    # different loop widths, so compaction changed results).
    ss = scaled[0] * scaled[0]
    for x in scaled[1:]:
        ss = ss + x * x
    err = jnp.sqrt(ss) / math.sqrt(len(scaled))
    keep = err < 1
    factor = jnp.clip(_SAFETY * (1 / err) ** _INV_ORDER, jnp.where(keep, 1.0, _FACTORMIN),
                      jnp.where(keep, _FACTORMAX, _SAFETY))
    next_t0 = jnp.where(keep, t1, t0)
    return keep, next_t0, next_t0 + (t1 - t0) * factor


def _clip_floor_traced(t1):
    return jax.lax.fori_loop(0, 100, lambda _, x: jnp.nextafter(x, -jnp.inf), t1)


def _clip_floor(t1: float) -> float:
    # diffrax rounds a step ending within 100 ULP of t1 onto t1.
    x = np.float64(t1)
    for _ in range(100):
        x = np.nextafter(x, -np.inf)
    return float(x)


# Compaction: the loop runs at the batch's width until at most a quarter of its lanes are
# still running, then those are gathered into a loop a quarter as wide, and so on, down to
# COMPACT_MIN lanes. Trajectories settle (tails) or end (events, their own t1) at very
# different times; without it every lane is computed until the slowest is done.
COMPACT_FACTOR, COMPACT_MIN = 4, 256


def compact_widths(n: int) -> tuple[int, ...]:
    """The loop widths for a batch of `n` (a multiple of 8) lanes: n, then each a quarter
    of the last (rounded up to a multiple of 8) while at least `COMPACT_MIN`."""
    widths = [n]
    while widths[-1] // COMPACT_FACTOR >= COMPACT_MIN:
        nxt = -(-(widths[-1] // COMPACT_FACTOR) // 8) * 8
        if nxt >= widths[-1]:
            break
        widths.append(nxt)
    return tuple(widths)


def _compacting_loop(running, body, carry, lane, lane_mask, n, compaction=True):
    """`while any(running): carry = body(carry, lane)` over lanes: every leaf of `carry`
    has the leading axis `n`, and so have the leaves of `lane` (the lanes' own fixed data)
    that `lane_mask` marks True (the others are shared), run at the
    widths `compact_widths(n)`: each stage ends when the running lanes fit the next
    width, and these are gathered into it (the others, finished, are written back and no
    longer computed). A lane's arithmetic is the same at any width (elementwise), so the
    results are those of one loop over all lanes (`compaction` False: that one loop)."""
    widths = compact_widths(n) if compaction else (n,)
    s1_of = lambda ln: ln[1]  # noqa: E731
    results, origin = None, None
    for j, width in enumerate(widths):
        last = j + 1 == len(widths)
        limit = 0 if last else widths[j + 1]

        def cond(c, limit=limit, ln=lane):
            go = running(c, s1_of(ln))
            return jnp.any(go) & (jnp.sum(go) > limit)

        carry = jax.lax.while_loop(cond, lambda c, ln=lane: body(c, ln), carry)
        if results is None:
            results = carry
        else:  # every lane of this stage back to its place (duplicates: identical values)
            results = jax.tree.map(lambda r, c: r.at[origin].set(c), results, carry)
        if last:
            break
        go = running(carry, s1_of(lane))
        # The running lanes, then copies of a finished one (which no body step changes).
        idx = jnp.nonzero(go, size=widths[j + 1], fill_value=jnp.argmin(go))[0]
        origin = idx if origin is None else origin[idx]
        carry = jax.tree.map(lambda x: x[idx], carry)
        lane = jax.tree.map(lambda x, m: x[idx] if m else x, lane, lane_mask)
    return results


def lanes_final(field, y0, t0: float, t1, args, bound, rtol: float, atol: float, max_steps: int, tails=None,
                record: int = 0, save_ts=None, save_components=None, *, event=None, compaction: bool = True):
    """Final states of a batch `y0` (n, k) under the vector field `field` from `t0` (a
    Python float) to `t1` (a Python float, a traced scalar or an (n,) array: below), each
    trajectory with its own step (see the module docstring).

    `field(t, y, args)`: a structure-of-arrays vector field (`AbstractBatchMethod.solve`'s
    field: called on the whole batch at once, `t` (n,), `y` a tuple of (n,) components,
    elementwise), `args` a pytree whose leaves have the batch's leading axis (gathered
    with the lanes when they are compacted), or None. A `ModelField` is the model's own
    field: its current's per-trajectory leaves go with the lanes, its rudder is
    `rudder(t, y)` of each trajectory, and it alone takes `tails` (not with a current
    whose Eq. 2 terms enter the dynamics, `AbstractCurrent.eq2_terms`: the tails are
    calm water's). The field is `ModelField.rates`, so such a current's terms come from
    the one vector field (`remus_jax._fields.current_terms`).
    `bound`: a trajectory whose first three components leave it in size stops (status 4).
    `tails`: the tuple of a `LinearTails` (`LinearTails.astuple`), or None.
    `record`: keep the first `record` accepted step end times of each trajectory (for
    tests), NaN-padded.
    `save_ts` (m,), strictly increasing, within [`t0`, `t1`] (forward in time only), with
    `save_components` (a tuple of component indices): every trajectory steps exactly
    onto each save time (its step is clipped there, as diffrax's
    `ClipStepSizeController(step_ts=save_ts)` does) and those components are saved.
    Save times are where a time-varying current has its kinks, too; the last may lie
    before `t1` (a field's last kink inside the run), and after it the steps run free.

    **Returns:** `(final (n, k), status (n,), which (n,), t_settled (n,))`, plus
    `(times (n, record), steps (n,))` when `record` > 0 (the accepted step end times and
    the steps tried, accepted or rejected), plus the saved components
    (n, m, len(save_components)) (NaN where not reached) when `save_ts` is given:
    `which` the index of the attractor whose tail finished the trajectory (-1 for none),
    `t_settled` when (t1 for none).

    Per trajectory (forward in time only; not with `tails` or `save_ts`): `t1` may be an
    (n,) array, each trajectory's own end. `event(t, y, args) -> (n,)` (elementwise too, so that it
    also takes one trajectory's scalars): a trajectory stops at the first sign change of
    its event along an accepted step, located on the step's dense output
    (`locate_event`); the returns then end with `t_event` (n,) (NaN where none), and
    `final` holds the state there. `compaction` (default True): gather the lanes still
    running into narrower loops (module docstring); False runs one loop over all lanes
    (the same results, to rounding: module docstring).
    """
    n_in = y0.shape[0]
    # Lanes in multiples of 8 (copies of the last state, dropped at the end): an odd
    # count makes the loop slower per lane (docs/performance.md, "Phase portraits").
    y0 = pad_to_multiple(y0, 8)
    n, k = y0.shape
    dtype = y0.dtype
    lane_args = None if args is None else pad_tree_to_multiple(args, 8)
    if jnp.ndim(t1) == 1:  # each trajectory its own end
        t1 = pad_to_multiple(jnp.asarray(t1, dtype), 8)
    # t0, t1: Python floats, or (forward in time only) t1 a traced scalar, so one compiled
    # program serves every horizon.
    traced = isinstance(t1, jax.Array)
    direction = 1.0 if traced or t1 >= t0 else -1.0
    # diffrax integrates backwards by flipping time: s = direction * t, f -> direction * f.
    s0, s1 = direction * t0, direction * t1
    floor = _clip_floor_traced(s1) if traced else _clip_floor(s1)

    # The model's own field: its current (whose per-trajectory leaves go with the lanes)
    # given to it lane by lane; any other field takes its lanes' arguments.
    model_field = field if isinstance(field, ModelField) else None
    current = CalmWater() if model_field is None else model_field.current
    if tails is not None and model_field is None:
        raise ValueError("lanes_final's linear tails are the model's: give a ModelField")
    if tails is not None and current.eq2_terms:
        raise ParameterError("tails", f"linear tails finish a trajectory with the relative dynamics of calm water; "
                             f"{type(current).__name__} adds Eq. 2's terms to them (docs/theory.md, \"Non-uniform "
                             "and unsteady current (Eq. 2, Eq. 3)\"): integrate without tails", type(current).__name__)
    custom = field

    def field(s, y, la, cur=current):
        t = direction * s
        d = custom(t, y, la) if model_field is None else model_field.rates(t, y, cur)
        return d if direction > 0 else tuple(-x for x in d)

    y = tuple(y0[:, i] for i in range(k))
    args = None

    # The first step: what `diffeqsolve(..., dt0=None)` takes. diffeqsolve wraps the term
    # (a `WrapTerm`, for the direction of time) before asking `PIDController.init`, whose
    # Hairer-Norsett-Wanner selection applies to an `ODETerm` only, so in diffrax the
    # first step is always `PIDController.init`'s fallback of 0.01 (tests/test_lanes.py).
    term = _NotAnODETerm()
    tnext, _ = diffrax.PIDController(rtol=rtol, atol=atol).init(term, s0, s0 + 1.0, y0[0, 0], None, args, None,
                                                                  _SOLVER.error_order(term))
    sstart = jnp.full((n,), s0, dtype)
    tnext = jnp.full((n,), tnext, dtype)
    tnext = jnp.minimum(tnext, s1)
    k1 = field(sstart, y, lane_args)
    status = jnp.where(jnp.all(jnp.stack([jnp.isfinite(c) for c in k1]), axis=0), SUCCESS, NON_FINITE)
    status = status.astype(jnp.int32)
    steps = jnp.zeros((n,), jnp.int32)
    which = jnp.full((n,), -1, jnp.int32)
    times = jnp.full((n, max(record, 1)), jnp.nan, dtype)
    saving = save_ts is not None
    if saving:
        if direction < 0:
            raise ValueError("lanes_final saves forward in time only")
        m = save_ts.shape[0]
        comps = tuple(save_components)
        saved = jnp.full((n, m, len(comps)), jnp.nan, dtype)
        at_start = save_ts[0] <= s0
        saved = saved.at[:, 0].set(jnp.where(at_start, jnp.stack([y[c] for c in comps], axis=-1), jnp.nan))
        k_next = jnp.full((n,), jnp.where(at_start, 1, 0), jnp.int32)
        # Never step across the next save time (none is left once the last is saved: the
        # last save time may lie before t1, a field's last kink inside the run).
        tnext = jnp.where(k_next < m, jnp.minimum(tnext, save_ts[jnp.minimum(k_next, m - 1)]), tnext)
    else:
        saved, k_next = jnp.zeros((n, 1, 1), dtype), jnp.zeros((n,), jnp.int32)
    if event is not None:
        if direction < 0 or tails is not None or saving:
            raise ValueError("lanes_final locates events forward in time only, without tails or saves")
        # (event value at the last accepted step, hit, and the hit step: t_a, h, y_a; its
        # stages are recomputed after the loop, the same arithmetic as in it)
        ev = (event(sstart, y, lane_args), jnp.zeros((n,), bool), sstart, jnp.zeros((n,), dtype), y)
    else:
        ev = None

    def running(carry, s1):
        tprev, _, _, _, status, _, which, _, _, _, ev = carry
        go = (tprev < s1) & (status == SUCCESS) & (which < 0)
        return go if ev is None else go & ~ev[1]

    def body(carry, lane):
        tprev, tnext, y, k1, status, steps, which, times, saved, k_next, ev = carry
        la, s1, floor, cur = lane
        active = running(carry, s1)
        h = tnext - tprev
        y1, y_err, f1 = tsit5_step(lambda ss, yy: field(ss, yy, la, cur), tprev, h, y, k1)
        keep, next_t0, next_t1 = adapt_step(tprev, tnext, y, y1, y_err, rtol, atol)
        # diffeqsolve's loop: clip onto t1.
        next_t0 = jnp.minimum(next_t0, s1)
        next_t1 = jnp.where(next_t1 > floor, jnp.where(keep, s1, next_t0 + 0.5 * (s1 - next_t0)), next_t1)
        accept = active & keep
        new_y = tuple(jnp.where(accept, a, b) for a, b in zip(y1, y))
        new_k1 = tuple(jnp.where(accept, a, b) for a, b in zip(f1, k1))
        tprev_n = jnp.where(active, next_t0, tprev)
        tnext_n = jnp.where(active, next_t1, tnext)
        steps = steps + active
        outside = jnp.abs(new_y[0]) > bound  # the first three components (a field may have fewer)
        for comp in new_y[1:3]:
            outside = outside | (jnp.abs(comp) > bound)
        not_finite = accept & ~jnp.all(jnp.stack([jnp.isfinite(c) for c in new_k1]), axis=0)
        stuck = active & ~keep & (tnext_n <= tprev_n)
        exhausted = active & (steps >= max_steps) & (tprev_n < s1)
        if ev is not None:  # a sign change of the event along this accepted step ends the trajectory
            g_prev, hit, ev_ta, ev_h, ev_y = ev
            g_new = event(tprev + h, new_y, la)
            cross = accept & (g_prev != 0) & (jnp.sign(g_new) != jnp.sign(g_prev)) & ~jnp.isnan(g_new)
            ev = (jnp.where(accept, g_new, g_prev), hit | cross, jnp.where(cross, tprev, ev_ta),
                  jnp.where(cross, h, ev_h), tuple(jnp.where(cross, a, b) for a, b in zip(y, ev_y)))
            exhausted = exhausted & ~cross
        status = jnp.where(
            active & outside, LEFT_BOUNDS,
            jnp.where(not_finite, NON_FINITE,
                      jnp.where(stuck, SOLVER_FAILED, jnp.where(exhausted, MAX_STEPS, status)))).astype(jnp.int32)
        if record:
            n_acc = jnp.sum(~jnp.isnan(times), axis=1)
            idx = jnp.minimum(n_acc, record - 1)
            slot = jnp.arange(record)[None, :] == idx[:, None]
            times = jnp.where(slot & (accept & (n_acc < record))[:, None], (direction * tprev_n)[:, None], times)
        if saving:
            landed = accept & (k_next < m) & (tnext == save_ts[jnp.minimum(k_next, m - 1)])
            vals = jnp.stack([new_y[c] for c in comps], axis=-1)
            saved = saved.at[jnp.arange(tprev.shape[0]), jnp.where(landed, k_next, m)].set(vals, mode="drop")
            k_next = k_next + landed
            # Past the last save time nothing clips the step: clipping it onto that time again
            # (<= the step's start) made zero-length steps until max_steps.
            tnext_n = jnp.where(active & (k_next < m), jnp.minimum(tnext_n, save_ts[jnp.minimum(k_next, m - 1)]),
                                tnext_n)
        if tails is not None:  # the first attractor whose ball the relative state is in
            centre, rho_max, rho0, decay, path_radius = tails[:5]
            for a in range(centre.shape[0] - 1, -1, -1):
                dist2 = sum((new_y[d] - centre[a, d]) ** 2 for d in range(3))
                radius = ball(rho_max[a], rho0[a], decay[a], s1 - tprev_n)
                if k == 6:  # the path too must be its closed form (path_tail)
                    radius = jnp.minimum(radius, path_radius[a])
                which = jnp.where(accept & (status == SUCCESS) & (dist2 <= radius**2), a, which)
        return tprev_n, tnext_n, new_y, new_k1, status, steps, which, times, saved, k_next, ev

    carry = (sstart, tnext, y, k1, status, steps, which, times, saved, k_next, ev)
    # What each lane carries of its own, gathered with it when the lanes are compacted:
    # every leaf of lane_args, s1 and floor where each lane has its own t1, and the
    # current's leaves that hold one value per trajectory (its batch axes).
    lane = (lane_args, s1, floor, current)
    lane_mask = (jax.tree.map(lambda _: True, lane_args), jnp.ndim(s1) == 1, jnp.ndim(floor) == 1,
                 jax.tree.map(lambda a: a == 0, current.batch_axes(), is_leaf=lambda a: a is None))
    carry = _compacting_loop(running, body, carry, lane, lane_mask, n, compaction)
    tprev, _, y, _, status, steps, which, times, saved, k_left, ev = carry
    final = jnp.stack(y, axis=-1)
    if ev is not None:
        _, hit, ev_ta, ev_h, ev_y = ev
        # The hit step once more (every lane at once): its stages for the dense output.
        at_hit = lambda ss, yy: field(ss, yy, lane_args)  # noqa: E731
        _, _, _, ev_k = tsit5_step(at_hit, ev_ta, ev_h, ev_y, at_hit(ev_ta, ev_y), stages=True)
        data = (ev_ta, ev_h, ev_y, ev_k, lane_args)

        def locate():
            theta, ok = jax.vmap(lambda *a: locate_event(event, *a))(*data)
            return jax.lax.cond(jnp.any(hit & ~ok), lambda: jnp.where(hit & ~ok, jax.vmap(
                lambda *a: bisect_event(event, *a))(*data), theta), lambda: theta)

        # Only when some trajectory saw its event (a program's pieces often end otherwise).
        theta = jax.lax.cond(jnp.any(hit), locate, lambda: jnp.ones_like(ev_h))
        t_hit = ev_ta + theta * ev_h
        y_hit = dense_state(ev_ta, ev_h, ev_y, ev_k, t_hit)
        final = jnp.where(hit[:, None], jnp.stack(y_hit, axis=-1), final)
        t_event = jnp.where(hit, t_hit, jnp.nan)
    settled = which >= 0
    if tails is not None and k == 3:
        final = jnp.where(settled[:, None], linear_tail(tails, which, final, s1 - tprev), final)
    elif tails is not None:
        # The rest of the path in closed form: the final state, and every save time left.
        when = jnp.full((n, 1), s1, dtype) if not saving else jnp.concatenate(
            [jnp.broadcast_to(save_ts, (n, m)), jnp.full((n, 1), s1, dtype)], axis=1)
        when = jnp.maximum(when, tprev[:, None])
        rel, px, py, ppsi = path_tail(tails, which, final, tprev, when, current)
        tail = jnp.concatenate([rel, px[..., None], py[..., None], ppsi[..., None]], axis=-1)  # (n, m[+1], 6)
        final = jnp.where(settled[:, None], tail[:, -1], final)
        if saving:
            later = settled[:, None] & (jnp.arange(m)[None, :] >= k_left[:, None])
            saved = jnp.where(later[..., None], tail[:, :m][..., jnp.asarray(comps)], saved)
    status = jnp.where(jnp.all(jnp.isfinite(final), axis=-1), status, NON_FINITE).astype(jnp.int32)
    t_settled = jnp.where(which >= 0, direction * tprev, t1)
    out = (final[:n_in], status[:n_in], which[:n_in], t_settled[:n_in])
    if record:
        out = out + ((times[:n_in], steps[:n_in]),)
    if saving:
        out = out + (saved[:n_in],)
    if ev is not None:
        out = out + (t_event[:n_in],)
    return out
