"""Vehicle parameters as pytrees: hull, rudder pair, presets and their validation.

A `Vehicle` is an `equinox.Module` whose leaves are float arrays, so any function of
a vehicle can be `jax.jit`-compiled, `jax.vmap`-ped over a batch of vehicles (a vehicle
whose leaves carry a leading axis, see `stack_vehicles`) and differentiated with
respect to any field.

The hydrodynamic coefficients are stored as the *hull's share*. The rudder pair adds
(docs/theory.md, "The rudder split"; Prestero 2001b)

    Yuv_fin = -rho cLa Sfin
    Yur_fin = Nuv_fin = -rho cLa Sfin xfin
    Nur_fin = -rho cLa Sfin xfin^2

and the totals used by the equations of motion are hull share + rudder share. The
presets are built from the paper's totals (Tables 5 and 6) with `Vehicle.from_totals`,
so for the nominal rudder the totals equal the tables exactly.

Vehicles are float64 (the package refuses to compute in float32): building a `Hull` or a
`Rudder` without `jax_enable_x64` raises a `ParameterError` naming the fix.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._errors import ParameterError, physics_warning
from ._validate import check as _check
from ._validate import check_count as _check_count
from ._validate import check_scalar as _check_scalar
from ._validate import check_fields as _check_fields
from ._validate import check_vehicle as _check_vehicle
from ._validate import concrete as _concrete
from ._validate import float_array as _float_array
from ._validate import float_field as _float_field
from ._misc import module_repr as _module_repr
# The numbers of the presets and the field names, kept without JAX (remus_jax/_presets.py).
from ._presets import (DEFAULT_MAX_DEFLECTION, GEOMETRY_FIELDS, HYDRO_FIELDS, INERTIA_FIELDS,  # noqa: F401
                       NOMINAL_RUDDER, PLANE_SHARE_FIELDS, PRESETS, REMUS_LENGTH, REMUS_TAIL, RUDDER_FIELDS,
                       RUDDER_SHARE_FIELDS, TABLE5, TABLE6, VERTICAL_FIELDS, VERTICAL_HYDRO_FIELDS,
                       VERTICAL_INERTIA_FIELDS, VERTICAL_TOTALS, check_preset, fin_share)
from ._validate import require_float64 as _require_float64
from ._validate import show as _show

__all__ = [
    "Hull",
    "Rudder",
    "VerticalHull",
    "Vehicle",
    "HYDRO_FIELDS",
    "INERTIA_FIELDS",
    "RUDDER_FIELDS",
    "PRESETS",
    "DEFAULT_SPEED",
    "REMUS_LENGTH",
    "REMUS_TAIL",
    "preset",
    "stack_vehicles",
    "scale_rudder",
    "with_rudder",
    "perturbed_vehicles",
]

#: REMUS cruise speed used by the paper's CFD runs (m/s); the default U0.
DEFAULT_SPEED = 1.5

#: Plain-text names of the coefficients as the paper writes them.
PAPER_NAMES = {
    "Xuu": "Xu|u|",
    "Yvv": "Yv|v|",
    "Yrr": "Yr|r|",
    "Yuv": "Yuv",
    "Yur": "Yur",
    "Nvv": "Nv|v|",
    "Nrr": "Nr|r|",
    "Nuv": "Nuv",
    "Nur": "Nur",
}


_ADDED_MASS = "must be >= 0 (an added mass of a body in water)"


class Hull(eqx.Module):
    """Inertia, added masses and the hull's share of the hydrodynamic coefficients.

    **Arguments** (the fields; floats, or arrays of one batch shape for a batch of hulls;
    units as Table 6): `m` kg, `Izz` kg m^2, `a11`, `a22` kg, `a26` kg m/rad, `a66`
    kg m^2/rad, `xg` m (centre of gravity on the x axis, relative to the centre of
    buoyancy), `length` m (hull length, Table 1; used to make rates non-dimensional;
    default the REMUS 100's 1.33 m, `REMUS_LENGTH`), `tail` m (axial position of the tail
    relative to the centre of buoyancy, negative, between -length and 0; default the
    REMUS 100's, `REMUS_TAIL`: it tells how far aft of the hull a rudder sits).
    The added masses are positive numbers (a11 = -X_udot, a22 = -Y_vdot, a66 = -N_rdot,
    a26 = -Y_rdot signed). The hydrodynamic coefficients (Table 5, Table 6) are the hull's
    share, without the rudder pair: `Xuu` = Xu|u| kg/m, `Yvv` = Yv|v| kg/m, `Yrr` = Yr|r|
    kg m/rad^2, `Yuv` kg/m, `Yur` kg/rad, `Nvv` = Nv|v| kg, `Nrr` = Nr|r| kg m^2/rad^2,
    `Nuv` kg, `Nur` kg m/rad.

    Checked when built: every value finite; `m > 0`, `Izz > 0`; the added masses a11,
    a22, a66 >= 0 (a26 is signed); `1 - E F != 0`; `Xu|u| < 0`; `length > 0`,
    `-length < tail < 0`.
    """

    m: Any = _float_field("hull.m", "must be > 0", lambda v: v > 0)
    Izz: Any = _float_field("hull.Izz", "must be > 0 (a moment of inertia)", lambda v: v > 0)
    a11: Any = _float_field("hull.a11", _ADDED_MASS, lambda v: v >= 0)
    a22: Any = _float_field("hull.a22", _ADDED_MASS, lambda v: v >= 0)
    a26: Any = _float_field("hull.a26", "must be finite")
    a66: Any = _float_field("hull.a66", _ADDED_MASS, lambda v: v >= 0)
    xg: Any = _float_field("hull.xg", "must be finite")
    Xuu: Any = _float_field("hull.Xuu", "Xu|u| must be < 0 (axial drag; otherwise there is no forward equilibrium)",
                              lambda v: v < 0)
    Yvv: Any = _float_field("hull.Yvv", "must be finite")
    Yrr: Any = _float_field("hull.Yrr", "must be finite")
    Yuv: Any = _float_field("hull.Yuv", "must be finite")
    Yur: Any = _float_field("hull.Yur", "must be finite")
    Nvv: Any = _float_field("hull.Nvv", "must be finite")
    Nrr: Any = _float_field("hull.Nrr", "must be finite")
    Nuv: Any = _float_field("hull.Nuv", "must be finite")
    Nur: Any = _float_field("hull.Nur", "must be finite")
    length: Any = _float_field("hull.length", "must be > 0", lambda v: v > 0, default=REMUS_LENGTH)
    tail: Any = _float_field("hull.tail", "must be < 0 (the tail is aft of the centre of buoyancy)", lambda v: v < 0,
                               default=REMUS_TAIL)

    def __check_init__(self):
        _require_float64("a Hull")
        _check_fields(self)
        tail, length = _concrete(self.tail), _concrete(self.length)
        if tail is not None and length is not None and np.any(tail <= -length):
            raise ParameterError("hull.tail", "must be > -length (the centre of buoyancy lies within the hull)",
                                 _show(tail))
        parts = [_concrete(getattr(self, k)) for k in ("m", "xg", "a26", "a22", "Izz", "a66")]
        if all(p is not None for p in parts):
            m, xg, a26, a22, izz, a66 = parts
            ef = (m * xg + a26) ** 2 / ((m + a22) * (izz + a66))
            if np.any(np.abs(1.0 - ef) <= 1e-12):
                raise ParameterError(
                    "hull.xg, hull.a26",
                    "1 - E F = 1 - (m xg + a26)^2 / ((m + a22)(Izz + a66)) must not be 0 "
                    "(the sway-yaw mass matrix is singular)",
                    _show(np.asarray(1.0 - ef)),
                )
        _warn_if("hull.Yvv", self.Yvv, lambda v: v > 0,
                 "Yv|v| > 0 is a cross-flow drag that pushes the hull sideways (a drag is < 0)")
        _warn_if("hull.Nrr", self.Nrr, lambda v: v > 0,
                 "Nr|r| > 0 is a yaw drag that drives the rotation instead of damping it (a drag is < 0)")

    def __repr__(self):
        return _module_repr(self)


class Rudder(eqx.Module):
    """The vertical rudder pair: the design variables of the paper.

    **Arguments** (the fields; floats, or arrays of one batch shape): `rho` water density
    (kg/m^3), `cl_alpha` slope of the rudder lift coefficient (per rad), `area` planform
    area Sfin (m^2, >= 0), `arm` axial position xfin of the rudders relative to the centre
    of buoyancy (m, negative at the stern); `preset(name).rudder` is Prestero's REMUS pair.

    As a control surface (docs/theory.md, "Rudder deflection"): `max_deflection` the
    largest rudder angle |dr| (rad; default 13.6 deg, Prestero's REMUS value) and
    `rate_limit` the largest rudder rate |dr'| (rad/s; default infinite: the rudder moves
    instantaneously unless a rate is set); `stall_angle` the fin's stall angle (rad;
    default infinite: no stall): beyond it the fin's effective angle of attack
    dr - (v + xfin r)/u gives no more lift (docs/manoeuvres.md, "Fin stall").

    The stern planes of a 6-DOF vehicle (`Vehicle.planes`) are a `Rudder` too: one fin
    model for both pairs (docs/sixdof.md, "Control fins"); built in Python, their errors
    name the fields `rudder.*` (a vehicle file names them `planes.*`).
    """

    rho: Any = _float_field("rudder.rho", "must be > 0", lambda v: v > 0)
    cl_alpha: Any = _float_field("rudder.cl_alpha", "must be >= 0", lambda v: v >= 0)
    area: Any = _float_field("rudder.area", "must be >= 0 (a rudder area cannot be negative)", lambda v: v >= 0)
    arm: Any = _float_field("rudder.arm", "must be finite")
    max_deflection: Any = _float_field("rudder.max_deflection", "must be in (0, pi/2) rad",
                                        lambda v: (v > 0) & (v < np.pi / 2), default=DEFAULT_MAX_DEFLECTION)
    rate_limit: Any = _float_field("rudder.rate_limit", "must be > 0 (rad/s; inf: no limit)", lambda v: v > 0,
                                    finite=False, default=float("inf"))
    stall_angle: Any = _float_field("rudder.stall_angle", "must be > 0 (rad; inf: no stall)", lambda v: v > 0,
                                     finite=False, default=float("inf"))

    def __check_init__(self):
        _require_float64("a Rudder")
        _check_fields(self)
        _warn_arm(self.arm)

    def share(self) -> dict[str, Any]:
        """The rudder pair's share of the coefficients (docs/theory.md, "The rudder split")."""
        return self._fin_share(RUDDER_SHARE_FIELDS, -1.0)

    def plane_share(self) -> dict[str, Any]:
        """This fin pair's share of the vertical-plane coefficients as stern planes
        (docs/sixdof.md, "Control fins"): -G, +G xfin, +G xfin, -G xfin^2 in Zuw, Zuq,
        Muw, Muq, G = rho cLa Sfin."""
        return self._fin_share(PLANE_SHARE_FIELDS, 1.0)

    def _fin_share(self, names, cross: float) -> dict[str, Any]:
        return fin_share(self.rho, self.cl_alpha, self.area, self.arm, names, cross)

    def __repr__(self):
        return _module_repr(self)


