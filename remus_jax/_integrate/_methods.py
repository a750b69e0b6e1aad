"""Ways of integrating a batch of trajectories to their final states, as values.

A method is a value you pass, the diffrax way (as solvers and step-size controllers
are): `Lanes()`, `OneSystem()`, `Vmap()`, each holding its tolerances. All share one
interface, `solve`, a pure, traceable function of any vector field (the model's is a
`ModelField`), so the portraits, the Monte Carlo runner, the manoeuvres, the closed loop
and the co-design call it inside their own jitted and sharded code, and one status
enumeration (`remus_jax.Status`).
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._current import AbstractCurrent
from .._errors import ParameterError
from .._fields import vector_field
from ._field import ModelField
from ._lanes import lanes_final
from ._status import final_status, from_diffrax

__all__ = ["AbstractBatchMethod", "BatchSolution", "Lanes", "OneSystem", "Vmap", "step_controller", "METHODS"]


def max_norm(y):
    """The max norm over every component of every trajectory of a structure-of-arrays state."""
    return jnp.max(jnp.stack([jnp.max(jnp.abs(leaf)) for leaf in jax.tree.leaves(y)]))


def kink_step_controller(rtol, atol, nodes, norm=None):
    """diffrax's PID controller at `rtol`, `atol` (RMS norm unless `norm`), stepping exactly
    onto the times `nodes` (a field's kinks) unless None."""
    pid = diffrax.PIDController(rtol=rtol, atol=atol, **({} if norm is None else {"norm": norm}))
    return pid if nodes is None else diffrax.ClipStepSizeController(pid, step_ts=nodes)


def step_controller(rtol, atol, current: AbstractCurrent, norm=None):
    """`kink_step_controller` onto the current's kinks (`AbstractCurrent.step_ts`)."""
    return kink_step_controller(rtol, atol, current.step_ts(), norm)


class BatchSolution(eqx.Module):
    """What `AbstractBatchMethod.solve` returns for a batch of n trajectories (jax arrays).

    **Arguments** (its fields):

    - `final` (n, k): each trajectory's state at `t1` (at its event, where one stopped it).
    - `status` (n,): `remus_jax.Status`.
    - `saved` (n, m, c): the saved components at the save times, or None (none asked for).
    - `t_event` (n,): the time of each trajectory's event (NaN where none), or None (no
      event asked for).
    - `t_settled` (n,): when a linear tail finished each trajectory (NaN where none), or
      None (no tails asked for).
    """

    final: Any
    status: Any
    saved: Any = None
    t_event: Any = None
    t_settled: Any = None


class AbstractBatchMethod(eqx.Module):
    """How a batch of trajectories is integrated.

    A new method is a subclass: it holds its tolerances `rtol`, `atol` and step budget
    `max_steps`, implements `solve` (any vector field, the model's `ModelField` among
    them) and sets the class flags below for what it offers beyond a plain solve, which
    callers ask instead of its type. Every caller (`simulate_final`, the portraits, the
    Monte Carlo runner, the manoeuvres, the closed loop, the co-design) integrates
    through `solve` alone.
    """

    rtol: eqx.AbstractVar[float]
    atol: eqx.AbstractVar[float]
    max_steps: eqx.AbstractVar[int]
    #: Whether the method can finish trajectories by linear tails (`solve`'s `tails`,
    #: with a `ModelField`).
    supports_tails: ClassVar[bool] = False
    #: Whether the method steps exactly onto a field's kinks (`solve`'s `step_ts`, a
    #: time-varying current's nodes); where not, the caller makes them save times.
    supports_current_path: ClassVar[bool] = True
    #: Whether the method integrates in single precision when given float32 states.
    supports_float32: ClassVar[bool] = False
    #: Whether `solve` stops trajectories at an `event`.
    supports_events: ClassVar[bool] = False
    #: Whether `solve` takes an (n,) `t1`, each trajectory its own end.
    supports_own_t1: ClassVar[bool] = False
    #: Whether `solve` can be differentiated in reverse mode (`jax.grad`).
    supports_reverse_mode: ClassVar[bool] = False
    #: The multiple of trajectories the method's compiled programs are sized for (a
    #: caller pads its batch to it, so that nearby batch sizes share one program).
    batch_multiple: ClassVar[int] = 1

    def __check_init__(self):
        # Checked when the value is built (`Lanes(rtol="1e-6")` is refused here, not when used).
        from .._validate import check_count, check_tolerances

        check_tolerances(self.rtol, self.atol, "method.")
        check_count("method.max_steps", self.max_steps)
        if not isinstance(getattr(self, "compaction", True), (bool, np.bool_)):
            raise ParameterError("method.compaction", "must be True or False", self.compaction)

    @abc.abstractmethod
    def solve(self, field, y0, t0, t1, args, *, ts=None, components=None, event=None, bound=jnp.inf,
              step_ts=None, tails=None) -> BatchSolution:
        """The batch `y0` (n, k) integrated by the vector field `field` from `t0` to `t1`.

        **Arguments:**

        - `field(t, y, args) -> dy`: any vector field, written on components: `y` a tuple
          of the k components, `dy` a tuple of their rates, elementwise (so that it takes
          one trajectory's scalars or a batch's (n,) arrays alike; `args` then holds that
          trajectory's or that batch's leaves). The horizontal model's field is a
          `ModelField(model, current, rudder)` (with `args` None).
        - `y0` (n, k): the initial states.
        - `t0`, `t1` (s): Python floats (forward or backward in time), or `t1` a traced
          scalar (forward), so that one compiled program serves every horizon (or, for
          `supports_own_t1` methods, an (n,) `t1`, each trajectory its own end).
        - `args`: a pytree whose every leaf has the batch's leading axis n (one per
          trajectory), or None.
        - `ts` (m,), increasing within [t0, t1] (forward in time), with `components` (a
          tuple of component indices): those components saved at the save times.
        - `event(t, y, args)` (elementwise too; `supports_events` methods only): a
          trajectory stops at the first sign change of its event.
        - `bound`: a trajectory whose first three components (the velocities) leave it
          in size is stopped (status 4).
        - `step_ts(args) -> times or None`: the times where one trajectory's field has
          kinks, for the step-size controller to step onto (`supports_current_path`
          methods only; the others take them as save times).
        - `tails` (`supports_tails` methods only, with a `ModelField`, forward in time):
          the tuple of a `LinearTails` (`LinearTails.astuple`): a trajectory that enters
          the ball of one of its stable equilibria is finished in closed form (the
          solution's `t_settled` says when).

        **Returns:** a `BatchSolution`.
        """


class Lanes(AbstractBatchMethod):
    """Each trajectory with its own adaptive Tsit5 step (step for step diffrax's
    `PIDController`), all trajectories advanced together in a structure-of-arrays loop;
    optionally finished by linear tails (the default of `remus_jax.phase_portrait`).
    The fastest method here for portraits (docs/performance.md). Tsit5 only; it does not
    step onto a `CurrentPath`'s nodes (a caller makes them save times).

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
    supports_events: ClassVar[bool] = True
    supports_own_t1: ClassVar[bool] = True
    batch_multiple: ClassVar[int] = 8

    def solve(self, field, y0, t0, t1, args, *, ts=None, components=None, event=None, bound=jnp.inf,
              step_ts=None, tails=None) -> BatchSolution:
        if step_ts is not None:
            raise ValueError("Lanes does not step onto a field's kinks: make them save times")
        # Every trajectory steps onto every save time (and so onto a CurrentPath's nodes,
        # when they are the save times); with tails, a settled trajectory (and its path)
        # is finished in closed form (`linear_tail`, `path_tail`). numpy save times and
        # arguments become jax arrays: the loop indexes them with traced lane indices.
        ts = None if ts is None else jnp.asarray(ts)
        args = jax.tree.map(lambda a: jnp.asarray(a) if isinstance(a, (np.ndarray, np.generic)) else a, args)
        out = lanes_final(field, y0, t0, t1, args, bound, self.rtol, self.atol, self.max_steps, tails, 0, ts,
                          None if ts is None else tuple(components), event=event, compaction=self.compaction)
        which, t_settled = out[2], out[3]
        return BatchSolution(final=out[0], status=out[1], saved=None if ts is None else out[4],
                             t_event=None if event is None else out[-1],
                             t_settled=None if tails is None else jnp.where(which >= 0, t_settled, jnp.nan))


def _refuse(method, event, tails):
    """What only `Lanes` offers, refused by the other methods."""
    if event is not None:
        raise ValueError(f"{type(method).__name__} does not locate events (Lanes does)")
    if tails is not None:
        raise ValueError(f"{type(method).__name__} offers no linear tails (Lanes does)")


def vmap_solve(solver, rtol, atol, max_steps, vf, y0, t0, t1, args, axes, ts, components, step_ts,
               bound) -> BatchSolution:
    """The one vmapped `diffrax.diffeqsolve` of the package: `vf(t, y, a)` a diffrax vector
    field on one trajectory's array state, `args` mapped with `jax.vmap` axes `axes` (a
    prefix of `args`), saved at `ts` (the `components`) when given, stepping onto
    `step_ts(a)` (or None)."""
    if ts is None:
        saveat = diffrax.SaveAt(t1=True)
    else:
        saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts, fn=lambda t, y, a: y[jnp.asarray(components)]),
                                      diffrax.SubSaveAt(t1=True)])

    def one(y, a):
        nodes = None if step_ts is None else step_ts(a)
        sol = diffrax.diffeqsolve(diffrax.ODETerm(vf), solver, t0=t0, t1=t1, dt0=None, y0=y, args=a, saveat=saveat,
                                  stepsize_controller=kink_step_controller(rtol, atol, nodes), max_steps=max_steps,
                                  throw=False)
        if ts is None:
            saved, final = None, sol.ys[-1]
        else:
            saved, final = sol.ys
            final = final[-1]
        start = jnp.all(jnp.isfinite(vf(t0, y, a)))
        return final, saved, from_diffrax(sol.result, jnp.all(jnp.isfinite(final)), start)

    final, saved, status = jax.vmap(one, in_axes=(0, axes))(y0, args)
    return BatchSolution(final=final, status=jnp.where(status == 0, final_status(final, bound), status), saved=saved)


def _array_field(field, k):
    """A field on components as a diffrax vector field on one trajectory's (k,) array."""
    return lambda t, y, a: jnp.stack(field(t, tuple(y[i] for i in range(k)), a))




