"""The compiled model: the reduced coefficients of Eq. 12 and the operating point,
computed once from a vehicle and a thrust (or speed).

Eq. 10 is linear in the accelerations (u', v', r'). Its surge row decouples; its sway
and yaw rows form the 2x2 system

    [[1, E], [F, 1]] [v', r']^T = [sway forces/(m + a22), yaw moments/(Izz + a66)]^T

whose solution, with the Coriolis, Munk and drag terms collected, is Eq. 11 with the
coefficients below. `1 - E F` is the determinant of that system. The rudder deflection
dr adds `Yuudr u|u| dr` and `Nuudr u|u| dr` to the sway and yaw rows (docs/theory.md,
"Rudder deflection"), which the same solution turns into `P u|u| dr` in v' and
`Q u|u| dr` in r'.

Every public entry point builds one `Model` (`compile_model`), validating the vehicle
and the thrust there; the vector fields, equilibria, integrators, linear tails, design
measure and Monte Carlo take the model and never reduce a vehicle again.
"""


import dataclasses
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._errors import ParameterError
from ._misc import module_repr
from ._validate import check, check_model, check_vehicle, concrete, float_array, show
from ._vehicle import Vehicle

__all__ = ["Coefficients", "reduced_coefficients", "FinStall", "BodyInertia", "Model", "compile_model"]


class Coefficients(eqx.Module):
    """The coefficients of Eq. 11 (Eq. 12 names), with the thrust's divisor.

    `u' = A v r + D r^2 + alpha u|u| + T'`, `v' = G u v + H u r + K v|v| + M r|r|`,
    `r' = I u v + J u r + L v|v| + N r|r|`, with `T' = T * inv_m11`,
    `inv_m11 = 1/(m + a11)`; the rudder deflection dr adds `P u|u| dr` to v' and
    `Q u|u| dr` to r'. The intermediate `B`, `C`, `E`, `F` are kept for inspection.
    """

    A: Any
    D: Any
    alpha: Any
    inv_m11: Any
    B: Any
    C: Any
    E: Any
    F: Any
    G: Any
    H: Any
    I: Any  # noqa: E741 - the paper's name
    J: Any
    K: Any
    L: Any
    M: Any
    N: Any
    P: Any
    Q: Any

    def __repr__(self):
        return module_repr(self)


def reduced_coefficients(vehicle: Vehicle) -> Coefficients:
    """Eq. 12: the reduced coefficients of the horizontal-plane equations from a vehicle.

    Pure and differentiable in every field of `vehicle`; works on a batched vehicle
    (leaves with a leading axis) elementwise. Jitted (inside a traced function it is
    inlined): called eagerly, its few dozen scalar operations would each be dispatched on
    their own. Refuses float32 (`jax_enable_x64` off, or a vehicle of float32 leaves).

    The rudder-deflection coefficients (docs/theory.md, "Rudder deflection"):
    `Yuudr = rho cLa Sfin`, `Nuudr = rho cLa Sfin xfin`, `b5 = Yuudr/(m + a22)`,
    `g5 = Nuudr/(Izz + a66)`, `P = (b5 - E g5)/(1 - E F)`, `Q = (g5 - F b5)/(1 - E F)`.

    **Arguments:** `vehicle` one vehicle or a batch.

    **Returns:** the `Coefficients` (jax arrays of the vehicle's batch shape): A ... N of
    Eq. 12, `inv_m11` = 1/(m + a11) (1/kg, the thrust's divisor) and P, Q.
    """
    check_vehicle(vehicle, "reduced_coefficients")
    return _reduced_coefficients(vehicle)


