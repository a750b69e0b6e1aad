"""Co-design of the rudder and the autopilot (docs/codesign.md).

## The cost

For one vehicle, thrust and controller, a batch of n sampled conditions (steady currents,
or any current of `remus_jax.currents`, one per sample or one field for all: the
expected cost over a field, docs/currents.md, "Monte Carlo and the closed loop in a
current"; and optionally initial disturbances) is run in closed loop from straight
running to `t1`. Per sample i the tracking error e_i(t) is the controller's own error: the
cross-track error (m) of a `LineOfSight`, the heading error (rad) of a
`HeadingAutopilot` (whose set heading the current does not disturb: the relative
dynamics in a steady uniform current are those of calm water, docs/theory.md, so there
the disturbances are what it rejects). With delta_i(t) the rudder angle (rad) and the
time means taken by the trapezoidal rule over the save times,

    J = mean_i <e_i^2>  +  weight mean_i <delta_i^2>  +  size_weight ((a - 1)^2 + (k - 1)^2),

a, k the rudder's area and arm scales (`remus_jax.scale_rudder`; the size term is
`remus_jax.optimise_rudder`'s "relative" measure of change, 0 by default). The three
terms are reported apart: `tracking`, `effort`, `size`.

## The parameters and their gradient

The parameters (`PARAMETERS`) are the rudder scales and the controller's gains, by
name: `area_scale`, `arm_scale`, the heading autopilot's `kp`, `ki`, `kd`, and a line
of sight's `lookahead` and `los_ki`. `closed_loop_cost` applies them to the vehicle
(`scale_rudder`) and the controller, runs the batch by `remus_jax.simulate_closed_loop`
with a `remus_jax.Vmap` method (a vmapped `diffrax.diffeqsolve`) and is differentiable
in them by `jax.grad`: reverse mode through diffrax's `RecursiveCheckpointAdjoint`
(discretise-then-optimise: the exact derivative of the discrete solution, which agrees
with the derivative of the exact solution to about the solver's tolerance).

A sample whose trajectory failed (status != 0, `remus_jax.Status`) is left out:
of the means and of the gradient, each sample's share of which is masked apart (the
parameters are given one copy per sample, so a failed sample's NaN or inf cannot reach
the others'), and counted in `failed`. Where every sample failed, the cost is inf and
the gradient zero.

## The optimiser

`codesign` minimises J over the free parameters with an optax optimiser (default
`optax.adam(0.05)`) on their logarithms (every parameter is positive, and a step in the
logarithm is a relative change, the same for a gain of 0.2 and one of 20), each
projected back onto its bounds after every step (`optax.projections.projection_box`):
a projected gradient method. One compiled value-and-gradient serves every run (the free
set is a mask, not a shape). The design returned is the iterate of least cost among
those with the fewest failed samples. It solves the same problem with the gains alone
free at the nominal rudder, and at the passive-stability design (`optimise_rudder` at a
margin), and reports all three, with whether each vehicle is straight-line stable
(`remus_jax.stability_margin`).
"""


import math
import time
from typing import Any, Callable, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._current import AbstractCurrent, Current
from .._current_batch import CurrentBatch, batch_of
from .._errors import ParameterError
from .._integrate._methods import AbstractBatchMethod, Vmap
from .._validate import check_bounds_pair, check_single, concrete, float_array, show
from .._results import Record, Result, derived, result_field
from .._stability import forward_speed, stability_margin
from .._status import status_counts
from .._vehicle import Vehicle, scale_rudder, scaled_rudder
from ._controllers import AbstractController, LineOfSight
from ._simulate import check_horizon, closed_loop_current, simulate_closed_loop

__all__ = [
    "CODESIGN_PARAMETERS",
    "DEFAULT_CODESIGN_BOUNDS",
    "ClosedLoopCost",
    "CodesignRun",
    "CodesignResult",
    "closed_loop_cost",
    "codesign",
    "codesign_parameters",
    "apply_codesign",
]

#: The parameters `closed_loop_cost` and `codesign` know, by name: the rudder's area and
#: arm scales on the given vehicle's rudder, the heading autopilot's gains, and a line of
#: sight's lookahead (m) and integral gain sigma (m/s).
_RUDDER = ("area_scale", "arm_scale")
CODESIGN_PARAMETERS = _RUDDER + LineOfSight.gain_names

