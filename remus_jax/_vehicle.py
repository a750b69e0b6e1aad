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
from ._validate import check_fields as _check_fields
from ._validate import check_vehicle as _check_vehicle
from ._validate import concrete as _concrete
from ._validate import float_array as _float_array
from ._validate import float_field as _float_field
from ._misc import module_repr as _module_repr
from ._validate import require_float64 as _require_float64
from ._validate import show as _show

__all__ = [
    "Hull",
    "Rudder",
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

#: Prestero's (2001b) maximum rudder deflection of the REMUS 100: 13.6 deg, in rad.
DEFAULT_MAX_DEFLECTION = float(np.deg2rad(13.6))

INERTIA_FIELDS = ("m", "Izz", "a11", "a22", "a26", "a66", "xg")
HYDRO_FIELDS = ("Xuu", "Yvv", "Yrr", "Yuv", "Yur", "Nvv", "Nrr", "Nuv", "Nur")
RUDDER_FIELDS = ("rho", "cl_alpha", "area", "arm")
GEOMETRY_FIELDS = ("length", "tail")

#: Hull length of the REMUS 100 (Table 1), m.
REMUS_LENGTH = 1.33

#: Axial position of the REMUS 100's tail relative to the centre of buoyancy (m, negative:
#: aft). The hull is 1.33 m long (Table 1) and its centre of buoyancy lies about 0.611 m
#: aft of the nose (Prestero 2001b, hull profile), so the tail is at -(1.33 - 0.611) m.
#: The nominal rudders (xfin = -0.638 m) then sit 0.081 m forward of the tail, on the
#: tail cone; an arm beyond the tail puts them on an extension (a boom).
REMUS_TAIL = -0.719  # -(1.33 - 0.611)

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
        lift = self.rho * self.cl_alpha * self.area
        return {
            "Yuv": -lift,
            "Yur": -lift * self.arm,
            "Nuv": -lift * self.arm,
            "Nur": -lift * self.arm**2,
        }

    def __repr__(self):
        return _module_repr(self)


#: The coefficients that hold a rudder share (`Rudder.share`).
RUDDER_SHARE_FIELDS = ("Yuv", "Yur", "Nuv", "Nur")


class Vehicle(eqx.Module):
    """A REMUS-like vehicle: a `Hull` and a `Rudder` pair.

    **Arguments:** `hull` a `Hull` (inertia, geometry and the hull's share of the
    coefficients), `rudder` a `Rudder`; their leaves share one batch shape (() for one
    vehicle; a batch of vehicles is a vehicle with a leading axis, `stack_vehicles`). From
    the paper's total coefficients, `Vehicle.from_totals`.

    The total coefficients that enter the equations of motion are available as
    attributes named as in `Hull` (`vehicle.Yuv`, `vehicle.Nur`, ...): hull share plus
    rudder share. Inertia is read from `vehicle.hull`.
    """

    hull: Hull
    rudder: Rudder

    def __repr__(self):
        return _module_repr(self)

    @property
    def aft_of_tail(self):
        """How far aft of the hull's tail the rudders sit (m): `hull.tail - rudder.arm`;
        > 0 means they are on an extension beyond the hull (a boom)."""
        return self.hull.tail - self.rudder.arm

    @classmethod
    def from_totals(cls, *, rudder: Rudder, length=REMUS_LENGTH, tail=REMUS_TAIL, **values) -> "Vehicle":
        """Build a vehicle from total coefficients (hull and rudders together).

        The hull's share is the total minus the rudder share of `rudder`, so the totals
        of the returned vehicle equal `values` exactly (to rounding).

        **Arguments:** the inertia fields (`m`, `Izz`, `a11`, `a22`, `a26`, `a66`,
        `xg`), the total hydrodynamic coefficients (`Xuu`, ..., `Nur`), the `rudder`
        that is part of those totals, and optionally the hull `length` and `tail` (m).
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
        # Concrete values in numpy (the same IEEE float64 arithmetic, without compiling an XLA
        # program per operation); traced ones in jax.
        concrete = all(_concrete(x) is not None for x in jax.tree.leaves(rudder))
        share = (jax.tree.map(np.asarray, rudder) if concrete else rudder).share()
        hull_values = dict(values)
        for k, s in share.items():
            total = _float_array(values[k], k)
            hull_values[k] = np.asarray(total) - s if concrete and _concrete(total) is not None else total - s
        return cls(hull=Hull(length=length, tail=tail, **hull_values), rudder=rudder)

    def _total(self, name: str):
        value = getattr(self.hull, name)
        if name not in RUDDER_SHARE_FIELDS:  # no rudder share: nothing to compute
            return value
        return value + self.rudder.share()[name]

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


# Prestero (2001b) rudder pair of the REMUS 100 (docs/theory.md, "The rudder split").
_NOMINAL_RUDDER = dict(rho=1030.0, cl_alpha=3.12, area=0.00665, arm=-0.638)

# Table 6 (a22 corrected from the extracted text's -17.9 to Prestero's 35.5; docs/theory.md).
_TABLE6 = dict(
    m=30.5, Izz=3.45, a11=0.93, a22=35.5, a26=-1.93, a66=4.88, xg=0.0,
    Yrr=0.632, Yur=8.62, Nrr=-94.0, Nur=-6.40,
)

# Table 5: the CFD (Li & Su) and Prestero (2001b) columns.
_TABLE5 = {
    "cfd": dict(Xuu=-3.91, Yvv=-100.0, Nvv=7.38, Yuv=-17.9, Nuv=-30.0),
    "prestero": dict(Xuu=-3.87, Yvv=-131.0, Nvv=-3.18, Yuv=-28.6, Nuv=-16.9),
}

#: Names of the built-in presets.
PRESETS = tuple(_TABLE5)


def preset(name: str) -> Vehicle:
    """A built-in REMUS 100 vehicle: `"cfd"` (Table 5 CFD column) or `"prestero"`.

    Both use Table 6 for inertia and the remaining coefficients, with a22 = 35.5 kg
    (the extracted Table 6 prints -17.9, the Yuv value in the wrong row) and
    Prestero's nominal rudder pair (rho 1030 kg/m^3, cLa 3.12 /rad, Sfin 0.00665 m^2,
    xfin -0.638 m); hull length 1.33 m (Table 1), tail at `REMUS_TAIL` (-0.719 m).

    **Arguments:** `name` one of `PRESETS` ("cfd", "prestero").

    **Returns:** a single `Vehicle` (float64 scalars; needs `jax_enable_x64`).
    """
    _require_float64("preset")
    if name not in _TABLE5:
        raise ParameterError("preset", f"must be one of {', '.join(PRESETS)}", name)
    return Vehicle.from_totals(
        rudder=Rudder(**_NOMINAL_RUDDER), length=REMUS_LENGTH, tail=REMUS_TAIL, **_TABLE6, **_TABLE5[name]
    )


def paper_table_values(name: str) -> dict[str, float]:
    """The paper's total coefficients (Tables 5 and 6, a22 corrected) of a preset.

    **Arguments:** `name` one of `PRESETS`.

    **Returns:** a dict of floats by field name: the inertia fields (`m` kg, `Izz`
    kg m^2, `a11`, `a22`, `a26`, `a66`, `xg`) and the nine total hydrodynamic
    coefficients, the keyword arguments of `Vehicle.from_totals` with the nominal rudder.
    """
    if name not in _TABLE5:
        raise ParameterError("preset", f"must be one of {', '.join(PRESETS)}", name)
    return {**_TABLE6, **_TABLE5[name]}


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
    rudder = jax.tree.map(lambda x: jnp.broadcast_to(x, (int(n),)), vehicle.rudder)
    return Vehicle(hull=new_hull, rudder=rudder)
