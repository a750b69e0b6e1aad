"""The steady turn at a fixed rudder angle and its diameter (Eq. 17), differentiable in
the vehicle by the implicit function theorem: what the turning constraint of the rudder
design is made of.

The steady turn is an equilibrium of Eq. 11 with the rudder deflected by dr
(docs/theory.md, "Rudder deflection"). Eq. 11 with its rudder term is homogeneous of
degree 2 in (u, v, r) and T for forward running (so is the fin's stall: its angle of
attack dr - (v + xfin r)/u depends only on the ratios), so with u > 0 the sway and yaw
rows, divided by u^2, depend only on the drift ratio beta = v/u and the non-dimensional
turn rate rho = r L/u: two equations in two unknowns that do not involve the thrust. The
surge row then gives the speed, u^2 = -T'/q with q the surge row's quadratic part at
(1, beta, rho/L). The turning diameter `2 sqrt(u^2 + v^2)/|r| = 2 L sqrt(1 + beta^2)/|rho|`
(Eq. 17) therefore does not depend on the thrust either. The rows are evaluated by the
one vector field (`remus_jax._fields.rates`) at u = 1 m/s, never restated.

The two equations are solved by `optimistix.Newton` (`remus_jax._equilibria.newton_root`),
whose default adjoint (`optimistix.ImplicitAdjoint`) differentiates the solution by the
implicit function theorem, to any order (the design's Newton solver uses the Hessian).

**Which branch.** Newton starts on the side where the rudder turns the vehicle:
rho of the sign of Q dr (the yaw acceleration the rudder gives, Eq. 12's Q; positive dr
turns a vehicle with stern rudders to port, r < 0) and a drift of the opposite sign,
(beta, rho) = (-0.3 s, 0.6 s), s = sign(Q dr). At full rudder the spiral curve of the
REMUS presets is single-valued, so there is one steady turn. Where it is not (a
straight-line-unstable vehicle at a rudder angle inside its hysteresis loop, below about
5 deg for the nominal CFD vehicle), three forward steady turns coexist: one turning with
the rudder (the outer, stable branch of the spiral curve), and a saddle and a stable turn
both turning against it; the one taken is the turn *with* the rudder, and a solve that
ends on another is reported as "not_with_rudder". The design's turning constraint is on
that turn, the one a turning circle from straight running settles to at full rudder.

The design's Newton solver does not nest this solve in its steps: it solves the KKT
conditions and the steady-turn equations together (`remus_jax._design._rudder`), and
uses `turn_rows` and `diameter_of_ratios` from here for that.
"""


from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._equilibria import newton_root
from ._errors import ParameterError
from ._fields import rates
from ._validate import batch_shape, check, check_deflection, check_vehicle, concrete, float_array, show
from ._model import Model, _compile, compile_checked
from ._results import Result, result_field
from ._stability import hurwitz_stable, jacobian
from ._status import Status
from ._vehicle import DEFAULT_SPEED, Vehicle

__all__ = ["SteadyTurn", "steady_turning_diameter", "steady_turn_of",
           "turning_diameter_over_length", "turn_ratios", "turn_rows", "diameter_of_ratios", "has_stall"]

#: What `SteadyTurn.status` can say (`remus_jax.Status` codes): `success` (a stable steady
#: turn with the rudder), `not_converged` (Newton did not converge, or gave no finite
#: forward turn: no steady forward speed, q >= 0), `not_with_rudder` (Newton converged on a
#: steady state that does not turn with the rudder: a turn against it, or none, as for a
#: rudder without authority), `unstable` (the turn with the rudder is not stable: it is
#: not run). The design takes the worst over several turns as the largest code.
_SUCCESS, _NOT_CONVERGED, _NOT_WITH_RUDDER, _UNSTABLE = (
    Status.success, Status.not_converged, Status.not_with_rudder, Status.unstable)

_START = (-0.3, 0.6)  # (beta, rho) times s = sign(Q dr): see the module docstring
_TOL = 1e-13  # Newton's rtol and atol
_MAX_STEPS = 50