@eqx.filter_jit
def _reduced_coefficients(vehicle: Vehicle) -> Coefficients:
    h = vehicle.hull
    m11 = h.m + h.a11
    m22 = h.m + h.a22
    i66 = h.Izz + h.a66
    mxg = h.m * h.xg + h.a26

    A = m22 / m11
    D = mxg / m11
    alpha = vehicle.Xuu / m11
    B = -1.0 / A
    C = -(h.a22 - h.a11) / i66
    E = mxg / m22
    F = mxg / i66
    b1, b2, b3, b4 = (vehicle.Yvv / m22, vehicle.Yrr / m22, vehicle.Yuv / m22, vehicle.Yur / m22)
    g1, g2, g3, g4 = (vehicle.Nvv / i66, vehicle.Nrr / i66, vehicle.Nuv / i66, vehicle.Nur / i66)
    lift = vehicle.rudder.rho * vehicle.rudder.cl_alpha * vehicle.rudder.area
    b5 = lift / m22
    g5 = lift * vehicle.rudder.arm / i66
    det = 1.0 - E * F
    return Coefficients(
        A=A,
        D=D,
        alpha=alpha,
        inv_m11=1.0 / m11,
        B=B,
        C=C,
        E=E,
        F=F,
        G=(b3 - E * (C + g3)) / det,
        H=(b4 + B - E * (g4 - F)) / det,
        I=(C + g3 - F * b3) / det,
        J=(g4 - F - F * (B + b4)) / det,
        K=(b1 - E * g1) / det,
        M=(b2 - E * g2) / det,
        L=(g1 - F * b1) / det,
        N=(g2 - F * b2) / det,
        P=(b5 - E * g5) / det,
        Q=(g5 - F * b5) / det,
    )


class FinStall(eqx.Module):
    """The rudder's stall, for the vector field (docs/manoeuvres.md, "Fin stall"): `arm`
    the rudder's axial position xfin (m) and `angle` the stall angle (rad) of the fin's
    effective angle of attack dr - (v + xfin r)/u."""

    arm: Any
    angle: Any

    def __repr__(self):
        return module_repr(self)


class BodyInertia(eqx.Module):
    """The masses a current's Eq. 2 terms take (docs/theory.md, "Non-uniform and unsteady
    current (Eq. 2, Eq. 3)"): `m` the vehicle's mass (kg), `mxg` = m xg (kg m), the added
    masses `a11`, `a22` (kg) and `a26` (kg m), `i66` = Izz + a66 (kg m^2), and `displaced`
    m_F, the displaced fluid's mass (kg). `compile_model` sets m_F = m: the horizontal-plane
    model has no heave, so the vehicle's weight is taken to balance its buoyancy (a
    neutrally buoyant vehicle); `eqx.tree_at(lambda mo: mo.inertia.displaced, model, mF)`
    gives a model of another displacement."""

    m: Any
    mxg: Any
    a11: Any
    a22: Any
    a26: Any
    i66: Any
    displaced: Any

    def __repr__(self):
        return module_repr(self)


class Model(eqx.Module):
    """A vehicle compiled at an operating point: what every computation takes.

    `coefficients` the reduced coefficients of Eq. 12 (`Coefficients`); `thrust` T (N);
    `U0` = sqrt(-T / Xu|u|) the surge speed of the straight-running equilibrium x0
    (Eq. 13, m/s); `length` the hull length L (m), which makes rates non-dimensional;
    `stall` a `FinStall`, or None when the rudder does not stall (`Rudder.stall_angle`
    infinite: the vector field is then exactly the linear fin model's); `inertia` the
    `BodyInertia` that a current's Eq. 2 terms take (None: a model that takes none). A batch of
    vehicles gives a model whose leaves carry the batch's leading axis. Build with
    `compile_model`; the fields are arrays, so a model is a pytree that `jit`, `vmap`
    and `grad` see through.
    """

    coefficients: Coefficients
    thrust: Any
    U0: Any
    length: Any
    stall: FinStall | None = None
    inertia: BodyInertia | None = None

    def __repr__(self):
        return module_repr(self)

    @property
    def residual_scale(self):
        """T/(m + a11) (m/s^2): the size of the vector field at rest, the scale against
        which an equilibrium's residual is judged."""
        return self.thrust * self.coefficients.inv_m11


@eqx.filter_jit
def _compile(vehicle: Vehicle, thrust, stall: bool) -> Model:
    return Model(
        coefficients=_reduced_coefficients(vehicle),
        thrust=thrust,
        U0=jnp.sqrt(-thrust / vehicle.Xuu),
        length=vehicle.hull.length,
        stall=FinStall(arm=vehicle.rudder.arm, angle=vehicle.rudder.stall_angle) if stall else None,
        inertia=_inertia(vehicle),
    )


