"""Ways of integrating a batch of trajectories to their final states, as values.

A method is a value you pass, the diffrax way (as solvers and step-size controllers
are): `Lanes()`, `OneSystem()`, `Vmap()`, each holding its tolerances. All share one
interface, `final_states`, a pure, traceable function of a compiled model, so the
portraits, the Monte Carlo runner and the manoeuvres call them inside their own jitted
and sharded code, and one status table (`remus_jax.STATUS_NAMES`).
"""

from __future__ import annotations

import abc
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._current import AbstractCurrent
from .._errors import ParameterError
from .._fields import vector_field
from .._model import Model
from ._lanes import lanes_final
from ._status import final_status, from_diffrax

__all__ = ["AbstractBatchMethod", "Lanes", "OneSystem", "Vmap", "step_controller", "METHODS"]


def max_norm(y):
    """The max norm over every component of every trajectory of a structure-of-arrays state."""
    return jnp.max(jnp.stack([jnp.max(jnp.abs(leaf)) for leaf in jax.tree.leaves(y)]))


def step_controller(rtol, atol, current: AbstractCurrent, norm=None):
    """diffrax's PID controller at `rtol`, `atol` (RMS norm unless `norm`), stepping exactly
    onto the current's kinks (`AbstractCurrent.step_ts`) where it has any."""
    pid = diffrax.PIDController(rtol=rtol, atol=atol, **({} if norm is None else {"norm": norm}))
    nodes = current.step_ts()
    return pid if nodes is None else diffrax.ClipStepSizeController(pid, step_ts=nodes)


class AbstractBatchMethod(eqx.Module):
    """How a batch of trajectories is integrated to its final states.

    Subclasses hold their tolerances `rtol`, `atol` and step budget `max_steps`, and
    implement `final_states`.
    """

    rtol: eqx.AbstractVar[float]
    atol: eqx.AbstractVar[float]
    max_steps: eqx.AbstractVar[int]
    #: Whether the method can finish trajectories by linear tails.
    supports_tails: ClassVar[bool] = False
    #: Whether the method steps exactly onto a time-varying current's nodes.
    supports_current_path: ClassVar[bool] = True
    #: Whether the method integrates in single precision when given float32 states.
    supports_float32: ClassVar[bool] = False

    def __check_init__(self):
        # Checked when the value is built (`Lanes(rtol="1e-6")` is refused here, not when used).
        from .._misc import check_count, check_tolerances

        check_tolerances(self.rtol, self.atol, "method.")
        check_count("method.max_steps", self.max_steps)
        if not isinstance(getattr(self, "compaction", True), (bool, np.bool_)):
            raise ParameterError("method.compaction", "must be True or False", self.compaction)

    @abc.abstractmethod
    def final_states(self, model: Model, y0, t0: float, t1: float, current: AbstractCurrent, rudder, bound,
                     tails=None):
        """The final states of the batch `y0` (n, k) from `t0` to `t1`.

        **Arguments:** `model` a `remus_jax.Model`; `y0` (n, 3) relative or (n, 6) full
        states; `t0`, `t1` Python floats; `current` an `AbstractCurrent`; `rudder` None, a
        number or `rudder(t, y) -> dr`; `bound` the velocity bound beyond which a
        trajectory is stopped (status 4); `tails` a `LinearTails` tuple or None.

        **Returns:** `(final (n, k), status (n,), t_settled (n,))`, `t_settled` NaN where
        no linear tail finished the trajectory.
        """

    @abc.abstractmethod
    def saved_states(self, model: Model, y0, ts, current: AbstractCurrent, rudder, bound, tails=None,
                     components=(3, 4, 5)):
        """The batch `y0` (n, k) integrated from `ts[0]` to `ts[-1]` (forward in time;
        `ts` a traced array is fine) with the `components` of every state saved at `ts`.

        **Returns:** `(final (n, k), saved (n, len(ts), len(components)), status (n,))`.
        """