class Vmap(AbstractBatchMethod):
    """A plain `jax.vmap` of `diffrax.diffeqsolve`: each trajectory with its own step and
    diffrax's status; differentiable in reverse mode (diffrax's checkpointed adjoint).

    **Arguments:** `solver` any diffrax solver (default `diffrax.Tsit5()`); `rtol`, `atol`
    the `PIDController`'s tolerances (default 1e-8, 1e-10); `max_steps` each
    trajectory's step budget (a whole number >= 1, default 100,000).
    """

    solver: diffrax.AbstractSolver = eqx.field(default_factory=diffrax.Tsit5, static=True)
    rtol: float = eqx.field(default=1e-8, static=True)
    atol: float = eqx.field(default=1e-10, static=True)
    max_steps: int = eqx.field(default=100_000, static=True)
    supports_reverse_mode: ClassVar[bool] = True

    def solve(self, field, y0, t0, t1, args, *, ts=None, components=None, event=None, bound=jnp.inf,
              step_ts=None, tails=None) -> BatchSolution:
        _refuse(self, event, tails)
        comps = None if ts is None else tuple(components)
        if isinstance(field, ModelField):
            # The model's field on one trajectory's array state, its current's batch axes
            # mapped with the trajectories, stepping onto the current's kinks.
            cur = field.current
            return vmap_solve(self.solver, self.rtol, self.atol, self.max_steps, vector_field, y0, t0, t1,
                              (field.model, cur, field.rudder), (None, cur.batch_axes(), None), ts, comps,
                              lambda a: a[1].step_ts(), bound)
        return vmap_solve(self.solver, self.rtol, self.atol, self.max_steps, _array_field(field, y0.shape[1]), y0,
                          t0, t1, args, 0, ts, comps, step_ts, bound)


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

    def _fallback(self):
        """The `Vmap` that integrates the batch again when the shared solve fails."""
        return Vmap(solver=self.solver, rtol=self.rtol, atol=self.atol, max_steps=min(self.max_steps, 100_000))

    def _shared(self, field, y0, t0, t1, args, bound, nodes, ts, components, fallback) -> BatchSolution:
        comps = None if ts is None else tuple(components)
        saveat = None if ts is None else diffrax.SaveAt(subs=[
            diffrax.SubSaveAt(ts=ts, fn=lambda t, y, a: tuple(y[c] for c in comps)), diffrax.SubSaveAt(t1=True)])
        sol = one_system_solve(self.solver, self.rtol, self.atol, self.max_steps, field, y0, t0, t1, args, bound,
                               nodes, saveat)
        if ts is None:
            saved, final = None, sol.ys
        else:
            saved, final = sol.ys
            saved = jnp.stack(saved, axis=-1).transpose(1, 0, 2)  # (n, m, c)
        final = jnp.stack([leaf[-1] for leaf in final], axis=-1)
        ok = sol.result == diffrax.RESULTS.successful
        # The shared solve failed: every trajectory on its own.
        return jax.lax.cond(ok, lambda _: BatchSolution(final=final, status=final_status(final, bound), saved=saved),
                            lambda _: fallback(), None)

    def solve(self, field, y0, t0, t1, args, *, ts=None, components=None, event=None, bound=jnp.inf,
              step_ts=None, tails=None) -> BatchSolution:
        _refuse(self, event, tails)
        fallback = lambda: self._fallback().solve(field, y0, t0, t1, args, ts=ts, components=components,  # noqa: E731
                                                  bound=bound, step_ts=step_ts)
        if isinstance(field, ModelField):
            # The model's field (its leaves the solve's arguments): one step onto its
            # current's kinks.
            return self._shared(_model_field, y0, t0, t1, field, bound, field.current.step_ts(), ts, components,
                                fallback)
        # One step for the batch: it steps onto every trajectory's kinks.
        nodes = None if step_ts is None else jax.vmap(step_ts)(args)
        nodes = None if nodes is None else jnp.sort(jnp.ravel(nodes))
        return self._shared(field, y0, t0, t1, args, bound, nodes, ts, components, fallback)