#: Default bounds of the optimised parameters (lower, upper), all > 0 (log scale). The
#: rudder scales as `remus_jax.optimise_rudder`'s.
DEFAULT_CODESIGN_BOUNDS = {
    "area_scale": (0.25, 4.0),
    "arm_scale": (0.25, 4.0),
    "kp": (0.05, 50.0),
    "ki": (1e-3, 5.0),
    "kd": (0.01, 50.0),
    "lookahead": (1.0, 50.0),
    "los_ki": (1e-3, 2.0),
}

# Tolerances for the cost: a gradient step needs the cost to a few digits, not to 1e-8
# (the default of `Vmap`); the step budget bounds the checkpointed adjoint's memory.
_DEFAULT_METHOD = Vmap(rtol=1e-6, atol=1e-8, max_steps=4096)


# ---------------------------------------------------------------------------------------
# Parameters


def codesign_parameters(vehicle: Vehicle, controller: AbstractController) -> dict:
    """The parameters of `closed_loop_cost` as `vehicle` and `controller` have them: the
    rudder scales 1 (the vehicle's own rudder), the autopilot's gains and, for a
    `LineOfSight`, its lookahead and integral gain (floats).

    **Arguments:**

    - `vehicle`: one `remus_jax.Vehicle`.
    - `controller`: a `remus_jax.HeadingAutopilot` or `remus_jax.LineOfSight`.

    **Returns:** a dict of parameter name (`CODESIGN_PARAMETERS`) -> float, the start of
    `remus_jax.codesign`."""
    _check_controller(controller)
    out = {"area_scale": 1.0, "arm_scale": 1.0}
    out.update({name: float(v) for name, v in controller.gains().items()})
    return out


def apply_codesign(params: dict, vehicle: Vehicle, controller: AbstractController):
    """The vehicle and controller of a design: `vehicle` with its rudder scaled by the
    `area_scale` and `arm_scale` of `params` (`remus_jax.scale_rudder`) and `controller`
    with its gains (names as `CODESIGN_PARAMETERS`; missing names are kept), e.g. a
    `CodesignRun.params`.

    **Arguments:**

    - `params`: a dict of parameter name -> number (`codesign_parameters` gives the
      current ones).
    - `vehicle`: one `remus_jax.Vehicle`; `controller`: the controller to set the gains of.

    **Returns:** `(vehicle, controller)`.
    """
    check_single(vehicle, "apply_codesign")
    _check_controller(controller)
    _check_params(params, controller)
    return _apply(params, vehicle, controller)


def _names_for(controller) -> tuple:
    return _RUDDER + controller.gain_names


def _apply(params: dict, vehicle: Vehicle, controller: AbstractController):
    """`vehicle` with its rudder scaled and `controller` with the gains of `params` (any
    leaf may carry a batch axis)."""
    vehicle = scaled_rudder(vehicle, params.get("area_scale", 1.0), params.get("arm_scale", 1.0))
    return vehicle, controller.with_gains(params)


def _check_controller(controller):
    if not isinstance(controller, AbstractController):
        raise ParameterError("controller", "must be a remus_jax.HeadingAutopilot or remus_jax.LineOfSight",
                             type(controller).__name__)
    shapes = {np.shape(x) for x in jax.tree.leaves(controller)}
    if shapes - {()}:
        raise ParameterError("controller", "co-design takes one controller (scalar fields), not a batch",
                             sorted(shapes))


def _check_params(params, controller) -> None:
    if not isinstance(params, dict):
        raise ParameterError("params", "must be a dict of parameter name -> value", type(params).__name__)
    names = _names_for(controller)
    for name, value in params.items():
        if name not in names:
            raise ParameterError("params", f"unknown parameter {name!r} for a {type(controller).__name__} "
                                 f"(known: {', '.join(names)})", name)
        v = concrete(value)
        if v is None:
            continue
        if np.ndim(v) != 0:
            raise ParameterError(f"params.{name}", "must be a number (one design)", show(v))
        if not np.isfinite(v):
            raise ParameterError(f"params.{name}", "must be finite", show(v))
        if name in ("area_scale", "los_ki") and v < 0:  # the rules of scale_rudder and LineOfSight
            raise ParameterError(f"params.{name}", "must be >= 0", show(v))
        if name == "lookahead" and v <= 0:
            raise ParameterError("params.lookahead", "must be > 0 (m)", show(v))


