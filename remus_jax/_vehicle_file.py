"""Vehicles in TOML files: `load_vehicle` and `save_vehicle`.

The format (see `examples/remus100_cfd.toml` and docs/usage.md):

    format = "remus_jax.vehicle/1"
    name = "REMUS 100, CFD coefficients"   # optional
    basis = "totals"                        # or "hull"

    [inertia]        m, Izz, a11, a22, a26, a66, xg
    [geometry]       length
    [hydrodynamics]  Xuu, Yvv, Yrr, Yuv, Yur, Nvv, Nrr, Nuv, Nur
    [rudder]         rho, cl_alpha, area, arm
                     optional: max_deflection_deg, rate_limit_deg_s, stall_angle_deg

With `basis = "totals"` the hydrodynamic values include the rudder pair's share (as the
paper's tables do) and the hull's share is derived from `[rudder]`; with
`basis = "hull"` they are the hull's share alone. Every key is required, except the
rudder's control-surface keys (degrees and degrees per second; absent: the `Rudder`
defaults, 13.6 deg, no rate limit, no stall; `inf` allowed for the last two), and no
other key is accepted; values are numbers (integers or floats). Degrees are converted
to radians correctly rounded from the decimal text, and written as the shortest decimal
that converts back to the same radians, so a file round trip is exact.
"""

from __future__ import annotations

import math
import tomllib
from decimal import Decimal, localcontext
from pathlib import Path

import numpy as np

from ._errors import ParameterError, VehicleFileError
from ._vehicle import HYDRO_FIELDS, INERTIA_FIELDS, RUDDER_FIELDS, Hull, Rudder, Vehicle

__all__ = ["VEHICLE_FORMAT", "load_vehicle", "save_vehicle", "vehicle_to_toml", "vehicle_from_toml"]

VEHICLE_FORMAT = "remus_jax.vehicle/1"
_SECTIONS = {
    "inertia": INERTIA_FIELDS,
    "geometry": ("length",),
    "hydrodynamics": HYDRO_FIELDS,
    "rudder": RUDDER_FIELDS,
}
_TOP = ("format", "name", "basis")
_BASES = ("totals", "hull")
# The rudder as a control surface: optional keys in degrees, and the Rudder field each sets.
_RUDDER_DEGREES = {"max_deflection_deg": "max_deflection", "rate_limit_deg_s": "rate_limit",
                   "stall_angle_deg": "stall_angle"}
_RUDDER_DEGREE_RULES = {
    "max_deflection_deg": ("must be in (0, 90) degrees", lambda d: 0 < d < 90),
    "rate_limit_deg_s": ("must be > 0 (degrees per second; inf: no limit)", lambda d: d > 0),
    "stall_angle_deg": ("must be > 0 (degrees; inf: no stall)", lambda d: d > 0),
}
_PI = Decimal("3.14159265358979323846264338327950288419716939937510582097494459")


def _deg_to_rad(value) -> float:
    """Degrees (a number or its decimal text) to radians, correctly rounded."""
    with localcontext() as ctx:
        ctx.prec = 60
        return float(Decimal(value) * _PI / 180)


def _rad_to_deg_text(x: float) -> str:
    """The shortest decimal of degrees that `_deg_to_rad` turns back into `x` exactly."""
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    with localcontext() as ctx:
        ctx.prec = 60
        exact = Decimal(x) * 180 / _PI
    for digits in range(1, 40):
        text = f"{exact:.{digits}g}".replace("E", "e")
        if "." not in text and "e" not in text:
            text += ".0"
        if _deg_to_rad(text) == x:
            return text
    raise AssertionError(f"no decimal of degrees converts back to {x!r}")  # 40 digits always do


def vehicle_from_toml(text: str, source: str = "<string>") -> Vehicle:
    """Parse a vehicle from TOML text; errors name `source` and the offending key."""
    try:
        # Floats as Decimal, so that degrees convert to radians from their decimal text.
        doc = tomllib.loads(text, parse_float=Decimal)
    except tomllib.TOMLDecodeError as e:
        raise VehicleFileError(source, None, f"TOML syntax error: {e}") from None
    unknown = [k for k in doc if k not in _TOP and k not in _SECTIONS]
    if unknown:
        raise VehicleFileError(source, unknown[0], f"unknown key (expected {', '.join(_TOP + tuple(_SECTIONS))})")
    fmt = doc.get("format")
    if fmt is None:
        raise VehicleFileError(source, "format", f'missing (expected "{VEHICLE_FORMAT}")')
    if fmt != VEHICLE_FORMAT:
        raise VehicleFileError(source, "format", f'must be "{VEHICLE_FORMAT}" (got {fmt!r})')
    if "name" in doc and not isinstance(doc["name"], str):
        raise VehicleFileError(source, "name", f"must be a string (got {type(doc['name']).__name__})")
    basis = doc.get("basis")
    if basis is None:
        raise VehicleFileError(source, "basis", 'missing (expected "totals" or "hull")')
    if basis not in _BASES:
        raise VehicleFileError(source, "basis", f'must be "totals" or "hull" (got {basis!r})')
    values: dict[str, dict[str, float]] = {}
    for section, keys in _SECTIONS.items():
        table = doc.get(section)
        if table is None:
            raise VehicleFileError(source, f"[{section}]", "missing table")
        if not isinstance(table, dict):
            raise VehicleFileError(source, section, "must be a table")
        optional = tuple(_RUDDER_DEGREES) if section == "rudder" else ()
        extra = [k for k in table if k not in keys + optional]
        if extra:
            raise VehicleFileError(source, f"{section}.{extra[0]}",
                                   f"unknown key (expected {', '.join(keys + optional)})")
        values[section] = {}
        for k in optional:
            if k in table:
                values[section][_RUDDER_DEGREES[k]] = _rudder_degrees(source, k, table[k])
        for k in keys:
            if k not in table:
                raise VehicleFileError(source, f"{section}.{k}", "missing")
            x = table[k]
            if isinstance(x, bool) or not isinstance(x, (int, Decimal)):
                raise VehicleFileError(source, f"{section}.{k}", f"must be a number (got {type(x).__name__})")
            values[section][k] = float(x)
    try:
        rudder = Rudder(**values["rudder"])
        if basis == "totals":
            return Vehicle.from_totals(
                rudder=rudder, length=values["geometry"]["length"], **values["inertia"], **values["hydrodynamics"]
            )
        hull = Hull(length=values["geometry"]["length"], **values["inertia"], **values["hydrodynamics"])
        return Vehicle(hull=hull, rudder=rudder)
    except ParameterError as e:
        raise VehicleFileError(source, e.field, e.rule + (f" (got {e.value!r})" if e.value is not None else "")) from None