class VerticalHull(eqx.Module):
    """The 6-DOF parts of a hull (docs/sixdof.md, "Data"): rigid body, hydrostatics,
    added masses and the hull's share of the vertical-plane and roll coefficients.

    **Arguments** (the fields; floats, or arrays of one batch shape): `Ixx`, `Iyy` the
    roll and pitch moments of inertia (kg m^2, > 0; `Izz` is the `Hull`'s); the added
    masses `a33` = -Z_wdot (kg), `a44` = -K_pdot, `a55` = -M_qdot (kg m^2/rad), all >= 0,
    and the signed coupling `a35` = -Z_qdot = -M_wdot (kg m/rad); `zg` the centre of
    gravity below the centre of buoyancy (m, signed); `W` the weight and `B` the buoyancy
    (N, > 0); `K_prop` the propeller's constant roll torque (N m, signed). The
    hydrodynamic coefficients are "hydro-only" (added-mass Coriolis and Munk terms written
    out, as Li & Su's Eq. 10 does in the horizontal plane) and the hull's share, without the
    stern planes (`Rudder.plane_share`): `Zww` = Zw|w| kg/m, `Zqq` = Zq|q| kg m/rad^2,
    `Zuw` kg/m, `Zuq` kg/rad, `Mww` = Mw|w| kg, `Mqq` = Mq|q| kg m^2/rad^2, `Muw` kg,
    `Muq` kg m/rad, `Kpp` = Kp|p| kg m^2/rad^2.
    """

    Ixx: Any = _float_field("vertical.Ixx", "must be > 0 (a moment of inertia)", lambda v: v > 0)
    Iyy: Any = _float_field("vertical.Iyy", "must be > 0 (a moment of inertia)", lambda v: v > 0)
    a33: Any = _float_field("vertical.a33", _ADDED_MASS, lambda v: v >= 0)
    a44: Any = _float_field("vertical.a44", _ADDED_MASS, lambda v: v >= 0)
    a55: Any = _float_field("vertical.a55", _ADDED_MASS, lambda v: v >= 0)
    a35: Any = _float_field("vertical.a35", "must be finite")
    zg: Any = _float_field("vertical.zg", "must be finite")
    W: Any = _float_field("vertical.W", "must be > 0 (N, the weight)", lambda v: v > 0)
    B: Any = _float_field("vertical.B", "must be > 0 (N, the buoyancy)", lambda v: v > 0)
    K_prop: Any = _float_field("vertical.K_prop", "must be finite")
    Zww: Any = _float_field("vertical.Zww", "must be finite")
    Zqq: Any = _float_field("vertical.Zqq", "must be finite")
    Zuw: Any = _float_field("vertical.Zuw", "must be finite")
    Zuq: Any = _float_field("vertical.Zuq", "must be finite")
    Mww: Any = _float_field("vertical.Mww", "must be finite")
    Mqq: Any = _float_field("vertical.Mqq", "must be finite")
    Muw: Any = _float_field("vertical.Muw", "must be finite")
    Muq: Any = _float_field("vertical.Muq", "must be finite")
    Kpp: Any = _float_field("vertical.Kpp", "must be finite")

    def __check_init__(self):
        _require_float64("a VerticalHull")
        _check_fields(self)
        _warn_if("vertical.Zww", self.Zww, lambda v: v > 0,
                 "Zw|w| > 0 is a cross-flow drag that pushes the hull down (a drag is < 0)")
        _warn_if("vertical.Mqq", self.Mqq, lambda v: v > 0,
                 "Mq|q| > 0 is a pitch drag that drives the rotation instead of damping it (a drag is < 0)")
        _warn_if("vertical.Kpp", self.Kpp, lambda v: v > 0,
                 "Kp|p| > 0 is a roll drag that drives the rotation instead of damping it (a drag is < 0)")

    def __repr__(self):
        return _module_repr(self)