# ---------------------------------------------------------------------------------------
# The cost


def _failures(status) -> dict:
    """The failed samples by status name (the counts of every code but success)."""
    return {k: c for k, c in status_counts(status).items() if k != "success"}


class ClosedLoopCost(Result):
    """What `closed_loop_cost` returns (jax arrays; n samples).

    - `cost`: J = `tracking` + weight `effort` + size_weight `size` (module docstring).
    - `tracking`: the mean over the samples that succeeded of the time mean of the
      squared tracking error (m^2 for a line of sight's cross-track error, rad^2 for a
      heading autopilot's heading error).
    - `effort`: the same mean of the squared rudder angle (rad^2).
    - `size`: (a - 1)^2 + (k - 1)^2 of the rudder scales.
    - `sample_tracking`, `sample_effort` (n,): per sample (NaN where it failed).
    - `status` (n,): per sample, `remus_jax.Status`.
    - `failed`: the number of samples left out (status != 0).
    """

    _SHAPE_FIELD: ClassVar[str] = "cost"
    _ORDER: ClassVar[tuple] = ("cost", "tracking", "effort", "size", "samples", "failed", "failures")

    cost: Any
    tracking: Any
    effort: Any
    size: Any
    sample_tracking: Any = result_field(None)
    sample_effort: Any = result_field(None)
    status: Any = result_field(("samples", np.size), ("failures", _failures))
    failed: Any


def _time_mean(x, ts):
    """The trapezoidal time mean of x (n, m) over the save times ts (m,)."""
    return jnp.trapezoid(x, ts, axis=-1) / (ts[-1] - ts[0])


def _samples(theta, vehicle, thrust, controller, currents, y0, t1, ts, method, bound):
    """(tracking (n,), effort (n,), status (n,)) of the batch, the parameters `theta`
    one copy per sample (leaves (n,)); `theta` may be `(parameters, currents)`, the
    currents then one copy per sample too (`_per_sample`)."""
    if isinstance(theta, tuple):
        theta, currents = theta
    n = y0.shape[0]
    batch = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,)), vehicle)
    batch, ctrl = _apply(theta, batch, controller)
    r = simulate_closed_loop(batch, thrust, ctrl, y0, t1, ts=np.asarray(ts), current=currents, method=method,
                             bound=bound)
    err = controller.tracking_error(r.heading_error, r.cross_track)
    ok = r.status == 0
    # The double where: a failed sample's inf or NaN must not reach its cotangent.
    err = jnp.where(ok[:, None], err, 0.0)
    delta = jnp.where(ok[:, None], r.rudder, 0.0)
    t = r.ts
    track, effort = _time_mean(err**2, t), _time_mean(delta**2, t)
    return jnp.where(ok, track, jnp.nan), jnp.where(ok, effort, jnp.nan), r.status


@eqx.filter_custom_vjp
def _masked_samples(theta, vehicle, thrust, controller, currents, y0, t1, ts, method, bound):
    return _samples(theta, vehicle, thrust, controller, currents, y0, t1, ts, method, bound)


@_masked_samples.def_fwd
def _masked_fwd(perturbed, theta, vehicle, thrust, controller, currents, y0, t1, ts, method, bound):
    del perturbed
    out, vjp = jax.vjp(lambda th: _samples(th, vehicle, thrust, controller, currents, y0, t1, ts, method, bound),
                       theta)
    return out, (vjp, out[2] == 0)


@_masked_samples.def_bwd
def _masked_bwd(residuals, grad_obj, perturbed, theta, *args):
    vjp, ok = residuals
    ct_track, ct_effort, _ = grad_obj
    zero = jnp.zeros(ok.shape, float_array(0.0).dtype)

    def masked(ct):
        return zero if ct is None else jnp.where(ok, ct, 0.0)

    status_ct = np.zeros(ok.shape, jax.dtypes.float0)
    (g,) = vjp((masked(ct_track), masked(ct_effort), status_ct))
    # Each sample's own gradient: a failed sample's NaN (0 * inf in its adjoint) is dropped here.
    return jax.tree.map(lambda leaf: None if leaf is None or leaf.dtype == jax.dtypes.float0 else
                        jnp.where(ok.reshape(ok.shape + (1,) * (jnp.ndim(leaf) - 1)), leaf, 0.0), g)


