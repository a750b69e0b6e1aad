"""Vehicles in TOML files: `load_vehicle` and `save_vehicle`.

The format (see `examples/remus100_cfd.toml` and docs/usage.md):

    format = "remus_jax.vehicle/1"
    name = "REMUS 100, CFD coefficients"   # optional
    basis = "totals"                        # or "hull"

    [inertia]        m, Izz, a11, a22, a26, a66, xg
    [geometry]       length
    [hydrodynamics]  Xuu, Yvv, Yrr, Yuv, Yur, Nvv, Nrr, Nuv, Nur
    [rudder]         rho, cl_alpha, area, arm

With `basis = "totals"` the hydrodynamic values include the rudder pair's share (as the
paper's tables do) and the hull's share is derived from `[rudder]`; with
`basis = "hull"` they are the hull's share alone. Every key is required and no other
key is accepted; values are numbers (integers or floats).
"""

from __future__ import annotations

import math
import tomllib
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


def vehicle_from_toml(text: str, source: str = "<string>") -> Vehicle:
    """Parse a vehicle from TOML text; errors name `source` and the offending key."""
    try:
        doc = tomllib.loads(text)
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
        extra = [k for k in table if k not in keys]
        if extra:
            raise VehicleFileError(source, f"{section}.{extra[0]}", f"unknown key (expected {', '.join(keys)})")
        values[section] = {}
        for k in keys:
            if k not in table:
                raise VehicleFileError(source, f"{section}.{k}", "missing")
            x = table[k]
            if isinstance(x, bool) or not isinstance(x, (int, float)):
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
    return "\n".join(lines) + "\n"


def save_vehicle(vehicle: Vehicle, path, *, name: str = "", basis: str = "totals") -> Path:
    """Write a vehicle to a TOML file; returns the path."""
    p = Path(path)
    p.write_text(vehicle_to_toml(vehicle, name=name, basis=basis), encoding="utf-8")
    return p