#: What a 3-DOF vehicle lacks for the 6-DOF model: the message of its refusal.
MISSING_6DOF = ("missing: a 3-DOF vehicle; use preset(name, dof=6) or add [vertical] and [planes] to the "
                "vehicle file")


class Vehicle(eqx.Module):
    """A REMUS-like vehicle: a `Hull` and a `Rudder` pair, and for the 6-DOF model
    (docs/sixdof.md) a `VerticalHull` and the stern planes.

    **Arguments:** `hull` a `Hull` (inertia, geometry and the hull's share of the
    coefficients), `rudder` a `Rudder`; `vertical` a `VerticalHull` or None (default: a
    3-DOF vehicle, the horizontal plane only), `planes` the stern-plane pair, a `Rudder`
    (the same fin model as the rudders), or None; both or neither. Their leaves share one
    batch shape (() for one vehicle; a batch of vehicles is a vehicle with a leading axis,
    `stack_vehicles`). From the paper's total coefficients, `Vehicle.from_totals`.

    The total coefficients that enter the equations of motion are available as
    attributes named as in `Hull` (`vehicle.Yuv`, `vehicle.Nur`, ...): hull share plus
    rudder share; likewise the vertical ones (`vehicle.Zuw`, ..., `vehicle.Kpp`): the
    `VerticalHull`'s share plus the stern planes' (`Rudder.plane_share`). Inertia is read
    from `vehicle.hull` (and `vehicle.vertical`).
    """

    hull: Hull
    rudder: Rudder
    # (shown by the repr only when present: a 3-DOF vehicle prints as before)
    vertical: VerticalHull | None = eqx.field(default=None, repr=False)
    planes: Rudder | None = eqx.field(default=None, repr=False)

    def __check_init__(self):
        if (self.vertical is None) != (self.planes is None):
            raise ParameterError("vehicle.vertical, vehicle.planes",
                                 "give both (a 6-DOF vehicle) or neither (a 3-DOF vehicle)")
        if self.vertical is not None and not isinstance(self.vertical, VerticalHull):
            raise ParameterError("vehicle.vertical", "must be a remus_jax.VerticalHull or None",
                                 type(self.vertical).__name__)
        if self.planes is not None and not isinstance(self.planes, Rudder):
            raise ParameterError("vehicle.planes", "must be a remus_jax.Rudder (the stern-plane pair) or None",
                                 type(self.planes).__name__)

    def __repr__(self):
        six = {} if self.vertical is None else {"vertical": self.vertical, "planes": self.planes}
        return _module_repr(self, six)

    @property
    def six_dof(self) -> bool:
        """Whether the vehicle has the 6-DOF parts (`vertical` and `planes`)."""
        return self.vertical is not None

    @property
    def aft_of_tail(self):
        """How far aft of the hull's tail the rudders sit (m): `hull.tail - rudder.arm`;
        > 0 means they are on an extension beyond the hull (a boom)."""
        return self.hull.tail - self.rudder.arm

    @classmethod
    def from_totals(cls, *, rudder: Rudder, length=REMUS_LENGTH, tail=REMUS_TAIL, planes: Rudder | None = None,
                    vertical: dict | None = None, **values) -> "Vehicle":
        """Build a vehicle from total coefficients (hull and rudders together).

        The hull's share is the total minus the rudder share of `rudder`, so the totals
        of the returned vehicle equal `values` exactly (to rounding); likewise the
        vertical totals less the share of the stern planes `planes`.

        **Arguments:** the inertia fields (`m`, `Izz`, `a11`, `a22`, `a26`, `a66`,
        `xg`), the total hydrodynamic coefficients (`Xuu`, ..., `Nur`), the `rudder`
        that is part of those totals, and optionally the hull `length` and `tail` (m).
        For a 6-DOF vehicle also `vertical`, a dict of every `VerticalHull` field with the
        vertical coefficients as totals, and the stern planes `planes` (a `Rudder`) those
        totals contain (both or neither).
        To give the vehicle another rudder than the one the totals contain, build it and
        then change the rudder (`with_rudder`, `scale_rudder`): the hull share is kept.

        **Returns:** a `Vehicle` whose hull holds the totals less the rudder's share.
        """
        missing = [k for k in INERTIA_FIELDS + HYDRO_FIELDS if k not in values]
        if missing:
            raise ParameterError(", ".join(missing), "missing")
        unknown = [k for k in values if k not in INERTIA_FIELDS + HYDRO_FIELDS]
        if unknown:
            raise ParameterError(", ".join(unknown), "unknown field")
        if (vertical is None) != (planes is None):
            raise ParameterError("vertical, planes", "give both (a 6-DOF vehicle) or neither (a 3-DOF vehicle)")
        hull = Hull(length=length, tail=tail, **_less_share(values, rudder, Rudder.share))
        if vertical is None:
            return cls(hull=hull, rudder=rudder)
        missing = [k for k in VERTICAL_FIELDS if k not in vertical]
        if missing:
            raise ParameterError(", ".join(f"vertical.{k}" for k in missing), "missing")
        unknown = [k for k in vertical if k not in VERTICAL_FIELDS]
        if unknown:
            raise ParameterError(", ".join(f"vertical.{k}" for k in unknown), "unknown field")
        return cls(hull=hull, rudder=rudder, vertical=VerticalHull(**_less_share(vertical, planes, Rudder.plane_share)),
                   planes=planes)

    def _total(self, name: str):
        value = getattr(self.hull, name)
        if name not in RUDDER_SHARE_FIELDS:  # no rudder share: nothing to compute
            return value
        return value + self.rudder.share()[name]

    def _vertical_total(self, name: str):
        if self.vertical is None:
            raise ParameterError("vehicle.vertical", MISSING_6DOF)
        value = getattr(self.vertical, name)
        if name not in PLANE_SHARE_FIELDS:
            return value
        return value + self.planes.plane_share()[name]

    def vertical_totals(self) -> dict[str, Any]:
        """Every total vertical-plane and roll coefficient (`VERTICAL_HYDRO_FIELDS`), by
        field name: the `VerticalHull`'s share plus the stern planes'
        (docs/sixdof.md, "Control fins"). A 3-DOF vehicle: a `ParameterError`."""
        return {k: self._vertical_total(k) for k in VERTICAL_HYDRO_FIELDS}

    Zww = property(lambda self: self._vertical_total("Zww"), doc="Total Zw|w| (kg/m).")
    Zqq = property(lambda self: self._vertical_total("Zqq"), doc="Total Zq|q| (kg m/rad^2).")
    Zuw = property(lambda self: self._vertical_total("Zuw"), doc="Total Zuw (kg/m), stern planes included.")
    Zuq = property(lambda self: self._vertical_total("Zuq"), doc="Total Zuq (kg/rad), stern planes included.")
    Mww = property(lambda self: self._vertical_total("Mww"), doc="Total Mw|w| (kg).")
    Mqq = property(lambda self: self._vertical_total("Mqq"), doc="Total Mq|q| (kg m^2/rad^2).")
    Muw = property(lambda self: self._vertical_total("Muw"), doc="Total Muw (kg), stern planes included.")
    Muq = property(lambda self: self._vertical_total("Muq"), doc="Total Muq (kg m/rad), stern planes included.")
    Kpp = property(lambda self: self._vertical_total("Kpp"), doc="Total Kp|p| (kg m^2/rad^2).")

    @property
    def Xuu(self):
        return self._total("Xuu")

    @property
    def Yvv(self):
        return self._total("Yvv")

    @property
    def Yrr(self):
        return self._total("Yrr")

    @property
    def Yuv(self):
        return self._total("Yuv")

    @property
    def Yur(self):
        return self._total("Yur")

    @property
    def Nvv(self):
        return self._total("Nvv")

    @property
    def Nrr(self):
        return self._total("Nrr")

    @property
    def Nuv(self):
        return self._total("Nuv")

    @property
    def Nur(self):
        return self._total("Nur")

    def totals(self) -> dict[str, Any]:
        """Every total hydrodynamic coefficient, by field name."""
        return {k: self._total(k) for k in HYDRO_FIELDS}

    @classmethod
    def from_toml(cls, text: str, source: str = "<string>") -> "Vehicle":
        """A vehicle from the text of a vehicle file (`remus_jax.load_vehicle` reads the file).

        **Arguments:** `text` the TOML text (the format of docs/usage.md, "Vehicle files (TOML)");
        `source` the name errors give for it (default "<string>").

        **Returns:** a single `Vehicle`; a `VehicleFileError` naming `source` and the key.
        """
        from ._vehicle_file import from_toml

        return from_toml(text, source)

    def to_toml(self, *, name: str = "", basis: str = "totals") -> str:
        """The text of a vehicle file for this single vehicle (`remus_jax.save_vehicle` writes the file).

        **Arguments:** `name` an optional description; `basis` "totals" (default) or "hull".

        **Returns:** the TOML text (str), read back by `Vehicle.from_toml` as the same vehicle.
        """
        from ._vehicle_file import to_toml

        return to_toml(self, name=name, basis=basis)