def _cost_of_samples(track, effort, status, params, weight, size_weight):
    ok = status == 0
    n_ok = jnp.sum(ok)
    denom = jnp.maximum(n_ok, 1)
    tracking = jnp.sum(jnp.where(ok, track, 0.0)) / denom
    eff = jnp.sum(jnp.where(ok, effort, 0.0)) / denom
    a, k = params.get("area_scale", 1.0), params.get("arm_scale", 1.0)
    size = (a - 1.0) ** 2 + (k - 1.0) ** 2
    cost = tracking + weight * eff + size_weight * size
    none = n_ok == 0
    return ClosedLoopCost(cost=jnp.where(none, jnp.inf, cost), tracking=jnp.where(none, jnp.inf, tracking),
                          effort=jnp.where(none, jnp.inf, eff), size=float_array(size), sample_tracking=track,
                          sample_effort=effort, status=status, failed=jnp.sum(~ok))


def _per_sample(currents, n: int) -> CurrentBatch:
    """A current of `remus_jax.currents` (shared, or a batch) as n currents, one per sample,
    every leaf with a leading axis n: so that each sample's share of the gradient with
    respect to the current's numbers is its own, and a failed sample's is dropped (the
    copies' gradients are summed back into a shared leaf's)."""
    current, axes, _ = batch_of(currents, "currents")
    one = lambda a, x: x if x is None or a == 0 else jnp.broadcast_to(x, (n,) + jnp.shape(x))  # noqa: E731
    return CurrentBatch(current=jax.tree.map(one, axes, current, is_leaf=lambda a: a is None), size=n)


def _cost(params, vehicle, thrust, controller, currents, y0, t1, ts, method, bound, weight, size_weight):
    n = y0.shape[0]
    theta = {k: jnp.broadcast_to(float_array(v), (n,)) for k, v in params.items()}
    if not isinstance(currents, Current):  # differentiable in the field's numbers too, sample by sample
        theta, currents = (theta, _per_sample(currents, n)), None
    track, effort, status = _masked_samples(theta, vehicle, thrust, controller, currents, y0, t1, ts, method,
                                            bound)
    return _cost_of_samples(track, effort, status, params, weight, size_weight)


def _prepare(vehicle, thrust, controller, currents, disturbances, t1, ts, method, weight, size_weight, where):
    """Validate the inputs of the cost at the edge; returns (y0 (n, 6), t1, ts tuple, method)."""
    check_single(vehicle, where)
    _check_controller(controller)
    if isinstance(currents, Current):
        shape = tuple(np.shape(currents.speed))
        if len(shape) != 1 or shape[0] < 1:
            raise ParameterError("currents", "must hold a batch of n >= 1 currents (leaves of shape (n,))", shape)
    elif currents is None or not isinstance(currents, (AbstractCurrent, CurrentBatch)):
        raise ParameterError("currents", "must be a remus_jax.Current with one current per sample (leading axis n), "
                             "e.g. from remus_jax.sample_currents, or any current of remus_jax.currents, shared or "
                             "one per sample (remus_jax.currents.stack)", type(currents).__name__)
    else:  # any current: one per sample, or one field for every sample (n from the disturbances)
        shape = closed_loop_current(currents, "currents")[2]
        if not shape and disturbances is not None:
            shape = tuple(np.shape(disturbances))[:1]
    n = shape[0] if shape else 1
    for name, value in (("weight", weight), ("size_weight", size_weight)):
        v = concrete(value)
        if v is not None and (np.ndim(v) != 0 or not np.isfinite(v) or v < 0):
            raise ParameterError(name, "must be a finite number >= 0", show(v))
    t1 = check_horizon(t1)
    # The default save times are simulate_closed_loop's: one compiled closed loop serves both.
    ts = np.linspace(0.0, t1, 201) if ts is None else np.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.size < 2 or not np.all(np.isfinite(ts)) or np.any(np.diff(ts) <= 0):
        raise ParameterError("ts", "must be at least two increasing, finite save times (s)", ts.shape)
    if ts[0] < 0 or ts[-1] > t1:
        raise ParameterError("ts", f"must lie within [0, t1] = [0, {t1:g}] s", (float(ts[0]), float(ts[-1])))
    method = _DEFAULT_METHOD if method is None else method
    if not (isinstance(method, AbstractBatchMethod) and method.supports_reverse_mode):
        raise ParameterError("method", "the cost is differentiated in reverse mode: a method that supports it, "
                             "remus_jax.Vmap()", type(method).__name__)
    d = jnp.zeros((n, 3))
    if disturbances is not None:
        d = float_array(disturbances)
        dv = concrete(d)
        if d.shape != (n, 3) or (dv is not None and not np.all(np.isfinite(dv))):
            raise ParameterError("disturbances", f"must be finite, of shape (n, 3) = ({n}, 3): (dv_r, dr, dpsi), "
                                 "e.g. from remus_jax.sample_disturbances", tuple(d.shape))
    # Straight running at U0, on the path heading along it (or at the set heading), disturbed.
    x0, y0_, psi0 = controller.intended_track()
    one = jnp.ones((n,))
    y0 = jnp.stack([forward_speed(vehicle, thrust) * one, d[:, 0], d[:, 1], x0 * one, y0_ * one, psi0 + d[:, 2]],
                   axis=1)
    return y0, t1, tuple(float(t) for t in ts), method