def _rudder_degrees(source, key: str, x) -> float:
    """An optional [rudder] key in degrees, checked, as radians."""
    field = f"rudder.{key}"
    if isinstance(x, bool) or not isinstance(x, (int, Decimal)):
        raise VehicleFileError(source, field, f"must be a number (got {type(x).__name__})")
    rule, ok = _RUDDER_DEGREE_RULES[key]
    d = float(x)
    if math.isnan(d) or (key == "max_deflection_deg" and math.isinf(d)) or not ok(d):
        raise VehicleFileError(source, field, f"{rule} (got {d!r})")
    rad = _deg_to_rad(x)
    if key == "max_deflection_deg" and not rad < math.pi / 2:  # 90 deg to rounding
        raise VehicleFileError(source, field, f"{rule} (got {d!r})")
    return rad


def load_vehicle(path) -> Vehicle:
    """Read a vehicle from a TOML file (format in this module's docstring)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise VehicleFileError(p, None, f"cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise VehicleFileError(p, None, "not UTF-8 text") from None
    return vehicle_from_toml(text, source=str(p))


def _fmt(x) -> str:
    a = np.asarray(x)
    if a.ndim != 0:
        raise ParameterError("vehicle", "must be a single vehicle (not a batch) to be written", a.shape)
    x = float(a)
    if not math.isfinite(x):
        raise ParameterError("value", "must be finite to be written", x)
    return repr(x)


def _rudder_degree_lines(rudder: Rudder) -> list[str]:
    """The rudder's control-surface keys, in degrees (exact: `_rad_to_deg_text`)."""
    lines = []
    for key, attr in _RUDDER_DEGREES.items():
        a = np.asarray(getattr(rudder, attr))
        if a.ndim != 0:
            raise ParameterError("vehicle", "must be a single vehicle (not a batch) to be written", a.shape)
        lines.append(f"{key} = {_rad_to_deg_text(float(a))}")  # inf (no limit, no stall) is valid TOML
    return lines


def vehicle_to_toml(vehicle: Vehicle, *, name: str = "", basis: str = "totals") -> str:
    """TOML text for a single vehicle; `basis` "totals" (as the paper's tables) or "hull".

    Floats are written with `repr`, so reading the text back gives the same vehicle to
    the last bit (hull values for "hull"; totals to rounding for "totals").
    """
    if basis not in _BASES:
        raise ParameterError("basis", 'must be "totals" or "hull"', basis)
    hydro = vehicle.totals() if basis == "totals" else {k: getattr(vehicle.hull, k) for k in HYDRO_FIELDS}
    lines = [f'format = "{VEHICLE_FORMAT}"']
    if name:
        escaped = name.replace("\\", "\\\\").replace('"', '\\"')
        lines.append(f'name = "{escaped}"')
    lines.append(f'basis = "{basis}"')
    sections = {
        "inertia": {k: getattr(vehicle.hull, k) for k in INERTIA_FIELDS},
        "geometry": {"length": vehicle.hull.length},
        "hydrodynamics": hydro,
        "rudder": {k: getattr(vehicle.rudder, k) for k in RUDDER_FIELDS},
    }
    for section, table in sections.items():
        lines.append("")
        lines.append(f"[{section}]")
        lines.extend(f"{k} = {_fmt(v)}" for k, v in table.items())
        if section == "rudder":
            lines.extend(_rudder_degree_lines(vehicle.rudder))
    return "\n".join(lines) + "\n"


def save_vehicle(vehicle: Vehicle, path, *, name: str = "", basis: str = "totals") -> Path:
    """Write a vehicle to a TOML file; returns the path."""
    p = Path(path)
    p.write_text(vehicle_to_toml(vehicle, name=name, basis=basis), encoding="utf-8")
    return p