def _less_share(values: dict, fin: Rudder, share) -> dict:
    """`values` (totals) less the fin pair's `share` (`Rudder.share` or `Rudder.plane_share`)."""
    # Concrete values in numpy (the same IEEE float64 arithmetic, without compiling an XLA
    # program per operation); traced ones in jax.
    concrete = all(_concrete(x) is not None for x in jax.tree.leaves(fin))
    shares = share(jax.tree.map(np.asarray, fin) if concrete else fin)
    out = dict(values)
    for k, s in shares.items():
        total = _float_array(values[k], k)
        out[k] = np.asarray(total) - s if concrete and _concrete(total) is not None else total - s
    return out


def preset(name: str, *, dof: int = 3, neutral: bool = False, Mqq=None, fin_gain=None) -> Vehicle:
    """A built-in REMUS 100 vehicle: `"cfd"` (Table 5 CFD column) or `"prestero"`.

    Both use Table 6 for inertia and the remaining coefficients, with a22 = 35.5 kg
    (the extracted Table 6 prints -17.9, the Yuv value in the wrong row) and
    Prestero's nominal rudder pair (rho 1030 kg/m^3, cLa 3.12 /rad, Sfin 0.00665 m^2,
    xfin -0.638 m); hull length 1.33 m (Table 1), tail at `REMUS_TAIL` (-0.719 m).

    With `dof=6` the vehicle also has the 6-DOF parts of docs/sixdof.md, "Data" (the
    horizontal numbers exactly those of `dof=3`): Ixx 0.177, Iyy 3.45 kg m^2, the
    vertical added masses, W = 299 N, B = 306 N, zg = 0.0196 m, K_prop = -0.543 N m,
    Prestero's vertical and roll coefficients (hydro-only; Mq|q| = -188), and the stern
    planes: a `Rudder` equal to the rudders (the REMUS 100's cruciform tail: both pairs
    share one area, arm and fin model by default).

    **Arguments:** `name` one of `PRESETS` ("cfd", "prestero"); `dof` 3 (default: the
    horizontal-plane vehicle of the paper) or 6; with `dof=6` only: `neutral` True for
    B = W (neutral buoyancy), `Mqq` another total Mq|q| (kg m^2/rad^2; -9.40 is the
    formula value, docs/sixdof.md, "Sources and disputed values"), `fin_gain` G = rho cLa
    Sfin (kg/m, > 0) of both fin pairs, set by their `cl_alpha` with the totals kept as
    tabulated (9.64 gives Prestero's tabulated Yuudr, Nuudr, Zuuds, Muuds;
    docs/sixdof.md, "The fin gain").

    **Returns:** a single `Vehicle` (float64 scalars; needs `jax_enable_x64`).
    """
    _require_float64("preset")
    check_preset(name)
    if isinstance(dof, bool) or dof not in (3, 6):
        raise ParameterError("dof", "must be 3 (the horizontal plane) or 6", dof)
    if not isinstance(neutral, (bool, np.bool_)):
        raise ParameterError("neutral", "must be True or False", neutral)
    if dof == 3:
        for option, value in (("neutral", neutral or None), ("Mqq", Mqq), ("fin_gain", fin_gain)):
            if value is not None:
                raise ParameterError(option, "is a 6-DOF option: give dof=6 with it", value)
        return Vehicle.from_totals(
            rudder=Rudder(**NOMINAL_RUDDER), length=REMUS_LENGTH, tail=REMUS_TAIL, **TABLE6, **TABLE5[name]
        )
    fin = dict(NOMINAL_RUDDER)
    if fin_gain is not None:
        gain = _check_scalar("fin_gain", fin_gain, "must be a number > 0 (kg/m)", lambda v: v > 0)
        fin["cl_alpha"] = gain / (fin["rho"] * fin["area"])
    vertical = dict(VERTICAL_TOTALS)
    if neutral:
        vertical["B"] = vertical["W"]
    if Mqq is not None:
        vertical["Mqq"] = _check_scalar("Mqq", Mqq)
    return Vehicle.from_totals(rudder=Rudder(**fin), planes=Rudder(**fin), vertical=vertical, length=REMUS_LENGTH,
                               tail=REMUS_TAIL, **TABLE6, **TABLE5[name])