_cost_jit = eqx.filter_jit(_cost)


def closed_loop_cost(
    params: dict,
    vehicle: Vehicle,
    thrust,
    controller: AbstractController,
    currents: Current,
    *,
    t1,
    weight=0.0,
    size_weight=0.0,
    disturbances=None,
    ts=None,
    method: Vmap | None = None,
    bound=None,
) -> ClosedLoopCost:
    """The expected closed-loop cost of a design over a batch of sampled currents (module
    docstring): J = mean <e^2> + `weight` mean <delta^2> + `size_weight` ((a-1)^2 + (k-1)^2).

    **Arguments:**

    - `params`: a dict of parameter name (`CODESIGN_PARAMETERS`) -> number: the rudder's
      `area_scale` and `arm_scale` on `vehicle`'s rudder, the autopilot's `kp`, `ki`,
      `kd`, and a line of sight's `lookahead` and `los_ki`. Missing names keep the
      vehicle's and the controller's values (`codesign_parameters`). The cost is
      differentiable in these values (`jax.grad`, through diffrax's checkpointed adjoint),
      and in the numbers of a current of `remus_jax.currents` (a tidal amplitude, a
      vortex's circulation, a grid's values); the other inputs (a `Current`'s among
      them) get a zero gradient here (differentiate `remus_jax.simulate_closed_loop` for
      those).
    - `vehicle`, `thrust` (N, > 0): one vehicle and its thrust.
    - `controller`: one `remus_jax.LineOfSight` (tracking error: cross-track, m) or
      `remus_jax.HeadingAutopilot` (tracking error: heading error, rad).
    - `currents`: a `remus_jax.Current` of n steady currents (one per sample, e.g.
      `remus_jax.sample_currents`), or any current (a tide, a vortex, a gridded field:
      the expected cost over a field), shared by the samples (their number is that of
      `disturbances`, else 1) or one per sample (`remus_jax.currents.stack`, or a
      `remus_jax.currents.PerturbedCurrent` of per-sample offsets; docs/currents.md,
      "Monte Carlo and the closed loop in a current").
    - `t1` (s, > 0): the horizon; `ts` the save times of the time means (default 201
      times from 0 to t1, as `remus_jax.simulate_closed_loop`'s).
    - `weight` (>= 0; m^2/rad^2 for a line of sight, dimensionless for a heading
      autopilot): the price of the rudder effort; `size_weight` (>= 0) that of the rudder
      change.
    - `disturbances`: None (each sample starts in straight running on the path or the set
      heading) or (n, 3) initial (dv_r, dr, dpsi) added to it
      (`remus_jax.sample_disturbances`).
    - `method`: a `remus_jax.Vmap` (default `Vmap(rtol=1e-6, atol=1e-8, max_steps=4096)`);
      `bound` as `remus_jax.simulate_closed_loop`'s.

    **Returns:** a `ClosedLoopCost`: the cost, its parts, per-sample values and statuses;
    failed samples are left out of the means and of the gradient, and counted.
    """
    _check_controller(controller)
    _check_params(params, controller)
    y0, t1, ts, method = _prepare(vehicle, thrust, controller, currents, disturbances, t1, ts, method, weight,
                                  size_weight, "closed_loop_cost")
    # Values as arrays: a Python float would be a static argument, compiled again for each value.
    params = {k: float_array(v) for k, v in params.items()}
    return _cost_jit(params, vehicle, float_array(thrust), controller, currents, y0, t1, ts,
                     method, bound, float_array(weight), float_array(size_weight))


