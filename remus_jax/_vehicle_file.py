"""Vehicles in TOML files: `load_vehicle` and `save_vehicle`.

The format (see `examples/remus100_cfd.toml` and docs/usage.md):

    format = "remus_jax.vehicle/2"
    name = "REMUS 100, CFD coefficients"   # optional
    basis = "totals"                        # or "hull"

    [inertia]        m, Izz, a11, a22, a26, a66, xg
    [geometry]       length, tail
    [hydrodynamics]  Xuu, Yvv, Yrr, Yuv, Yur, Nvv, Nrr, Nuv, Nur
    [rudder]         rho, cl_alpha, area, arm       the vehicle's rudder pair
    [totals_rudder]  rho, cl_alpha, area, arm       basis = "totals" only (required there)

`[rudder]` is always the rudder pair the vehicle has. With `basis = "totals"` the
hydrodynamic values are totals of hull and rudders as the paper's tables give them, and
`[totals_rudder]` says which rudder pair they contain: the hull's share is the totals
minus the share of `[totals_rudder]`, and the vehicle's totals are that hull share plus
the share of `[rudder]`. So editing `[rudder]` changes the dynamics (the rudder moves or
grows, the hull is kept); a file whose `[rudder]` equals `[totals_rudder]` has exactly
the totals written. With `basis = "hull"` the hydrodynamic values are the hull's share
alone and there is no `[totals_rudder]`. Every key is required and no other key is
accepted; values are numbers (integers or floats).

Files of the earlier format "remus_jax.vehicle/1" (no `tail`, no `[totals_rudder]`) are
still read, with a warning: their totals are taken to contain `[rudder]` (so there an
edited `[rudder]` does not change the totals) and the tail is the REMUS 100's.
"""

from __future__ import annotations

import math
import tomllib
import warnings
from pathlib import Path

import numpy as np

from ._errors import ParameterError, VehicleFileError
from ._misc import require_float64
from ._vehicle import (
    GEOMETRY_FIELDS,
    HYDRO_FIELDS,
    INERTIA_FIELDS,
    REMUS_TAIL,
    RUDDER_FIELDS,
    Hull,
    Rudder,
    Vehicle,
    check_vehicle,
)

__all__ = ["VEHICLE_FORMAT", "load_vehicle", "save_vehicle", "vehicle_to_toml", "vehicle_from_toml"]

VEHICLE_FORMAT = "remus_jax.vehicle/2"
_FORMAT_1 = "remus_jax.vehicle/1"
_SECTIONS = {
    "inertia": INERTIA_FIELDS,
    "geometry": GEOMETRY_FIELDS,
    "hydrodynamics": HYDRO_FIELDS,
    "rudder": RUDDER_FIELDS,
    "totals_rudder": RUDDER_FIELDS,
}
_TOP = ("format", "name", "basis")
_BASES = ("totals", "hull")


def _table(doc, source, section, keys, *, required=True):
    """The numbers of one table, checked: every key of `keys`, no other; None if absent
    and not `required`."""
    table = doc.get(section)
    if table is None:
        if not required:
            return None
        raise VehicleFileError(source, f"[{section}]", "missing table")
    if not isinstance(table, dict):
        raise VehicleFileError(source, section, "must be a table")
    extra = [k for k in table if k not in keys]
    if extra:
        raise VehicleFileError(source, f"{section}.{extra[0]}", f"unknown key (expected {', '.join(keys)})")
    out = {}
    for k in keys:
        if k not in table:
            raise VehicleFileError(source, f"{section}.{k}", "missing")
        x = table[k]
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise VehicleFileError(source, f"{section}.{k}", f"must be a number (got {type(x).__name__})")
        out[k] = float(x)
    return out