def paper_table_values(name: str) -> dict[str, float]:
    """The paper's total coefficients (Tables 5 and 6, a22 corrected) of a preset.

    **Arguments:** `name` one of `PRESETS`.

    **Returns:** a dict of floats by field name: the inertia fields (`m` kg, `Izz`
    kg m^2, `a11`, `a22`, `a26`, `a66`, `xg`) and the nine total hydrodynamic
    coefficients, the keyword arguments of `Vehicle.from_totals` with the nominal rudder.
    """
    check_preset(name)
    return {**TABLE6, **TABLE5[name]}


def stack_vehicles(vehicles) -> Vehicle:
    """A batch of vehicles: one `Vehicle` whose leaves have a leading axis.

    `jax.vmap(f, in_axes=(0, ...))` then maps `f` over the batch.

    **Arguments:** `vehicles` an iterable of at least one vehicle, all of one batch shape
    (usually single vehicles).

    **Returns:** a `Vehicle` whose leaves have a new leading axis of length
    `len(vehicles)`.
    """
    vehicles = list(vehicles)
    if not vehicles:
        raise ParameterError("vehicles", "must contain at least one vehicle")
    for v in vehicles:
        _check_vehicle(v, "stack_vehicles")
    return jax.tree.map(lambda *xs: jnp.stack(xs), *vehicles)