# ---------------------------------------------------------------------------------------
# The optimiser


def _value_and_grad(z, free, fixed, vehicle, thrust, controller, currents, y0, t1, ts, method, bound, weight,
                    size_weight):
    """The cost and its gradient in the log-parameters `z` (free where `free`; elsewhere the
    parameter is `fixed`), one compiled program for every free set."""
    names = _names_for(controller)

    def f(z):
        params = {name: jnp.where(free[i], jnp.exp(z[i]), fixed[i]) for i, name in enumerate(names)}
        c = _cost(params, vehicle, thrust, controller, currents, y0, t1, ts, method, bound, weight, size_weight)
        # A cost of inf (every sample failed) would give a NaN gradient through the where of `params`.
        return jnp.where(jnp.isfinite(c.cost), c.cost, 0.0), c

    (_, c), g = jax.value_and_grad(f, has_aux=True)(z)
    return c, jnp.where(free, g, 0.0)


_value_and_grad_jit = eqx.filter_jit(_value_and_grad)


class CodesignRun(Record):
    """One optimisation of `codesign` (numpy arrays and floats).

    - `name`: "codesign" (rudder and gains together), "gains_only" (the gains alone at the
      nominal rudder) or "passive_stable" (the gains alone at the passive-stability
      design).
    - `free`: the names optimised.
    - `params`: the best design, a dict name -> float (every parameter of the controller).
    - `cost`: its `ClosedLoopCost`.
    - `start_cost`: the `ClosedLoopCost` of the start.
    - `history`: the cost (steps + 1,) of every iterate, row 0 the start; `history_failed`
      the failed samples of each; `history_params` (steps + 1, p) the parameters
      (`param_names`); `best_step` the iterate returned.
    - `stability_margin`: `remus_jax.stability_margin` of the designed vehicle;
      `straight_line_stable` (> 0).
    - `wall_s`: the run's wall time (s).
    """

    name: str = eqx.field(static=True)
    free: tuple = eqx.field(static=True)
    param_names: tuple = result_field(None, static=True)
    params: dict
    cost: ClosedLoopCost
    start_cost: ClosedLoopCost
    history: Any
    history_failed: Any
    history_params: Any = result_field(None)
    best_step: int
    stability_margin: float
    straight_line_stable: bool
    wall_s: float


class CodesignResult(Record):
    """What `codesign` returns: the co-design and the two comparisons, each a `CodesignRun`.

    - `codesign`: the rudder (area, arm) and the gains optimised together, from the
      nominal rudder and the controller's gains.
    - `gains_only`: the gains alone, at the nominal rudder (the vehicle's own).
    - `passive_stable`: the gains alone, at the passive-stability design `passive_design`
      (`remus_jax.optimise_rudder` at `margin`, a `DesignResult`).
    - `settings`: the problem (weights, horizon, samples, bounds, optimiser steps).

    `stability_pays` says whether the passive-stable rudder with tuned gains costs less
    than the nominal rudder with tuned gains; `saving` is by how much, as a fraction of
    the latter's cost (negative: stability costs).
    """

    _DERIVED: ClassVar[tuple] = (
        derived("runs", lambda r: r.runs()),
        derived("answer/stability_pays", lambda r: r.stability_pays),
        derived("answer/saving_passive_vs_gains_only", lambda r: r.saving),
        derived("answer/codesign_vs_gains_only", lambda r: r._codesign_saving()),
        derived("answer/codesign_straight_line_stable", lambda r: bool(r.codesign.straight_line_stable)),
        derived("answer/codesign_stability_margin", lambda r: float(r.codesign.stability_margin)),
    )
    _ORDER: ClassVar[tuple] = ("settings", "passive_design", "runs", "answer")

    codesign: CodesignRun = result_field(None)
    gains_only: CodesignRun = result_field(None)
    passive_stable: CodesignRun = result_field(None)
    passive_design: Any
    settings: dict

    @property
    def area_scale(self) -> float:
        return float(self.codesign.params["area_scale"])

    @property
    def arm_scale(self) -> float:
        return float(self.codesign.params["arm_scale"])

    @property
    def gains(self) -> dict:
        return {k: v for k, v in self.codesign.params.items() if k not in _RUDDER}

    @property
    def stability_pays(self) -> bool:
        return float(self.passive_stable.cost.cost) < float(self.gains_only.cost.cost)

    @property
    def saving(self) -> float:
        g = float(self.gains_only.cost.cost)
        return (g - float(self.passive_stable.cost.cost)) / g

    def runs(self) -> dict:
        return {r.name: r for r in (self.codesign, self.gains_only, self.passive_stable)}

    def _codesign_saving(self) -> float:
        """The co-design's saving over the gains alone, as a fraction of the latter's cost."""
        g = float(self.gains_only.cost.cost)
        return (g - float(self.codesign.cost.cost)) / g