def _model_field(t, y, field: ModelField):
    """A `ModelField` given as the arguments of a field."""
    return field(t, y)


def frozen_field(field):
    """The structure-of-arrays field of a batch, `field(t, y, args)` on components, with
    trajectories beyond the velocity bound (or non-finite) frozen, so they cannot drive a
    shared step to zero: a diffrax field of `(args, bound)`."""

    def frozen(t, y, args_bound):
        args, bound = args_bound
        d = field(t, y, args)
        nu = jnp.stack(y[:3], axis=-1)
        outside = jnp.any(~jnp.isfinite(nu) | (jnp.abs(nu) > bound), axis=-1)
        return tuple(jnp.where(outside, 0.0, x) for x in d)

    return frozen


def one_system_solve(solver, rtol, atol, max_steps, field, y0, t0, t1, args, bound, nodes, saveat=None):
    """The batch `y0` (n, k) as one system of the field on components `field(t, y, args)`
    (`args` the batch's), one step size for the whole batch stepping onto `nodes` (or
    None): the diffrax solution (saved at t1 unless `saveat`)."""
    return diffrax.diffeqsolve(
        diffrax.ODETerm(frozen_field(field)), solver, t0=t0, t1=t1, dt0=None,
        y0=tuple(y0[:, i] for i in range(y0.shape[1])), args=(args, bound),
        saveat=diffrax.SaveAt(t1=True) if saveat is None else saveat,
        # One step size for the whole batch, set by the worst component of any trajectory.
        stepsize_controller=kink_step_controller(rtol, atol, nodes, norm=max_norm),
        max_steps=max_steps, throw=False,
    )