class Lanes(AbstractBatchMethod):
    """Each trajectory with its own adaptive Tsit5 step (step for step diffrax's
    `PIDController`), all trajectories advanced together in a structure-of-arrays loop;
    optionally finished by linear tails (the default of `remus_jax.phase_portrait`).
    The fastest method here for portraits (docs/performance.md). Tsit5 only; it does not
    step onto a `CurrentPath`'s nodes (use `OneSystem` or `Vmap` for one).

    **Arguments:** `rtol`, `atol` the step controller's tolerances (default 1e-8, 1e-10;
    error measured in the RMS norm per trajectory, as diffrax's); `max_steps` each
    trajectory's step budget (a whole number >= 1, default 1,000,000; beyond it status 1);
    `compaction` (default True): once at most a quarter of a batch's trajectories are still
    running, they are gathered into a narrower loop (and so on, down to 256), so the
    finished ones cost nothing; the results are the same either way (bitwise in the tests,
    to rounding in general: docs/portraits.md). Manoeuvres, whose lanes end at their own
    events, always compact and refuse `compaction=False`.
    """

    rtol: float = eqx.field(default=1e-8, static=True)
    atol: float = eqx.field(default=1e-10, static=True)
    max_steps: int = eqx.field(default=1_000_000, static=True)
    compaction: bool = eqx.field(default=True, static=True)
    supports_tails: ClassVar[bool] = True
    supports_current_path: ClassVar[bool] = False
    supports_float32: ClassVar[bool] = True

    def final_states(self, model, y0, t0, t1, current, rudder, bound, tails=None):
        final, status, which, t_settled = lanes_final(model, y0, t0, t1, current, rudder, bound, self.rtol,
                                                      self.atol, self.max_steps, tails, compaction=self.compaction)
        return final, status, jnp.where(which >= 0, t_settled, jnp.nan)

    def saved_states(self, model, y0, ts, current, rudder, bound, tails=None, components=(3, 4, 5)):
        # Every trajectory steps onto every save time (and so onto a CurrentPath's nodes,
        # when they are the save times); with tails, a settled trajectory's path is
        # finished in closed form (`path_tail`).
        final, status, _, _, saved = lanes_final(model, y0, ts[0], ts[-1], current, rudder, bound, self.rtol,
                                                 self.atol, self.max_steps, tails, 0, ts, tuple(components),
                                                 compaction=self.compaction)
        return final, saved, status


def _vmap_saved(solver, rtol, atol, max_steps, model, y0, ts, current, rudder, bound, components):
    saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts, fn=lambda t, y, a: y[jnp.asarray(components)]),
                                  diffrax.SubSaveAt(t1=True)])

    def one(y, cur):
        ctrl = step_controller(rtol, atol, cur)
        sol = diffrax.diffeqsolve(diffrax.ODETerm(vector_field), solver, t0=ts[0], t1=ts[-1], dt0=None, y0=y,
                                  args=(model, cur, rudder), saveat=saveat, stepsize_controller=ctrl,
                                  max_steps=max_steps, throw=False)
        saved, final = sol.ys
        final = final[-1]
        start = jnp.all(jnp.isfinite(vector_field(ts[0], y, (model, cur, rudder))))
        return final, saved, from_diffrax(sol.result, jnp.all(jnp.isfinite(final)), start)

    # A batch of currents (one per trajectory) is mapped with the trajectories.
    final, saved, status = jax.vmap(one, in_axes=(0, current.batch_axes()))(y0, current)
    return final, saved, jnp.where(status == 0, final_status(final, bound), status)