def _rows(y, args):
    """The sway and yaw rows of Eq. 11 at (u, v, r) = (1, beta, rho/L) (m/s, m/s, rad/s)."""
    model, dr = args
    one = jnp.ones_like(y[0])
    return rates(model, jnp.stack([one, y[0], y[1] / model.length]), rudder=dr)[1:]


def _solve_ratios(model: Model, rudder):
    """Newton for (beta, rho) from the start on the rudder's side. **Returns:** `(y, s,
    converged)`, s = sign(Q dr) the side the rudder turns to."""
    s = jnp.sign(model.coefficients.Q * rudder)
    y0 = jnp.asarray(_START, dtype=jnp.result_type(float)) * s
    y, converged = newton_root(_rows, y0, (model, rudder), _TOL, _TOL, _MAX_STEPS)
    return y, s, converged


def _state(model: Model, y):
    """The steady (u, v, r) of the ratios y = (beta, rho) at the model's thrust: u^2 q + T' = 0
    with q the surge row's quadratic part at (1, beta, rho/L); and whether q < 0 (a forward
    steady speed exists)."""
    zero = jnp.zeros(3, dtype=jnp.result_type(float))
    t_prime = rates(model, zero)[0]
    q = rates(model, jnp.stack([jnp.ones_like(y[0]), y[0], y[1] / model.length]))[0] - t_prime
    forward = q < 0
    u = jnp.sqrt(jnp.where(forward, -t_prime / jnp.where(forward, q, -1.0), 1.0))
    return jnp.stack([u, u * y[0], u * y[1] / model.length]), forward


def steady_turn_of(model: Model, rudder):
    """The steady turn of one compiled model at rudder angle `rudder` (rad): traceable,
    differentiable (implicit function theorem), vmappable.

    **Returns:** `(nu, status)`: the steady (u, v, r) (m/s, m/s, rad/s) at the model's
    thrust and a `remus_jax.Status` code.
    """
    y, s, converged = _solve_ratios(model, rudder)
    nu, forward = _state(model, y)
    converged = converged & forward
    with_rudder = (jnp.sign(y[1]) == s) & (s != 0)
    stable = hurwitz_stable(jacobian(model, nu=jax.lax.stop_gradient(nu), rudder=rudder))
    status = jnp.where(~converged, _NOT_CONVERGED,
                       jnp.where(~with_rudder, _NOT_WITH_RUDDER, jnp.where(stable, _SUCCESS, _UNSTABLE)))
    return nu, status.astype(jnp.int32)


def _diameter(nu):
    # Eq. 17 (as `remus_jax.turning_circle`, traceable): twice sqrt(u^2 + v^2)/|r|.
    return 2 * jnp.hypot(nu[..., 0], nu[..., 1]) / jnp.abs(nu[..., 2])


def diameter_of_ratios(y):
    """The steady turning diameter in body lengths from the ratios (beta, rho): Eq. 17 at
    (1, beta, rho), 2 sqrt(1 + beta^2)/|rho|."""
    return _diameter(jnp.stack([jnp.ones_like(y[0]), y[0], y[1]]))


def has_stall(vehicle: Vehicle) -> bool:
    """Whether the model of `vehicle` carries the fin's stall (as `compile_model` decides:
    a traced or finite stall angle); a static choice made at the edge."""
    angle = concrete(vehicle.rudder.stall_angle)
    return angle is None or not bool(np.all(np.isinf(angle)))


def _design_model(vehicle: Vehicle, stall: bool) -> Model:
    # Compiled at U0 = 1 m/s (traced: no checks); the diameter does not depend on the thrust.
    return _compile(vehicle, -vehicle.Xuu, stall)


def turning_diameter_over_length(vehicle: Vehicle, rudder, stall: bool):
    """The steady turning diameter in body lengths of one vehicle (traced: no checks) at
    `rudder` (rad), and its status code. `stall` (static) as `has_stall`."""
    model = _design_model(vehicle, stall)
    nu, status = steady_turn_of(model, rudder)
    return _diameter(nu) / model.length, status