def scale_rudder(vehicle: Vehicle, area_scale=1.0, arm_scale=1.0) -> Vehicle:
    """The vehicle with its rudder area multiplied by `area_scale` and arm by `arm_scale`.

    The hull's share is kept, so the totals change by the difference of the rudder
    shares (docs/theory.md, "The rudder split"). Differentiable in both factors; the factors are
    checked (finite, area_scale >= 0) when they are concrete.

    **Arguments:** `vehicle` one vehicle or a batch; `area_scale` the factor on Sfin
    (>= 0, default 1); `arm_scale` the factor on xfin (default 1; 2 moves the rudders
    twice as far aft of the centre of buoyancy). Either may be an array that broadcasts
    against the batch, or a traced value.

    **Returns:** the `Vehicle` with the scaled rudder.
    """
    _check_vehicle(vehicle, "scale_rudder")
    # A traced factor is the unknown of a solver (a continuation in the arm scale, a
    # design), which may try values outside the rule while it searches: its rule is not
    # carried into the program (the check's traced result is left unused).
    _check("area_scale", area_scale, "must be >= 0 (0: no rudder area)", lambda v: v >= 0)
    _check("arm_scale", arm_scale, "must be > 0 (a factor on the rudders' distance aft; "
           "with_rudder(arm=...) sets an absolute position)", lambda v: v > 0)
    return scaled_rudder(vehicle, area_scale, arm_scale)