def _check_bounds(bounds, names):
    out = {}
    bounds = {} if bounds is None else bounds
    if not isinstance(bounds, dict):
        raise ParameterError("bounds", "must be a dict of parameter name -> (lower, upper)", type(bounds).__name__)
    for name in bounds:
        if name not in names:
            raise ParameterError("bounds", f"unknown parameter {name!r} (known: {', '.join(names)})", name)
    for name in names:
        # (0 < lower: the parameters are optimised on a log scale)
        out[name] = check_bounds_pair(f"bounds.{name}", bounds.get(name, DEFAULT_CODESIGN_BOUNDS[name]))
    return out


def _check_free(free, names, where="free"):
    try:
        free = tuple(free)
    except TypeError:
        raise ParameterError(where, "must be a sequence of parameter names", type(free).__name__) from None
    for name in free:
        if name not in names:
            raise ParameterError(where, f"unknown parameter {name!r} (known: {', '.join(names)})", name)
    if not free:
        raise ParameterError(where, "must name at least one parameter")
    return tuple(n for n in names if n in free)


def _optimise(name, free, start, names, bounds, optimiser, steps, problem, progress):
    """Projected optimisation of the log-parameters of `free` from `start` (dict)."""
    lo = np.array([math.log(bounds[n][0]) for n in names])
    hi = np.array([math.log(bounds[n][1]) for n in names])
    mask = np.array([n in free for n in names])
    fixed = jnp.asarray([start[n] for n in names], dtype=float)
    z = jnp.asarray(np.where(mask, np.log(np.where(mask, [start[n] for n in names], 1.0)), 0.0))
    lo_z, hi_z = jnp.asarray(np.where(mask, lo, 0.0)), jnp.asarray(np.where(mask, hi, 0.0))
    free_mask = jnp.asarray(mask)
    state = optimiser.init(z)
    costs, failed, path, records = [], [], [], []
    t0 = time.perf_counter()
    if progress is not None:
        progress(name, 0, steps, None, None)
    for step in range(steps + 1):
        c, g = _value_and_grad_jit(z, free_mask, fixed, *problem)
        costs.append(float(c.cost))
        failed.append(int(c.failed))
        path.append(np.where(mask, np.exp(np.asarray(z)), np.asarray(fixed)))
        records.append(c)
        if progress is not None:
            progress(name, step, steps, float(c.cost), int(c.failed))
        if step == steps:
            break
        updates, state = optimiser.update(g, state, z)
        z = optax.projections.projection_box(optax.apply_updates(z, updates), lo_z, hi_z)
    # The best iterate: fewest failed samples, then least cost.
    order = sorted(range(len(costs)), key=lambda i: (failed[i], costs[i] if math.isfinite(costs[i]) else math.inf, i))
    best = order[0]
    params = {n: float(path[best][i]) for i, n in enumerate(names)}
    return params, records[best], records[0], np.asarray(costs), np.asarray(failed), np.stack(path), best, \
        time.perf_counter() - t0


