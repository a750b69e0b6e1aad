"""The compiled 6-DOF model: a vehicle's numbers for the equations of docs/sixdof.md,
computed once (`compile_model6`): the 6x6 mass matrix M = M_RB + M_A and its inverse,
the total coefficients, the fin gains, the hydrostatics and the thrust.

The vector field (`remus_jax._sixdof._field`) takes a `Model6` and never reads a vehicle.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._misc import module_repr
from .._model import compile_checked
from .._validate import check_vehicle, concrete, show
from .._vehicle import DEFAULT_SPEED, HYDRO_FIELDS, MISSING_6DOF, VERTICAL_HYDRO_FIELDS, Vehicle

__all__ = ["Model6", "compile_model6", "mass_matrix", "lumped_coefficients"]

#: The two sets of velocities that M couples (docs/sixdof.md, "Equations of motion", S3):
#: (u, w, q) with the rows (X, Z, M) and (v, p, r) with (Y, K, N). With x_g = y_g = 0 (the
#: model's centre of gravity at (0, 0, zg), `check_six_dof`) and the hull's added masses of
#: S3, every entry of M between the two sets is zero for every vehicle the model accepts,
#: so M^-1 is two 3x3 blocks (`block_inverse`).
BLOCKS = ((0, 2, 4), (1, 3, 5))

#: The scalars of a `Model6` besides its matrices: rigid body, added masses,
#: hydrostatics and propeller torque (docs/sixdof.md, "Data").
BODY_FIELDS = ("m", "Ixx", "Iyy", "Izz", "a11", "a22", "a33", "a44", "a55", "a66", "a26", "a35", "zg", "W", "B",
               "K_prop")
#: The fin gains G = rho cLa Sfin (kg/m) and arms xfin (m) of the rudders and stern planes.
FIN_FIELDS = ("Gr", "xr", "Gs", "xs")


class Model6(eqx.Module):
    """A 6-DOF vehicle compiled at an operating point (docs/sixdof.md): what the 6-DOF
    vector field takes.

    **Arguments** (its fields, jax arrays of the vehicle's batch shape, the matrices with
    two more axes): `M` the mass matrix M_RB + M_A (S3; rows X, Y, Z, K, M, N, columns
    u', v', w', p', q', r') and `M_inv` its inverse; the body scalars `m`, `Ixx`, `Iyy`,
    `Izz` and the added masses `a11` ... `a66`, `a26`, `a35`, `zg` (m), `W`, `B` (N),
    `K_prop` (N m); the total coefficients (hydro-only, fins included) `Xuu` ... `Nur`
    (horizontal) and `Zww` ... `Kpp` (vertical and roll); the fin gains `Gr`, `Gs` =
    rho cLa Sfin (kg/m) and arms `xr`, `xs` (m) of the rudders and stern planes; `thrust`
    T (N), `U0` = sqrt(-T / Xu|u|) (m/s) and the hull `length` (m). Build with
    `compile_model6` (`M_inv` by its two blocks, `block_inverse`: the field uses only
    their entries).
    """

    M: Any
    M_inv: Any
    m: Any
    Ixx: Any
    Iyy: Any
    Izz: Any
    a11: Any
    a22: Any
    a33: Any
    a44: Any
    a55: Any
    a66: Any
    a26: Any
    a35: Any
    zg: Any
    W: Any
    B: Any
    K_prop: Any
    Xuu: Any
    Yvv: Any
    Yrr: Any
    Yuv: Any
    Yur: Any
    Nvv: Any
    Nrr: Any
    Nuv: Any
    Nur: Any
    Zww: Any
    Zqq: Any
    Zuw: Any
    Zuq: Any
    Mww: Any
    Mqq: Any
    Muw: Any
    Muq: Any
    Kpp: Any
    Gr: Any
    xr: Any
    Gs: Any
    xs: Any
    thrust: Any
    U0: Any
    length: Any

    def __repr__(self):
        return module_repr(self)


def mass_matrix(m, Ixx, Iyy, Izz, a11, a22, a33, a44, a55, a66, a26, a35, zg):
    """The mass matrix M = M_RB + M_A of docs/sixdof.md, "Equations of motion" (S3; x_g =
    y_g = 0): an array (..., 6, 6) of the arguments' broadcast shape."""
    m, Ixx, Iyy, Izz, a11, a22, a33, a44, a55, a66, a26, a35, zg = jnp.broadcast_arrays(
        m, Ixx, Iyy, Izz, a11, a22, a33, a44, a55, a66, a26, a35, zg)
    z = jnp.zeros_like(m)
    mzg = m * zg
    rows = [
        [m + a11, z, z, z, mzg, z],
        [z, m + a22, z, -mzg, z, a26],
        [z, z, m + a33, z, a35, z],
        [z, -mzg, z, Ixx + a44, z, z],
        [mzg, z, a35, z, Iyy + a55, z],
        [z, a26, z, z, z, Izz + a66],
    ]
    return jnp.stack([jnp.stack(row, axis=-1) for row in rows], axis=-2)


def block_inverse(M):
    """M^-1 of a mass matrix (..., 6, 6) of `mass_matrix`'s structure, by its two 3x3
    blocks (`BLOCKS`): the entries between the blocks exactly zero, as they are in M.

    **Arguments:** `M` an array (..., 6, 6).

    **Returns:** the inverse, an array of the same shape.
    """
    inv = jnp.zeros_like(M)
    for block in BLOCKS:
        rows, cols = np.array(block)[:, None], np.array(block)[None, :]
        inv = inv.at[..., rows, cols].set(jnp.linalg.inv(M[..., rows, cols]))
    return inv