def scaled_rudder(vehicle: Vehicle, area_scale=1.0, arm_scale=1.0) -> Vehicle:
    """`scale_rudder` of a checked vehicle and factors: the package's inner calls, inside
    its traced programs, where the factors are the unknowns of a solver."""
    rudder = vehicle.rudder
    return eqx.tree_at(
        lambda v: (v.rudder.area, v.rudder.arm),
        vehicle,
        (rudder.area * area_scale, rudder.arm * arm_scale),
    )


def with_rudder(vehicle: Vehicle, *, area=None, arm=None) -> Vehicle:
    """The vehicle with an absolute rudder area and/or arm; hull share kept.

    **Arguments:** `vehicle` one vehicle or a batch; `area` Sfin (m^2, >= 0) and `arm`
    xfin (m, relative to the centre of buoyancy, negative aft); None (default) keeps the
    vehicle's value.

    **Returns:** the `Vehicle` with that rudder.
    """
    _check_vehicle(vehicle, "with_rudder")
    rudder = vehicle.rudder
    new_area = rudder.area if area is None else _float_array(area, "area")
    new_arm = rudder.arm if arm is None else _float_array(arm, "arm")
    _check("area", new_area, "must be >= 0 (a rudder area cannot be negative)", lambda v: v >= 0)
    _check("arm", new_arm, "", None)
    if arm is not None:
        _warn_arm(new_arm)
    return eqx.tree_at(lambda v: (v.rudder.area, v.rudder.arm), vehicle, (new_area, new_arm))