def _vmap_final(solver, rtol, atol, max_steps, model, y0, t0, t1, current, rudder, bound):
    def one(y, cur):
        sol = diffrax.diffeqsolve(diffrax.ODETerm(vector_field), solver, t0=t0, t1=t1, dt0=None, y0=y,
                                  args=(model, cur, rudder), saveat=diffrax.SaveAt(t1=True),
                                  stepsize_controller=step_controller(rtol, atol, cur), max_steps=max_steps,
                                  throw=False)
        final = sol.ys[-1]
        start = jnp.all(jnp.isfinite(vector_field(t0, y, (model, cur, rudder))))
        return final, from_diffrax(sol.result, jnp.all(jnp.isfinite(final)), start)

    # A batch of currents (one per trajectory) is mapped with the trajectories.
    final, status = jax.vmap(one, in_axes=(0, current.batch_axes()))(y0, current)
    status = jnp.where(status == 0, final_status(final, bound), status)
    return final, status, jnp.full(y0.shape[:1], jnp.nan, y0.dtype)


class Vmap(AbstractBatchMethod):
    """A plain `jax.vmap` of `diffrax.diffeqsolve`: each trajectory with its own step and
    diffrax's status.

    **Arguments:** `solver` any diffrax solver (default `diffrax.Tsit5()`); `rtol`, `atol`
    the `PIDController`'s tolerances (default 1e-8, 1e-10); `max_steps` each
    trajectory's step budget (a whole number >= 1, default 100,000).
    """

    solver: diffrax.AbstractSolver = eqx.field(default_factory=diffrax.Tsit5, static=True)
    rtol: float = eqx.field(default=1e-8, static=True)
    atol: float = eqx.field(default=1e-10, static=True)
    max_steps: int = eqx.field(default=100_000, static=True)

    def final_states(self, model, y0, t0, t1, current, rudder, bound, tails=None):
        return _vmap_final(self.solver, self.rtol, self.atol, self.max_steps, model, y0, t0, t1, current, rudder,
                           bound)

    def saved_states(self, model, y0, ts, current, rudder, bound, tails=None, components=(3, 4, 5)):
        return _vmap_saved(self.solver, self.rtol, self.atol, self.max_steps, model, y0, ts, current, rudder, bound,
                           tuple(components))


class OneSystem(AbstractBatchMethod):
    """The batch as **one** diffrax system in a structure-of-arrays layout, one step size
    set by the max norm over every trajectory's components (so every trajectory meets
    the tolerance). Trajectories that leave `bound` or stop being finite are frozen
    (status 4 or 2). If the shared solve fails (for example too many steps), the batch is
    integrated again by `Vmap` with the same solver, in the same compiled call.

    **Arguments:** `solver` a diffrax solver (default `diffrax.Tsit5()`); `rtol`, `atol`
    the tolerances (default 1e-8, 1e-10; the error norm is the max over every
    trajectory's components); `max_steps` the shared solve's step budget (default
    1,000,000; the `Vmap` fallback takes at most 100,000 per trajectory).
    """

    solver: diffrax.AbstractSolver = eqx.field(default_factory=diffrax.Tsit5, static=True)
    rtol: float = eqx.field(default=1e-8, static=True)
    atol: float = eqx.field(default=1e-10, static=True)
    max_steps: int = eqx.field(default=1_000_000, static=True)

    def final_states(self, model, y0, t0, t1, current, rudder, bound, tails=None):
        final, ok = one_system_solve(self.solver, self.rtol, self.atol, self.max_steps, model, y0, t0, t1, current,
                                     rudder, bound)

        def fallback(_):
            f, s, _t = _vmap_final(self.solver, self.rtol, self.atol, min(self.max_steps, 100_000), model, y0, t0,
                                   t1, current, rudder, bound)
            return f, s

        final, status = jax.lax.cond(ok, lambda _: (final, final_status(final, bound)), fallback, None)
        return final, status, jnp.full(y0.shape[:1], jnp.nan, y0.dtype)

    def saved_states(self, model, y0, ts, current, rudder, bound, tails=None, components=(3, 4, 5)):
        comps = tuple(components)
        saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts, fn=lambda t, y, a: tuple(y[c] for c in comps)),
                                      diffrax.SubSaveAt(t1=True)])
        sol = one_system_solve(self.solver, self.rtol, self.atol, self.max_steps, model, y0, ts[0], ts[-1], current,
                               rudder, bound, saveat=saveat)
        saved, final = sol.ys
        saved = jnp.stack(saved, axis=-1).transpose(1, 0, 2)  # (n, m, c)
        final = jnp.stack([leaf[-1] for leaf in final], axis=-1)

        def fallback(_):  # the shared solve failed: every trajectory on its own
            return _vmap_saved(self.solver, self.rtol, self.atol, min(self.max_steps, 100_000), model, y0, ts, current,
                               rudder, bound, comps)

        ok = sol.result == diffrax.RESULTS.successful
        return jax.lax.cond(ok, lambda _: (final, saved, final_status(final, bound)), fallback, None)