def _inertia(vehicle: Vehicle) -> BodyInertia:
    h = vehicle.hull
    return BodyInertia(m=h.m, mxg=h.m * h.xg, a11=h.a11, a22=h.a22, a26=h.a26, i66=h.Izz + h.a66,
                       displaced=h.m)


def _check_thrust_of_speed(thrust, speed) -> None:
    # T = -Xu|u| U0^2 must be a normal float64: a tiny speed underflows (to 0 or to a
    # subnormal of few digits), a huge one overflows.
    t = concrete(thrust)
    if t is None:
        return
    if not np.all(np.isfinite(t)):
        raise ParameterError("speed", "is too large: the thrust -Xu|u| U0^2 overflows float64", show(speed))
    if not np.all(t >= np.finfo(np.float64).tiny):
        raise ParameterError("speed", "is too small: the thrust -Xu|u| U0^2 underflows float64 "
                             f"(below {np.finfo(np.float64).tiny:.3g} N)", show(speed))


def compile_model(vehicle: Vehicle, thrust=None, *, speed=None) -> Model:
    """The `Model` of `vehicle` at thrust `thrust` (N, > 0) or at straight-running speed
    `speed` (U0, m/s, > 0; then T = -Xu|u| U0^2, Eq. 13). Exactly one of the two.

    Validates at the edge, before any tracing: float64 must be on, the vehicle must be a
    `Vehicle` built in float64, the thrust or speed finite and positive. Inside a traced
    function (for example under `jax.jit`, or `jax.grad` with respect to a rudder scale)
    a traced thrust or speed carries its rule into the program (`eqx.error_if`: a wrong
    value raises when it runs) and the model is built from the tracers.

    **Arguments:** `vehicle` one vehicle or a batch; `thrust` T (N, > 0; a scalar or an
    array broadcasting against the batch) or, by keyword, `speed` U0 (m/s, > 0).

    **Returns:** a `Model` (a pytree of jax arrays of the vehicle's batch shape): the
    reduced coefficients, `thrust`, `U0`, `length` and the rudder's `stall`.
    """
    check_vehicle(vehicle, "compile_model")
    return compile_checked(vehicle, thrust, speed=speed)


def compile_checked(vehicle: Vehicle, thrust=None, *, speed=None) -> Model:
    """`compile_model` of a vehicle its caller has checked already (`check_vehicle`: the
    vehicle is checked once per public call): the thrust or speed checked, the model
    compiled and checked."""
    if (thrust is None) == (speed is None):
        raise ParameterError("thrust, speed", "give exactly one of the two")
    if speed is not None:
        speed = check("speed", speed, "must be > 0 (m/s)", lambda v: v > 0)
        xuu, u0 = concrete(vehicle.Xuu), concrete(speed)
        # Concrete values in numpy (the same float64 arithmetic, no XLA program per operation).
        thrust = (-xuu * np.asarray(u0, dtype=np.float64) ** 2 if xuu is not None and u0 is not None
                  else -vehicle.Xuu * float_array(speed, "speed") ** 2)
        _check_thrust_of_speed(thrust, speed)
    else:
        thrust = check("thrust", thrust, "must be > 0 (N)", lambda v: v > 0)
    # A rudder that cannot stall keeps the linear fin model's vector field, op for op; a
    # traced stall angle may be finite, so it keeps the stall (which is exact at inf too).
    angle = concrete(vehicle.rudder.stall_angle)
    stall = angle is None or not bool(np.all(np.isinf(angle)))
    model = _compile(vehicle, float_array(thrust, "thrust"), stall)
    check_model(model, "speed" if speed is not None else "thrust")
    return model


#: The speed of sound in sea water (m/s): a straight-running speed beyond it is refused.
SOUND_SPEED = 1500.0

_COEFFICIENT_NAMES = tuple(f.name for f in dataclasses.fields(Coefficients))

#: The straight-running speed (m/s) beyond which `compile_model` warns: the REMUS 100's
#: coefficients were identified near 1.5 m/s, and it tops out at about 2.6 m/s.
PLAUSIBLE_SPEED = 5.0