#: The methods by name (the CLI's and the benchmarks' names).
METHODS = {"lanes": Lanes, "one_system": OneSystem, "vmap": Vmap}


def check_method(method, *, tails=False, float32=False, tails_field="tails") -> AbstractBatchMethod:
    """Validate a method value (or its name from `METHODS`) against what it is asked to do."""
    if isinstance(method, str):
        if method not in METHODS:
            raise ParameterError("method", f"must be one of {', '.join(METHODS)} or a method value", method)
        method = METHODS[method]()
    if not isinstance(method, AbstractBatchMethod):
        raise ParameterError("method", "must be remus_jax.Lanes(), OneSystem() or Vmap() (or its name)",
                             type(method).__name__)
    # (its tolerances and step budget were checked when it was built: `__check_init__`)
    if tails and not method.supports_tails:
        raise ParameterError(tails_field, f"linear tails are offered by Lanes only, not {type(method).__name__}")
    if float32 and not method.supports_float32:
        raise ParameterError("dtype", f"float32 is offered with Lanes only, not {type(method).__name__}")
    return method


def kinks_as_save_times(method: AbstractBatchMethod, current: AbstractCurrent, t0: float, t1: float):
    """The current's kinks strictly inside the run from `t0` to `t1` (a `CurrentPath`'s or
    a gridded field's time nodes, `AbstractCurrent.step_ts`) as save times, for a method
    that does not step onto them itself (`supports_current_path` False: `Lanes`, which
    steps onto every save time): a sorted numpy array, or None (none inside, or the method
    steps onto them). Such a method saves forward in time only: backwards, kinks inside
    the run are a ParameterError naming `method`."""
    nodes = current.step_ts()
    if nodes is None or method.supports_current_path:
        return None
    nodes = np.unique(np.asarray(nodes, float).reshape(-1))
    nodes = nodes[(nodes > min(t0, t1)) & (nodes < max(t0, t1))]
    if nodes.size == 0:
        return None
    if t1 < t0:
        raise ParameterError("method", f"{type(method).__name__} steps onto the time nodes of "
                             f"{type(current).__name__} (where its velocity has kinks) as save times, forward in "
                             "time only; use OneSystem() or Vmap() backwards", type(method).__name__)
    return nodes