def frozen_field(t, y, args):
    """The structure-of-arrays vector field of a batch, with trajectories beyond the
    velocity bound (or non-finite) frozen, so they cannot drive a shared step to zero."""
    model, current, rudder, bound = args
    d = vector_field(t, y, (model, current, rudder))
    nu = jnp.stack(y[:3], axis=-1)
    outside = jnp.any(~jnp.isfinite(nu) | (jnp.abs(nu) > bound), axis=-1)
    return tuple(jnp.where(outside, 0.0, x) for x in d)


def one_system_solve(solver, rtol, atol, max_steps, model, y0, t0, t1, current, rudder, bound, saveat=None):
    """The batch `y0` (n, k) as one system: `(final (n, k), ok)`, or with `saveat` the
    diffrax solution itself."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(frozen_field), solver, t0=t0, t1=t1, dt0=None,
        y0=tuple(y0[:, i] for i in range(y0.shape[1])), args=(model, current, rudder, bound),
        saveat=diffrax.SaveAt(t1=True) if saveat is None else saveat,
        # One step size for the whole batch, set by the worst component of any trajectory.
        stepsize_controller=step_controller(rtol, atol, current, norm=max_norm),
        max_steps=max_steps, throw=False,
    )
    if saveat is not None:
        return sol
    return jnp.stack([leaf[-1] for leaf in sol.ys], axis=-1), sol.result == diffrax.RESULTS.successful


#: The methods by name (the CLI's and the benchmarks' names).
METHODS = {"lanes": Lanes, "one_system": OneSystem, "vmap": Vmap}


def check_method(method, *, tails=False, current=None, float32=False, tails_field="tails") -> AbstractBatchMethod:
    """Validate a method value (or its name from `METHODS`) against what it is asked to do."""
    if isinstance(method, str):
        if method not in METHODS:
            raise ParameterError("method", f"must be one of {', '.join(METHODS)} or a method value", method)
        method = METHODS[method]()
    if not isinstance(method, AbstractBatchMethod):
        raise ParameterError("method", "must be remus_jax.Lanes(), OneSystem() or Vmap() (or its name)",
                             type(method).__name__)
    from .._misc import check_count, check_tolerances

    check_tolerances(method.rtol, method.atol)
    check_count("method.max_steps", method.max_steps)
    if not isinstance(getattr(method, "compaction", True), (bool, np.bool_)):
        raise ParameterError("method.compaction", "must be True or False", method.compaction)
    if tails and not method.supports_tails:
        raise ParameterError(tails_field, f"linear tails are offered by Lanes only, not {type(method).__name__}")
    if current is not None and current.step_ts() is not None and not method.supports_current_path:
        raise ParameterError("method", f"{type(method).__name__} does not step onto a CurrentPath's nodes; use "
                             "OneSystem() or Vmap() with a time-varying current")
    if float32 and not method.supports_float32:
        raise ParameterError("dtype", f"float32 is offered with Lanes only, not {type(method).__name__}")
    return method