@eqx.filter_jit
def _compile6(vehicle: Vehicle, thrust, U0) -> Model6:
    h, v, rud, pl = vehicle.hull, vehicle.vertical, vehicle.rudder, vehicle.planes
    body = dict(m=h.m, Ixx=v.Ixx, Iyy=v.Iyy, Izz=h.Izz, a11=h.a11, a22=h.a22, a33=v.a33, a44=v.a44, a55=v.a55,
                a66=h.a66, a26=h.a26, a35=v.a35, zg=v.zg)
    M = mass_matrix(**body)
    totals = {**vehicle.totals(), **vehicle.vertical_totals()}
    return Model6(
        M=M, M_inv=block_inverse(M), **body, W=v.W, B=v.B, K_prop=v.K_prop,
        **{k: totals[k] for k in HYDRO_FIELDS + VERTICAL_HYDRO_FIELDS},
        Gr=rud.rho * rud.cl_alpha * rud.area, xr=rud.arm, Gs=pl.rho * pl.cl_alpha * pl.area, xs=pl.arm,
        thrust=thrust, U0=U0, length=h.length,
    )


def check_six_dof(vehicle, where: str) -> None:
    """The edge check of every 6-DOF entry point: `check_vehicle`, and the 6-DOF parts
    present; the fins without stall (not modelled in 6-DOF) and x_g = 0 (the model's
    centre of gravity lies below the centre of buoyancy), on concrete values."""
    check_vehicle(vehicle, where)
    if vehicle.vertical is None:
        raise ParameterError("vehicle.vertical", MISSING_6DOF)
    for field, angle in (("rudder.stall_angle", vehicle.rudder.stall_angle),
                         ("planes.stall_angle", vehicle.planes.stall_angle)):
        a = concrete(angle)
        if a is not None and not np.all(np.isinf(a)):
            raise ParameterError(field, "must be infinite (no stall) in the 6-DOF model: fin stall is not modelled "
                                 "there (docs/sixdof.md, \"Control fins\")", show(a))
    xg = concrete(vehicle.hull.xg)
    if xg is not None and np.any(xg != 0):
        raise ParameterError("hull.xg", "must be 0 in the 6-DOF model (the centre of gravity lies on the vertical "
                             "through the centre of buoyancy, at zg below it: docs/sixdof.md, \"Frames, state and "
                             "signs\")", show(xg))


def compile_model6(vehicle: Vehicle, thrust=None, *, speed=None) -> Model6:
    """The `Model6` of a 6-DOF `vehicle` (docs/sixdof.md) at thrust `thrust` (N, > 0) or
    straight-running speed `speed` (U0 m/s, > 0: T = -Xu|u| U0^2); neither: U0 = 1.5 m/s.

    Validated at the edge as `remus_jax.compile_model` validates (float64, the vehicle,
    the thrust or speed by the same rules), and: the vehicle must have the 6-DOF parts
    (`preset(name, dof=6)`, or a vehicle file with `[vertical]` and `[planes]`); neither
    fin pair may stall (`Rudder.stall_angle` infinite: stall is not modelled in 6-DOF);
    `hull.xg` = 0; the mass matrix positive definite.

    **Arguments:** `vehicle` one 6-DOF vehicle or a batch; `thrust` T (N) or, by
    keyword, `speed` U0 (m/s): at most one of the two.

    **Returns:** a `Model6` (a pytree of jax arrays of the vehicle's batch shape).
    """
    check_six_dof(vehicle, "compile_model6")
    if thrust is not None and speed is not None:
        raise ParameterError("thrust, speed", "give at most one of the two (neither: U0 = 1.5 m/s)")
    if thrust is None and speed is None:
        speed = DEFAULT_SPEED
    horizontal = compile_checked(vehicle, thrust, speed=speed)  # the thrust's and speed's rules, once
    model = _compile6(vehicle, horizontal.thrust, horizontal.U0)
    M = concrete(model.M)
    if M is not None:
        try:
            np.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            raise ParameterError("vehicle", "the 6-DOF mass matrix M_RB + M_A must be positive definite "
                                 "(docs/sixdof.md, \"Equations of motion\")") from None
    return model


def lumped_coefficients(model: Model6) -> dict[str, Any]:
    """The coefficients of Prestero's lumped ("combined") writing of the same model
    (docs/sixdof.md, "Added-mass convention"): the added-mass Coriolis and Munk parts
    folded into his names, X_wq = -a33, ..., M_rp = a66 - a44, and his totals of the lift
    terms (`Yur_total` = Yur - a11, `Zuq_total` = Zuq + a11, `Muw_total` = Muw + a33 -
    a11, `Muq_total` = Muq + a35, `Nuv_total` = Nuv - (a22 - a11), `Nur_total` = Nur -
    a26).

    **Arguments:** `model` a `Model6`.

    **Returns:** a dict of jax arrays by name (`"Xwq"`, `"Xqq"`, `"Xvr"`, `"Xrr"`, `"Ywp"`,
    `"Ypq"`, `"Zvp"`, `"Zrp"`, `"Mvp"`, `"Mrp"`, `"Nwp"`, `"Npq"` and the six totals).
    """
    c = model
    return {
        "Xwq": -c.a33, "Xqq": -c.a35, "Xvr": c.a22, "Xrr": c.a26,
        "Ywp": c.a33, "Ypq": c.a35, "Zvp": -c.a22, "Zrp": -c.a26,
        "Mvp": c.a26, "Mrp": c.a66 - c.a44, "Nwp": -c.a35, "Npq": c.a44 - c.a55,
        "Yur_total": c.Yur - c.a11, "Zuq_total": c.Zuq + c.a11, "Muw_total": c.Muw + (c.a33 - c.a11),
        "Muq_total": c.Muq + c.a35, "Nuv_total": c.Nuv - (c.a22 - c.a11), "Nur_total": c.Nur - c.a26,
    }