def codesign(
    vehicle: Vehicle,
    thrust,
    controller: AbstractController,
    currents: Current,
    *,
    t1,
    weight=0.0,
    size_weight=0.0,
    steps: int = 60,
    optimiser: optax.GradientTransformation | None = None,
    free=None,
    bounds: dict | None = None,
    margin: float = 0.05,
    disturbances=None,
    ts=None,
    method: Vmap | None = None,
    bound=None,
    progress: Callable | None = None,
) -> CodesignResult:
    """Co-design of the rudder and the gains: the design that minimises the expected
    closed-loop cost `closed_loop_cost` over the sampled currents, against tuning the
    gains alone (module docstring).

    **Arguments:**

    - `vehicle`, `thrust`, `controller`, `currents`, `t1`, `weight`, `size_weight`,
      `disturbances`, `ts`, `method`, `bound`: the problem, as `closed_loop_cost`'s.
    - `steps` (>= 0): optimiser steps per run (each one value and gradient).
    - `optimiser`: an optax `GradientTransformation` acting on the logarithms of the
      free parameters (default `optax.adam(0.05)`).
    - `free`: the names optimised in the co-design (default None: every parameter of the
      controller, `CODESIGN_PARAMETERS` less a line of sight's for a heading autopilot);
      the comparisons free the same names less the rudder's.
    - `bounds`: dict name -> (lower, upper), 0 < lower < upper (default
      `DEFAULT_CODESIGN_BOUNDS`); every start must lie within them.
    - `margin` (>= 0): the stability margin of the passive-stability design
      (`remus_jax.optimise_rudder(vehicle, margin)`).
    - `progress`: None or `progress(run, step, steps, cost, failed)`, called as each run
      starts (step 0, cost and failed None; the first run's first evaluation compiles)
      and after each evaluation. Every input is checked before the first call.

    **Returns:** a `CodesignResult`.
    """
    from .._design import optimise_rudder

    _check_controller(controller)
    names = _names_for(controller)
    free = _check_free(names if free is None else free, names)
    bounds = _check_bounds(bounds, names)
    try:
        steps = int(steps)
    except (TypeError, ValueError):
        raise ParameterError("steps", "must be an integer >= 0", steps) from None
    if steps < 0:
        raise ParameterError("steps", "must be >= 0", steps)
    if optimiser is None:
        optimiser = optax.adam(0.05)
    if not isinstance(optimiser, optax.GradientTransformation):
        raise ParameterError("optimiser", "must be an optax GradientTransformation (e.g. optax.adam(0.05))",
                             type(optimiser).__name__)
    y0, t1, ts, method = _prepare(vehicle, thrust, controller, currents, disturbances, t1, ts, method, weight,
                                  size_weight, "codesign")
    passive = optimise_rudder(vehicle, margin)  # validates the margin
    start = codesign_parameters(vehicle, controller)
    problem = (vehicle, float_array(thrust), controller, currents, y0, t1, ts, method, bound,
               float_array(weight), float_array(size_weight))
    gains = tuple(n for n in free if n not in _RUDDER)
    if not gains:
        raise ParameterError("free", "must name at least one gain besides the rudder scales (the comparisons "
                             "tune the gains alone)", free)
    passive_start = dict(start, area_scale=float(passive.area_scale), arm_scale=float(passive.arm_scale))
    plan = (("codesign", free, start), ("gains_only", gains, start), ("passive_stable", gains, passive_start))
    for name, run_free, run_start in plan:  # every start checked before the first run
        for n in run_free:
            if not (bounds[n][0] <= run_start[n] <= bounds[n][1]):
                raise ParameterError(f"bounds.{n}", f"the start {n} = {run_start[n]:g} of the {name} run lies "
                                     "outside its bounds", bounds[n])
    runs = {}
    for name, run_free, run_start in plan:
        params, best, first, hist, hist_failed, path, best_step, wall = _optimise(
            name, run_free, run_start, names, bounds, optimiser, steps, problem, progress)
        designed = scale_rudder(vehicle, params["area_scale"], params["arm_scale"])
        m = float(stability_margin(designed))
        runs[name] = CodesignRun(name=name, free=run_free, param_names=names, params=params, cost=best,
                                 start_cost=first, history=hist, history_failed=hist_failed, history_params=path,
                                 best_step=int(best_step), stability_margin=m, straight_line_stable=m > 0,
                                 wall_s=wall)
    settings = {
        "controller": type(controller).__name__,
        "samples": int(y0.shape[0]),
        "t1": t1,
        "save_times": len(ts),
        "weight": float(weight),
        "size_weight": float(size_weight),
        "steps": steps,
        "free": list(free),
        "bounds": {n: list(bounds[n]) for n in names},
        "margin": float(margin),
        "method": {"solver": type(method.solver).__name__, "rtol": method.rtol, "atol": method.atol,
                   "max_steps": method.max_steps},
        "disturbances": disturbances is not None,
    }
    return CodesignResult(codesign=runs["codesign"], gains_only=runs["gains_only"],
                          passive_stable=runs["passive_stable"], passive_design=passive, settings=settings)