def turn_ratios(vehicle: Vehicle, rudder, stall: bool):
    """The ratios (beta, rho) of the steady turn of one (traced) vehicle, by Newton, with
    no check of branch or stability: a start for the design's full-space Newton solves."""
    return _solve_ratios(_design_model(vehicle, stall), rudder)[0]


def turn_rows(vehicle: Vehicle, y, rudder, stall: bool):
    """The sway and yaw rows (Eq. 11) at the ratios y = (beta, rho) of one (traced)
    vehicle: zero at its steady turns (the residual `turn_ratios` solves)."""
    return _rows(y, (_design_model(vehicle, stall), rudder))


class SteadyTurn(Result):
    """The steady turn at a fixed rudder angle (arrays; a leading axis for a batch).

    `rudder` the rudder angle (rad); `state` (..., 3) the steady (u, v, r) (m/s, m/s,
    rad/s) at the thrust given; `diameter` the steady turning diameter 2 sqrt(u^2 +
    v^2)/|r| (m, Eq. 17), `diameter_over_length` the same in body lengths (both
    independent of the thrust); `status` a `remus_jax.Status` code per item
    (the numbers of an item whose status is not `success` mean nothing).
    """

    rudder: Any = result_field(("rudder_deg", "deg"))
    state: Any = result_field(("u", lambda s: s[0]), ("v", lambda s: s[1]), ("r", lambda s: s[2]))
    diameter: Any = result_field(valid="status")
    diameter_over_length: Any = result_field(valid="status")
    status: Any = result_field(status=True)

    @property
    def ok(self):
        return self.status == _SUCCESS


@eqx.filter_jit
def _steady_turns(models: Model, rudders):
    def one(model, dr):
        nu, status = steady_turn_of(model, dr)
        d = _diameter(nu)
        return SteadyTurn(rudder=dr, state=nu, diameter=d, diameter_over_length=d / model.length, status=status)

    shape = jnp.shape(rudders)  # every leaf of `models` has this shape (one scalar per vehicle)
    flat = jax.tree.map(lambda a: jnp.reshape(a, (-1,)), (models, rudders))
    out = jax.vmap(one)(*flat)
    return jax.tree.map(lambda a: jnp.reshape(a, shape + jnp.shape(a)[1:]), out)


def steady_turning_diameter(vehicle: Vehicle, rudder=None, *, thrust=None) -> SteadyTurn:
    """The steady turn and its diameter at a fixed rudder angle (the steady part of a
    turning circle), differentiable in the vehicle (`jax.grad` through the result sees
    the implicit function theorem; the module docstring says which turn is taken).

    **Arguments:**

    - `vehicle`: one vehicle or a batch (leaves with leading axes).
    - `rudder`: the rudder angle (rad), nonzero and within `Rudder.max_deflection`; one
      number or one per vehicle of a batch. Default: each vehicle's maximum deflection.
      Positive turns a vehicle with stern rudders to port; the diameter is the same for
      -dr (the mirror turn).
    - `thrust`: T (N, > 0) for the steady speeds in `state`; default the thrust of
      straight running at `DEFAULT_SPEED` (1.5 m/s). The diameter does not depend on it.

    **Returns:** a `SteadyTurn`, with a status per item (never an exception from inside).
    """
    check_vehicle(vehicle, "steady_turning_diameter")
    shape = batch_shape(vehicle)
    model = compile_checked(vehicle, speed=DEFAULT_SPEED) if thrust is None else compile_checked(vehicle, thrust)
    if rudder is None:
        rudder = vehicle.rudder.max_deflection
    else:
        check("rudder", rudder, "must be a finite rudder angle (rad)", None)
        r = concrete(rudder)
        if r is not None and np.any(r == 0):
            raise ParameterError("rudder", "must be nonzero (at 0 the rudder sets no direction of turn)", show(r))
        check_deflection(rudder, vehicle)
    try:
        rudder = jnp.broadcast_to(float_array(rudder), shape)
        model = jax.tree.map(lambda a: jnp.broadcast_to(a, shape), model)
    except ValueError:
        raise ParameterError("rudder" if np.ndim(rudder) else "thrust",
                             f"must be one number or one per vehicle {shape}") from None
    return _steady_turns(model, rudder)