def _warn_if(field: str, value, odd, why: str) -> None:
    """A `PhysicsWarning` naming `field` where the concrete `value` is `odd` (legal, but not
    what a REMUS-like vehicle has); nothing for a traced value."""
    v = _concrete(value)
    if v is not None and np.any(odd(v)):
        physics_warning(f"{field} = {_show(v)}: {why}; computing on")


def _warn_arm(arm, field: str = "rudder.arm") -> None:
    _warn_if(field, arm, lambda v: v > 0,
             "the rudders sit ahead of the centre of buoyancy (xfin > 0; a tail rudder has xfin < 0), "
             "where they destabilise instead of damping")


def perturbed_vehicles(vehicle: Vehicle, key, n: int, percent: float = 10.0, fields=HYDRO_FIELDS) -> Vehicle:
    """A batch of `n` vehicles whose hull coefficients `fields` are each multiplied by an
    independent factor uniform in [1 - percent/100, 1 + percent/100] (the rudder is kept).

    **Arguments:** `vehicle` a single vehicle; `key` a `jax.random` key; `n` the number
    of vehicles (>= 1); `percent` the factors' half-width in percent, in [0, 100)
    (default 10); `fields` the hull fields perturbed (default `HYDRO_FIELDS`, the hull's
    share of the hydrodynamic coefficients; inertia fields are allowed).

    **Returns:** a batch `Vehicle` with leaves of shape (n,) (checked: every perturbed
    vehicle must still be valid, e.g. Xu|u| < 0).
    """
    _check_vehicle(vehicle, "perturbed_vehicles")
    n = _check_count("n", n)
    p = float(percent)
    if not (np.isfinite(p) and 0 <= p < 100):
        raise ParameterError("percent", "must be in [0, 100)", percent)
    unknown = [f for f in fields if f not in INERTIA_FIELDS + HYDRO_FIELDS]
    if unknown:
        raise ParameterError("fields", f"unknown hull field(s): {', '.join(unknown)}")
    if any(np.ndim(x) != 0 for x in jax.tree.leaves(vehicle)):
        raise ParameterError("vehicle", "must be a single vehicle")
    keys = jax.random.split(key, len(fields))
    hull = vehicle.hull
    values = {}
    for k, name in zip(keys, fields):
        factor = 1.0 + (p / 100.0) * jax.random.uniform(k, (int(n),), minval=-1.0, maxval=1.0, dtype=jnp.result_type(float))
        values[name] = getattr(hull, name) * factor
    kept = [name for name in INERTIA_FIELDS + HYDRO_FIELDS + GEOMETRY_FIELDS if name not in values]
    rest = {name: jnp.broadcast_to(getattr(hull, name), (int(n),)) for name in kept}
    new_hull = Hull(**values, **rest)
    spread = lambda part: jax.tree.map(lambda x: jnp.broadcast_to(x, (int(n),)), part)  # noqa: E731
    # (a 6-DOF vehicle keeps its vertical parts and stern planes, spread over the batch)
    return Vehicle(hull=new_hull, rudder=spread(vehicle.rudder), vertical=spread(vehicle.vertical),
                   planes=spread(vehicle.planes))
