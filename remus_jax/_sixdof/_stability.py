"""Linearisation of the 6-DOF model and its vertical-plane stability at the trim
(docs/sixdof.md, "Linearisation and vertical stability"), and the stern-plane design
measures (docs/sixdof.md, "Stern planes: critical scales").

The Jacobian is `jax.jacfwd` of the one vector field `rates6`; the heave-pitch block
(w, q, theta) is judged by the Routh-Hurwitz terms of its cubic
(`remus_jax._stability.hurwitz_terms`, the one writing of them), whose smallest is the
margin; the Hopf speed and the critical plane scales are its zero crossings
(`remus_jax._design._critical.nearest_crossing`, the rudders' machinery).
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _aot
from .._design._critical import _WHICH, _check_which, _scaled, nearest_crossing
from .._errors import ParameterError
from .._results import Record, Result, complex_pairs, result_field
from .._stability import hurwitz_terms
from .._status import Status
from .._validate import as_states, check, check_bounds_pair, check_count, check_deflection, check_single, concrete
from .._vehicle import MISSING_6DOF, Vehicle
from ._field import N_STATES, rates6
from ._model import Model6, _compile6, check_six_dof, compile_model6
from ._trim import (_DR, _DS, Trim, _compile, _horizontal_speed, _is_concrete, _masked, _no_trim, _result, _state,
                    _trim_one, map_models, trim_model)

__all__ = ["VERTICAL", "HEAVE_PITCH", "ROLL", "jacobian6", "VerticalStability", "vertical_stability",
           "scale_planes", "scaled_planes", "HopfPoint", "hopf_speed", "critical_speed_vs_scale",
           "critical_plane_scale", "plane_eigenvalue_gradients"]

#: Indices in the 12-state vector of the vertical-plane states (u, w, q, theta, z_D), of
#: the heave-pitch block (w, q, theta) and of the roll mode (p, phi).
VERTICAL = (0, 2, 4, 10, 8)
HEAVE_PITCH = (2, 4, 10)
ROLL = (3, 9)


def scale_planes(vehicle: Vehicle, area_scale=1.0, arm_scale=1.0) -> Vehicle:
    """The 6-DOF vehicle with its stern-plane area multiplied by `area_scale` and arm by
    `arm_scale`, as `remus_jax.scale_rudder` does for the rudders: the `VerticalHull`'s
    share is kept, so the vertical totals (Zuw, Zuq, Muw, Muq) change by the difference of
    the planes' shares (docs/sixdof.md, "Control fins"), and the deflection gain
    G = rho cLa Sfin with the area. Differentiable in both factors; checked (finite,
    area_scale >= 0, arm_scale > 0) when concrete.

    **Arguments:** `vehicle` one 6-DOF vehicle or a batch; `area_scale` the factor on the
    planes' Sfin (default 1); `arm_scale` the factor on their xfin (default 1).

    **Returns:** the `Vehicle` with the scaled stern planes.
    """
    check_six_dof(vehicle, "scale_planes")
    check("area_scale", area_scale, "must be >= 0 (0: no stern-plane area)", lambda v: v >= 0)
    check("arm_scale", arm_scale, "must be > 0 (a factor on the stern planes' distance aft)", lambda v: v > 0)
    return scaled_planes(vehicle, area_scale, arm_scale)


def scaled_planes(vehicle: Vehicle, area_scale=1.0, arm_scale=1.0) -> Vehicle:
    """`scale_planes` of a checked vehicle and factors (the package's inner, traced calls)."""
    if vehicle.planes is None:
        raise ParameterError("vehicle.planes", MISSING_6DOF)
    planes = vehicle.planes
    return eqx.tree_at(lambda v: (v.planes.area, v.planes.arm), vehicle,
                       (planes.area * area_scale, planes.arm * arm_scale))


def _jac(model: Model6, y, dr, ds):
    """d rates6 / d y (12 x 12) at the state `y` (12,) of one model, calm water."""
    return jax.jacfwd(lambda y: jnp.stack(rates6(model, 0.0, tuple(y[i] for i in range(N_STATES)), None, dr, ds)))(y)


def jacobian6(system: Vehicle | Model6, state, dr=0.0, ds=0.0, *, thrust=None, speed=None):
    """The 12 x 12 Jacobian d y' / d y of the 6-DOF vector field `rates6` (docs/sixdof.md,
    "Linearisation and vertical stability"), by `jax.jacfwd`, in calm water.

    **Arguments:** `system` a single 6-DOF vehicle (compiled at `thrust` or `speed`, as
    `compile_model6`) or a single `Model6`; `state` the (12,) state (u, v, w, p, q, r, x_N,
    y_E, z_D, phi, theta, psi), velocities relative to the water; `dr`, `ds` the fixed
    rudder and stern-plane angles (rad; for a vehicle within their maximum deflections).

    **Returns:** J (12, 12), J[i, j] = d y_i' / d y_j (a jax array).
    """
    if isinstance(system, Model6):
        if thrust is not None or speed is not None:
            raise ParameterError("thrust, speed", "jacobian6: a Model6 carries its thrust; give neither")
        model = system
    elif isinstance(system, Vehicle):
        check_single(system, "jacobian6")
        dr = check_deflection(dr, system, "dr")
        ds = check_deflection(ds, system, "ds", "planes")
        model = compile_model6(system, thrust, speed=speed)
    else:
        raise ParameterError("system", "jacobian6 takes a remus_jax.Vehicle or a Model6", type(system).__name__)
    if np.ndim(model.U0) != 0:
        raise ParameterError("system", "jacobian6 takes a single vehicle or model, not a batch")
    y = jnp.asarray(as_states(state, "state", (N_STATES,), batch=False), jnp.result_type(float))
    f64 = jnp.result_type(float)
    return _jac(model, y, jnp.asarray(dr, f64), jnp.asarray(ds, f64))


def _sorted(ev):
    """Eigenvalues by decreasing real part (a pair's Im >= 0 member first)."""
    return jnp.sort(ev)[..., ::-1]


def _block(J, idx):
    idx = jnp.asarray(idx)
    return J[..., idx[:, None], idx[None, :]]


def _modes_one(model: Model6, speed, limit, hold: bool):
    """The trim of one model and the Jacobian there: (raw trim vector, status, J); J is
    NaN where the status is not `success` (no trim, no linearisation)."""
    full, status = _trim_one(model, speed, limit, hold)
    at = _masked(full, status)
    J = _jac(trim_model(model, at), jnp.stack(_state(at)), at[_DR], at[_DS])
    return full, status, J


def heave_pitch_margin(J):
    """The smallest Routh-Hurwitz term (`hurwitz_terms`) of the heave-pitch block of J:
    > 0 exactly when the block's three eigenvalues have negative real parts."""
    return jnp.min(jnp.stack(hurwitz_terms(_block(J, HEAVE_PITCH)), axis=-1), axis=-1)


class VerticalStability(Result):
    """The linearisation at a level trim (docs/sixdof.md, "Linearisation and vertical
    stability"), one or a batch.

    **Arguments** (its fields, jax arrays): `trim` the `Trim`; `jacobian` (..., 12, 12) the
    Jacobian of `rates6` there (not in `to_dict`); `eigenvalues` (..., 12) all of its
    eigenvalues, the coupled modes (complex, 1/s, by decreasing real part);
    `vertical_eigenvalues` (..., 5) those of the vertical-plane block (u, w, q, theta, z_D)
    (z_D is a pure integrator: one is 0); `heave_pitch_eigenvalues` (..., 3) those of the
    heave-pitch block (w, q, theta); `roll_eigenvalues` (..., 2) those of the roll block
    (p, phi); `hurwitz` (..., 3) the Routh-Hurwitz terms (a2, a0, a2 a1 - a0) of the
    heave-pitch cubic s^3 + a2 s^2 + a1 s + a0; `margin` their smallest (> 0: the block is
    stable); `status` the trim's. `stable` is margin > 0. An item whose trim is not
    `success` (`planes_saturated`, `not_converged`) has no verdict: its trim, Jacobian,
    eigenvalues and margin are NaN and `stable` is False; read `status`.
    """

    trim: Trim
    jacobian: Any = result_field(None)
    eigenvalues: Any = result_field(("eigenvalues", complex_pairs))
    vertical_eigenvalues: Any = result_field(("vertical_eigenvalues", complex_pairs))
    heave_pitch_eigenvalues: Any = result_field(("heave_pitch_eigenvalues", complex_pairs))
    roll_eigenvalues: Any = result_field(("roll_eigenvalues", complex_pairs))
    hurwitz: Any = result_field()
    margin: Any = result_field()
    status: Any = result_field(status=True)

    _DERIVED = ("stable",)
    _SINGLE = True

    @property
    def stable(self):
        """Whether the heave-pitch block is stable (every Routh-Hurwitz term > 0)."""
        return self.margin > 0


@eqx.filter_jit
def _stability_batch(model: Model6, speed, limit, hold: bool):
    def one(m, s, lm):
        full, status, J = _modes_one(m, s, lm, hold)
        return full, status, J

    full, status, J = map_models(one, model, speed, limit)
    ev = lambda idx: _sorted(jnp.linalg.eigvals(_block(J, idx)))  # noqa: E731
    return (full, status, J, _sorted(jnp.linalg.eigvals(J)), ev(VERTICAL), ev(HEAVE_PITCH), ev(ROLL),
            jnp.stack(hurwitz_terms(_block(J, HEAVE_PITCH)), axis=-1), heave_pitch_margin(J))


def vertical_stability(vehicle: Vehicle, speed=None, *, hold_speed: bool = False, thrust=None) -> VerticalStability:
    """The modes of the 6-DOF model at its level trim (`trim`, same arguments): the
    Jacobian of `rates6` by AD there, all 12 eigenvalues, the vertical-plane, heave-pitch
    and roll blocks' eigenvalues, and the Routh-Hurwitz terms of the heave-pitch cubic
    (docs/sixdof.md, "Linearisation and vertical stability"). The stern-plane limit is the
    trim's: for one vehicle a trim that does not exist is refused as `trim` refuses it.

    **Arguments:** `vehicle` one 6-DOF vehicle or a batch; `speed`, `hold_speed`,
    `thrust` as `trim`.

    **Returns:** a `VerticalStability`.
    """
    model, speed_arg = _compile(vehicle, speed, hold_speed, thrust, "vertical_stability")
    out = _aot.call("vertical6", _stability_batch, model, speed_arg, vehicle.planes.max_deflection, bool(hold_speed))
    full, status, J, ev, ev_v, ev_hp, ev_roll, hw, margin = out
    code = concrete(status)
    if code is not None and code.shape == () and int(code) != Status.success and _is_concrete(vehicle):
        raise _no_trim(vehicle, speed, hold_speed, thrust, full, status)
    tr = _result(full, status)
    return VerticalStability(trim=tr, jacobian=J, eigenvalues=ev, vertical_eigenvalues=ev_v,
                             heave_pitch_eigenvalues=ev_hp, roll_eigenvalues=ev_roll, hurwitz=hw, margin=margin,
                             status=status)


# --------------------------------------------------------------------------------------
# Speed sweeps and plane scales: the trim without the planes' limit (the modes of the trim
# the equations have, whatever the planes can reach), the thrust -Xu|u| U^2 at each speed.


def _model_at(vehicle: Vehicle, U) -> Model6:
    """The 6-DOF model of a checked vehicle at straight-running speed U (thrust -Xu|u| U^2,
    Eq. 13, docs/theory.md), traced."""
    return _compile6(vehicle, -vehicle.Xuu * U**2, U)


def _margin(vehicle: Vehicle, U, hold: bool):
    """The heave-pitch margin at the trim of a checked single vehicle at speed U (NaN
    where no trim converges)."""
    full, status, J = _modes_one(_model_at(vehicle, U), U, jnp.inf, hold)
    return jnp.where(status == Status.success, heave_pitch_margin(J), jnp.nan)


def _hopf(vehicle, speeds, zg, hold: bool, sensitivities: bool):
    """The Hopf speed on the grid `speeds` (the first loss of stability from its low end) and,
    with `sensitivities`, its derivatives in the planes' area and arm scales and in zg
    (implicit function theorem on the margin; else NaN). Traced."""
    def m(U, a, k, z):
        v = eqx.tree_at(lambda v: v.vertical.zg, scaled_planes(vehicle, a, k), z)
        return _margin(v, U, hold)

    one = jnp.ones_like(zg)
    found, exact, at, U, ok = nearest_crossing(lambda U: m(U, one, one, zg), speeds, centre=speeds[0])
    U = jnp.where(exact, at, U)
    if not sensitivities:
        return U, found & ok, jnp.full((3,), jnp.nan)
    def derivatives(U):
        g = jax.grad(m, argnums=(0, 1, 2, 3))(U, one, one, zg)
        return jnp.stack([-gi / g[0] for gi in g[1:]])

    # only at a Hopf point found: elsewhere the trim (and its implicit derivative) may not
    # exist, and the adjoint's linear solve would refuse its non-finite input
    sens = jax.lax.cond(found & ok, derivatives, lambda U: jnp.full((3,), jnp.nan, U.dtype), U)
    return U, found & ok, sens


@eqx.filter_jit
def _hopf_program(vehicle, speeds, area, arm, hold: bool, sensitivities: bool):
    return _hopf(scaled_planes(vehicle, area, arm), speeds, vehicle.vertical.zg, hold, sensitivities)


class HopfPoint(Record):
    """Where the heave-pitch mode loses stability as the speed grows (`hopf_speed`).

    **Arguments** (its fields, floats): `speed` U (m/s; None where the margin does not
    change sign in the bounds); `d_area`, `d_arm` dU/d(area scale), dU/d(arm scale) of the
    stern planes (m/s per unit scale) and `d_zg` dU/d zg ((m/s)/m): how the point moves
    (the implicit function theorem on the Routh-Hurwitz margin).
    """

    speed: Any
    d_area: Any = None
    d_arm: Any = None
    d_zg: Any = None


def _speeds(bounds, n_grid):
    lo, hi = check_bounds_pair("bounds", bounds)
    return np.linspace(lo, hi, check_count("n_grid", n_grid, 3)).astype(jnp.result_type(float))


def hopf_speed(vehicle: Vehicle, *, bounds=(0.1, 3.0), n_grid: int = 30, hold_speed: bool = False,
               sensitivities: bool = True) -> HopfPoint:
    """The speed at which the heave-pitch block at the level trim loses stability (a complex
    pair crosses the imaginary axis: the Hopf point; docs/sixdof.md, "Linearisation and
    vertical stability"): the first sign change of the Routh-Hurwitz margin on a grid of
    speeds, located by bisection (optimistix, 1e-14), the thrust -Xu|u| U^2 at each speed
    (or the horizontal speed held, `hold_speed`), the planes' deflection unlimited. It
    needs a trim at every speed (W = B, or a small W - B): with B != W the trim branch
    folds at low speed (`max_buoyancy`'s `limit_up == "fold"`: no level trim whatever the
    deflection), and where the grid's low end has no trim the speed is None.

    **Arguments:** `vehicle` a single 6-DOF vehicle; `bounds` the (lower, upper) speeds
    (m/s); `n_grid` the grid's size (>= 3); `hold_speed` as `trim`; `sensitivities`
    False leaves the derivatives out (None; a smaller program, compiled faster).

    **Returns:** a `HopfPoint`; where no sign change is found (or no trim), `speed` and
    the derivatives are None.
    """
    check_six_dof(vehicle, "hopf_speed")
    check_single(vehicle, "hopf_speed")
    speeds = _speeds(bounds, n_grid)
    one = jnp.ones((), jnp.result_type(float))
    if not isinstance(sensitivities, (bool, np.bool_)):
        raise ParameterError("sensitivities", "must be True or False", sensitivities)
    U, ok, sens = _aot.call("hopf6", _hopf_program, vehicle, jnp.asarray(speeds), one, one, bool(hold_speed),
                            bool(sensitivities))
    if not bool(ok):
        return HopfPoint(speed=None)
    if not sensitivities:
        return HopfPoint(speed=float(U))
    d = np.asarray(sens)
    return HopfPoint(speed=float(U), d_area=float(d[0]), d_arm=float(d[1]), d_zg=float(d[2]))


def critical_speed_vs_scale(vehicle: Vehicle, area_scales, arm_scales=None, *, bounds=(0.1, 3.0), n_grid: int = 30,
                            hold_speed: bool = False) -> np.ndarray:
    """`hopf_speed` of the vehicle with its stern planes scaled (`scale_planes`), for each
    pair of scales (the one compiled program of `hopf_speed(..., sensitivities=False)`,
    called per pair).

    **Arguments:** `vehicle` a single 6-DOF vehicle; `area_scales` (n,) factors on the
    planes' area; `arm_scales` (n,) factors on their arm (default 1); `bounds`, `n_grid`,
    `hold_speed` as `hopf_speed`.

    **Returns:** a numpy array (n,) of speeds (m/s): `inf` where the heave-pitch block is
    stable (margin > 0) at every speed of the grid (no loss of stability within the
    bounds), NaN where there is no answer (the margin does not change sign and is not
    positive throughout: unstable throughout, or no level trim at some speed of the grid).
    """
    check_six_dof(vehicle, "critical_speed_vs_scale")
    check_single(vehicle, "critical_speed_vs_scale")
    a = np.asarray(check("area_scales", area_scales, "must be >= 0", lambda v: v >= 0), dtype=float).reshape(-1)
    k = np.ones_like(a) if arm_scales is None else np.asarray(
        check("arm_scales", arm_scales, "must be > 0", lambda v: v > 0), dtype=float).reshape(-1)
    if k.shape != a.shape:
        raise ParameterError("arm_scales", "must have the shape of area_scales", k.shape)
    speeds, f64 = jnp.asarray(_speeds(bounds, n_grid)), jnp.result_type(float)
    out = []
    for ai, ki in zip(a, k):  # one compiled program (hopf_speed's), called per pair of scales
        U, ok, _ = _hopf_program(vehicle, speeds, jnp.asarray(ai, f64), jnp.asarray(ki, f64), bool(hold_speed),
                                 False)
        if bool(ok):
            out.append(float(U))
        else:
            m = np.asarray(_grid_margins(vehicle, speeds, jnp.asarray(ai, f64), jnp.asarray(ki, f64),
                                         bool(hold_speed)))
            out.append(np.inf if np.all(m > 0) else np.nan)  # NaN margins (no trim) are not > 0
    return np.array(out)


@eqx.filter_jit
def _grid_margins(vehicle, speeds, area, arm, hold: bool):
    """The heave-pitch margin at each speed of `speeds` of the vehicle with its planes scaled."""
    v = scaled_planes(vehicle, area, arm)
    return jax.vmap(lambda U: _margin(v, U, hold))(speeds)


@eqx.filter_jit
def _critical_planes(vehicle, code, U, ks, hold: bool):
    return nearest_crossing(lambda k: _margin(_scaled(vehicle, code, k, scaled_planes), U, hold), ks)


def critical_plane_scale(vehicle: Vehicle, which: str = "area", speed=None, *, bounds=(0.05, 8.0),
                         n_grid: int = 80, hold_speed: bool = False):
    """The stern-plane scale at which the heave-pitch block at the level trim becomes
    stable (its Routh-Hurwitz margin crosses zero; docs/sixdof.md, "Stern planes: critical
    scales"): "area" (the planes' Sfin, arm fixed) or "arm" (xfin, area fixed), the crossing
    nearest to the nominal scale 1 within `bounds`, bracketed on a vmapped grid of
    `n_grid` scales and located by bisection, as `remus_jax.critical_scale` does for the
    rudders; the thrust -Xu|u| U^2 (or the speed held), the planes' deflection unlimited.

    **Arguments:** `vehicle` a single 6-DOF vehicle; `which` "area" or "arm"; `speed` U
    (m/s, default 1.5); `bounds` the (lower, upper) scales; `n_grid` (>= 3); `hold_speed`.

    **Returns:** the critical scale (a float), or None when the margin does not change sign
    within `bounds`.
    """
    check_six_dof(vehicle, "critical_plane_scale")
    check_single(vehicle, "critical_plane_scale")
    _check_which(which)
    U = 1.5 if speed is None else speed
    U = check("speed", U, "must be > 0 (m/s)", lambda v: v > 0)
    lo, hi = check_bounds_pair("bounds", bounds)
    ks = np.linspace(lo, hi, check_count("n_grid", n_grid, 3)).astype(jnp.result_type(float))
    f64 = jnp.result_type(float)
    found, exact, at, k, ok = _critical_planes(vehicle, np.int32(_WHICH.index(which)), jnp.asarray(U, f64),
                                               jnp.asarray(ks), bool(hold_speed))
    if not bool(found):
        return None
    if bool(exact):
        return float(at)
    return float(k) if bool(ok) else None


@eqx.filter_jit
def _gradients(vehicle, U, hold: bool):
    def ev(p):
        full, status, J = _modes_one(_model_at(scaled_planes(vehicle, p[0], p[1]), U), U, jnp.inf, hold)
        return _sorted(jnp.linalg.eigvals(_block(J, HEAVE_PITCH)))

    p = jnp.ones((2,), jnp.result_type(float))
    return ev(p), jax.jacfwd(ev)(p)


def plane_eigenvalue_gradients(vehicle: Vehicle, speed=None, *, hold_speed: bool = False):
    """The heave-pitch eigenvalues at the level trim and their derivatives with respect to
    the stern-plane area and arm scales (`scale_planes`, at (1, 1)), by JAX autodiff through
    the trim (implicit function theorem) and the eigenvalues (docs/sixdof.md, "Stern planes:
    critical scales"); defined where the eigenvalues are distinct.

    **Arguments:** `vehicle` a single 6-DOF vehicle; `speed` U (m/s, default 1.5; the
    thrust -Xu|u| U^2, or the speed held with `hold_speed`).

    **Returns:** (eigenvalues (3,), gradients (3, 2)): complex jax arrays, the eigenvalues
    by decreasing real part, row i eigenvalue i, columns d/d(area scale), d/d(arm scale) (1/s).
    """
    check_six_dof(vehicle, "plane_eigenvalue_gradients")
    check_single(vehicle, "plane_eigenvalue_gradients")
    U = check("speed", 1.5 if speed is None else speed, "must be > 0 (m/s)", lambda v: v > 0)
    return _gradients(vehicle, jnp.asarray(U, jnp.result_type(float)), bool(hold_speed))