def vehicle_from_toml(text: str, source: str = "<string>") -> Vehicle:
    """Parse a vehicle from TOML text; errors name `source` and the offending key."""
    require_float64("vehicle_from_toml")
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
    if fmt not in (VEHICLE_FORMAT, _FORMAT_1):
        raise VehicleFileError(source, "format", f'must be "{VEHICLE_FORMAT}" (got {fmt!r})')
    if "name" in doc and not isinstance(doc["name"], str):
        raise VehicleFileError(source, "name", f"must be a string (got {type(doc['name']).__name__})")
    basis = doc.get("basis")
    if basis is None:
        raise VehicleFileError(source, "basis", 'missing (expected "totals" or "hull")')
    if basis not in _BASES:
        raise VehicleFileError(source, "basis", f'must be "totals" or "hull" (got {basis!r})')
    legacy = fmt == _FORMAT_1
    inertia = _table(doc, source, "inertia", INERTIA_FIELDS)
    geometry = _table(doc, source, "geometry", ("length",) if legacy else GEOMETRY_FIELDS)
    hydro = _table(doc, source, "hydrodynamics", HYDRO_FIELDS)
    rudder_values = _table(doc, source, "rudder", RUDDER_FIELDS)
    if legacy:
        if "totals_rudder" in doc:
            raise VehicleFileError(source, "totals_rudder", f'unknown key in format "{_FORMAT_1}"')
        warnings.warn(
            f'{source}: format "{_FORMAT_1}" read as before: '
            + ("its totals contain [rudder], so an edited [rudder] does not change the dynamics; " if basis == "totals"
               else "")
            + f"the tail is taken at the REMUS 100's {REMUS_TAIL} m. Write it again with remus_jax.save_vehicle "
            f'for format "{VEHICLE_FORMAT}" ([geometry] tail, [totals_rudder]).',
            UserWarning,
            stacklevel=3,
        )
        geometry["tail"] = REMUS_TAIL
        totals_values = rudder_values if basis == "totals" else None
    else:
        totals_values = _table(doc, source, "totals_rudder", RUDDER_FIELDS, required=False)
        if basis == "totals" and totals_values is None:
            raise VehicleFileError(
                source, "[totals_rudder]",
                'missing table: with basis = "totals" say which rudder pair the [hydrodynamics] totals contain '
                "(the same values as [rudder] if the vehicle keeps that rudder)",
            )
        if basis == "hull" and totals_values is not None:
            raise VehicleFileError(source, "totals_rudder",
                                   'only with basis = "totals" (hull values contain no rudder)')
    rudder = _built(source, "rudder", lambda: Rudder(**rudder_values))
    if basis == "hull":
        hull = _built(source, None, lambda: Hull(**geometry, **inertia, **hydro))
    else:
        contained = _built(source, "totals_rudder", lambda: Rudder(**totals_values))
        hull = _built(source, None, lambda: Vehicle.from_totals(rudder=contained, **geometry, **inertia, **hydro).hull)
    return Vehicle(hull=hull, rudder=rudder)


def _built(source, section, build):
    """`build()`, its ParameterError turned into a VehicleFileError naming the file and
    the key (`rudder.area` in `[totals_rudder]` becomes `totals_rudder.area`)."""
    try:
        return build()
    except ParameterError as e:
        field = e.field
        if section is not None and field.startswith("rudder."):
            field = section + field[len("rudder"):]
        raise VehicleFileError(source, field, e.rule + (f" (got {e.value!r})" if e.value is not None else "")) from None


def load_vehicle(path) -> Vehicle:
    """Read a vehicle from a TOML file (format in this module's docstring)."""
    require_float64("load_vehicle")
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

    With "totals" the hydrodynamic values are the vehicle's totals, which contain its own
    rudder: `[totals_rudder]` is written equal to `[rudder]` (edit `[rudder]` alone to
    change the rudder on the same hull). Floats are written with `repr`, so reading the
    text back gives the same vehicle to the last bit (hull values for "hull"; totals to
    rounding for "totals").
    """
    check_vehicle(vehicle, "vehicle_to_toml")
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
        "geometry": {k: getattr(vehicle.hull, k) for k in GEOMETRY_FIELDS},
        "hydrodynamics": hydro,
        "rudder": {k: getattr(vehicle.rudder, k) for k in RUDDER_FIELDS},
    }
    if basis == "totals":
        sections["totals_rudder"] = sections["rudder"]
    for section, table in sections.items():
        lines.append("")
        lines.append(f"[{section}]")
        lines.extend(f"{k} = {_fmt(v)}" for k, v in table.items())
    return "\n".join(lines) + "\n"


def save_vehicle(vehicle: Vehicle, path, *, name: str = "", basis: str = "totals") -> Path:
    """Write a vehicle to a TOML file (`vehicle_to_toml`); returns the path. A path that
    cannot be written raises a `VehicleFileError` naming it."""
    p = Path(path)
    text = vehicle_to_toml(vehicle, name=name, basis=basis)
    try:
        p.write_text(text, encoding="utf-8")
    except OSError as e:
        raise VehicleFileError(p, None, f"cannot write: {e.strerror or e}") from None
    return p
