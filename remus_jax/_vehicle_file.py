"""Vehicles in TOML files: `load_vehicle` and `save_vehicle`.

The format (see `examples/remus100_cfd.toml` and docs/usage.md):

    format = "remus_jax.vehicle/2"
    name = "REMUS 100, CFD coefficients"   # optional
    basis = "totals"                        # or "hull"

    [inertia]        m, Izz, a11, a22, a26, a66, xg
    [geometry]       length, tail
    [hydrodynamics]  Xuu, Yvv, Yrr, Yuv, Yur, Nvv, Nrr, Nuv, Nur
    [rudder]         rho, cl_alpha, area, arm       the vehicle's rudder pair
                     optional: max_deflection_deg, rate_limit_deg_s, stall_angle_deg
    [totals_rudder]  rho, cl_alpha, area, arm       basis = "totals" only (required there)
    [vertical]       Ixx, Iyy, a33, a44, a55, a35, zg, W, B, K_prop,
                     Zww, Zqq, Zuw, Zuq, Mww, Mqq, Muw, Muq, Kpp   optional: a 6-DOF vehicle
    [planes]         as [rudder]: the stern planes  with [vertical] (both or neither)
    [totals_planes]  rho, cl_alpha, area, arm       with [planes] and basis = "totals" only

`[rudder]` is always the rudder pair the vehicle has. With `basis = "totals"` the
hydrodynamic values are totals of hull and rudders as the paper's tables give them, and
`[totals_rudder]` says which rudder pair they contain: the hull's share is the totals
minus the share of `[totals_rudder]`, and the vehicle's totals are that hull share plus
the share of `[rudder]`. So editing `[rudder]` changes the dynamics (the rudder moves or
grows, the hull is kept); a file whose `[rudder]` equals `[totals_rudder]` has exactly
the totals written. With `basis = "hull"` the hydrodynamic values are the hull's share
alone and there is no `[totals_rudder]`. Every key is required, except the rudder's
control-surface keys in `[rudder]` (degrees and degrees per second; absent: the `Rudder`
defaults, 13.6 deg, no rate limit, no stall; `inf` allowed for the last two), and no
other key is accepted; values are numbers (integers or floats). An error names the key
as the file spells it (`inertia.Izz`, not the `Hull` field `hull.Izz`). Degrees are converted to
radians correctly rounded from the decimal text, and written as the shortest decimal
that converts back to the same radians, so a file round trip is exact.

The 6-DOF tables (docs/sixdof.md) follow the same convention: with `basis = "totals"` the
vertical coefficients of `[vertical]` are totals that contain the stern planes of
`[totals_planes]`, and the vehicle has the planes of `[planes]`; with `basis = "hull"`
they are the hull's share. A file without them is a 3-DOF vehicle, as before.

Files of the earlier format "remus_jax.vehicle/1" (no `tail`, no `[totals_rudder]`) are
still read, with a warning: their totals are taken to contain `[rudder]` (so there an
edited `[rudder]` does not change the totals) and the tail is the REMUS 100's.
"""

from __future__ import annotations

import math
import os
import tomllib
import warnings
from decimal import Decimal, localcontext
from pathlib import Path

import numpy as np

# Without JAX at import: the writer serves `remus-jax template --preset` (`preset_toml`),
# which starts no JAX; reading a file, or writing a `Vehicle`, imports the vehicle modules.
from ._errors import ParameterError, VehicleFileError
from ._presets import (
    GEOMETRY_FIELDS,
    HYDRO_FIELDS,
    INERTIA_FIELDS,
    REMUS_TAIL,
    RUDDER_FIELDS,
    VERTICAL_FIELDS,
    VERTICAL_HYDRO_FIELDS,
    VERTICAL_INERTIA_FIELDS,
    preset_tables,
)

__all__ = ["VEHICLE_FORMAT", "load_vehicle", "save_vehicle", "to_toml", "from_toml", "preset_toml"]

VEHICLE_FORMAT = "remus_jax.vehicle/2"
_FORMAT_1 = "remus_jax.vehicle/1"
_SECTIONS = {
    "inertia": INERTIA_FIELDS,
    "geometry": GEOMETRY_FIELDS,
    "hydrodynamics": HYDRO_FIELDS,
    "rudder": RUDDER_FIELDS,
    "totals_rudder": RUDDER_FIELDS,
    "vertical": VERTICAL_FIELDS,
    "planes": RUDDER_FIELDS,
    "totals_planes": RUDDER_FIELDS,
}
#: The optional tables of a 6-DOF vehicle (docs/sixdof.md).
_SIX_DOF_SECTIONS = ("vertical", "planes", "totals_planes")
_TOP = ("format", "name", "basis")
_BASES = ("totals", "hull")
# The rudder as a control surface: optional keys of [rudder] in degrees, and the Rudder
# field each sets.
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


def _rudder_degrees(source, key: str, x, section: str = "rudder") -> float:
    """An optional [rudder] (or [planes]) key in degrees, checked, as radians."""
    field = f"{section}.{key}"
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


def _table(doc, source, section, keys, *, required=True, degrees=False):
    """The numbers of one table, checked: every key of `keys`, no other; None if absent
    and not `required`. With `degrees`, also the optional control-surface keys of
    `[rudder]`, as radians under their Rudder field names."""
    table = doc.get(section)
    if table is None:
        if not required:
            return None
        raise VehicleFileError(source, f"[{section}]", "missing table")
    if not isinstance(table, dict):
        raise VehicleFileError(source, section, "must be a table")
    allowed = tuple(keys) + (tuple(_RUDDER_DEGREES) if degrees else ())
    extra = [k for k in table if k not in allowed]
    if extra:
        raise VehicleFileError(source, f"{section}.{extra[0]}", f"unknown key (expected {', '.join(allowed)})")
    out = {}
    for k in _RUDDER_DEGREES if degrees else ():
        if k in table:
            out[_RUDDER_DEGREES[k]] = _rudder_degrees(source, k, table[k], section)
    for k in keys:
        if k not in table:
            raise VehicleFileError(source, f"{section}.{k}", "missing")
        x = table[k]
        if isinstance(x, bool) or not isinstance(x, (int, Decimal)):
            raise VehicleFileError(source, f"{section}.{k}", f"must be a number (got {type(x).__name__})")
        out[k] = float(x)
    return out


def from_toml(text: str, source: str = "<string>"):
    """Parse a vehicle from TOML text (the format of this module's docstring; public as
    `Vehicle.from_toml`).

    **Arguments:** `text` the TOML text; `source` the name errors give for it (default
    "<string>"; `load_vehicle` passes the path).

    **Returns:** a single `Vehicle`.

    **Raises:** `VehicleFileError` naming `source` and the key as the file spells it
    (`inertia.Izz`) for a syntax error, an unknown or missing key or table, a value that
    is not a number, or a value the vehicle refuses.
    """
    from ._validate import require_float64
    from ._vehicle import Hull, Rudder, Vehicle

    require_float64("Vehicle.from_toml")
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
    if legacy and any(k in doc for k in _SIX_DOF_SECTIONS):
        raise VehicleFileError(source, next(k for k in _SIX_DOF_SECTIONS if k in doc),
                               f'unknown key in format "{_FORMAT_1}"')
    inertia = _table(doc, source, "inertia", INERTIA_FIELDS)
    geometry = _table(doc, source, "geometry", ("length",) if legacy else GEOMETRY_FIELDS)
    hydro = _table(doc, source, "hydrodynamics", HYDRO_FIELDS)
    rudder_values = _table(doc, source, "rudder", RUDDER_FIELDS, degrees=True)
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
        totals_values = {k: rudder_values[k] for k in RUDDER_FIELDS} if basis == "totals" else None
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
    vertical, planes = _six_dof_parts(doc, source, basis)
    return Vehicle(hull=hull, rudder=rudder, vertical=vertical, planes=planes)


def _six_dof_parts(doc, source, basis):
    """The `VerticalHull` and stern planes of a file's [vertical], [planes] and
    [totals_planes] tables (module docstring), or (None, None) for a 3-DOF file."""
    from ._vehicle import Rudder, VerticalHull, _less_share

    vertical_values = _table(doc, source, "vertical", VERTICAL_FIELDS, required=False)
    plane_values = _table(doc, source, "planes", RUDDER_FIELDS, required=False, degrees=True)
    totals_values = _table(doc, source, "totals_planes", RUDDER_FIELDS, required=False)
    if vertical_values is None and plane_values is None:
        if totals_values is not None:
            raise VehicleFileError(source, "totals_planes", "only with [vertical] and [planes] (a 6-DOF vehicle)")
        return None, None
    if vertical_values is None or plane_values is None:
        missing = "[vertical]" if vertical_values is None else "[planes]"
        raise VehicleFileError(source, missing, "missing table: a 6-DOF vehicle has both [vertical] and [planes]")
    if basis == "totals" and totals_values is None:
        raise VehicleFileError(source, "[totals_planes]",
                               'missing table: with basis = "totals" say which stern planes the [vertical] totals '
                               "contain (the same values as [planes] if the vehicle keeps them)")
    if basis == "hull" and totals_values is not None:
        raise VehicleFileError(source, "totals_planes", 'only with basis = "totals" (hull values contain no planes)')
    planes = _built(source, "planes", lambda: Rudder(**plane_values))
    if basis == "hull":
        return _built(source, None, lambda: VerticalHull(**vertical_values)), planes
    contained = _built(source, "totals_planes", lambda: Rudder(**totals_values))
    # The hull's share: the totals less the contained planes' share, as Vehicle.from_totals takes it.
    return _built(source, None, lambda: VerticalHull(**_less_share(vertical_values, contained,
                                                                   Rudder.plane_share))), planes


# The table of the file that holds each Hull field: errors name the key as the file spells it.
_HULL_TABLE = {**{k: "inertia" for k in INERTIA_FIELDS}, **{k: "geometry" for k in GEOMETRY_FIELDS},
               **{k: "hydrodynamics" for k in HYDRO_FIELDS}}


def _file_field(field: str, section: str | None = "rudder") -> str:
    """A field of `Hull`/`Rudder` (`hull.Izz`, `rudder.area`, or several joined by ", ")
    as the file spells it (`inertia.Izz`, `<section>.area`)."""
    out = []
    for part in field.split(", "):
        head, _, name = part.partition(".")
        if head == "hull" and name in _HULL_TABLE:
            part = f"{_HULL_TABLE[name]}.{name}"
        elif head == "rudder" and section is not None:
            part = f"{section}.{name}"
        out.append(part)
    return ", ".join(out)


def _built(source, section, build):
    """`build()`, its ParameterError turned into a VehicleFileError naming the file and
    the key as the file spells it (`hull.Izz` becomes `inertia.Izz`, `rudder.area` in
    `[totals_rudder]` becomes `totals_rudder.area`)."""
    try:
        return build()
    except ParameterError as e:
        raise VehicleFileError(source, _file_field(e.field, section),
                               e.rule + (f" (got {e.value!r})" if e.value is not None else "")) from None


def load_vehicle(path):
    """Read a vehicle from a TOML file (format in this module's docstring).

    **Arguments:** `path` the file (str or `Path`, UTF-8 text).

    **Returns:** a single `Vehicle`; `VehicleFileError` naming the path and the key as
    for `Vehicle.from_toml`, or when the file cannot be read.
    """
    from ._validate import require_float64

    require_float64("load_vehicle")
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError("path", "must be a file path (a str or a pathlib.Path)", type(path).__name__)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise VehicleFileError(p, None, f"cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise VehicleFileError(p, None, "not UTF-8 text") from None
    return from_toml(text, source=str(p))


def _number(x) -> float:
    """A single value as a float (a batch refused)."""
    a = np.asarray(x)
    if a.ndim != 0:
        raise ParameterError("vehicle", "must be a single vehicle (not a batch) to be written", a.shape)
    return float(a)


def _fmt(x) -> str:
    x = _number(x)
    if not math.isfinite(x):
        raise ParameterError("value", "must be finite to be written", x)
    return repr(x)


# The control-surface fields of a fin pair, written in degrees under these keys.
_DEGREE_KEYS = {field: key for key, field in _RUDDER_DEGREES.items()}


def _fins(fin, degrees: bool = True) -> dict:
    """A fin pair's table (`RUDDER_FIELDS`, with `degrees` its control-surface fields too)."""
    return {k: getattr(fin, k) for k in RUDDER_FIELDS + (tuple(_DEGREE_KEYS) if degrees else ())}


def _text(tables: dict, *, name: str, basis: str) -> str:
    """The vehicle file's text: the top-level keys, then each table of `tables` (a dict
    of values by key, in order; a fin pair's control-surface fields written in degrees,
    exactly, `_rad_to_deg_text`)."""
    lines = [f'format = "{VEHICLE_FORMAT}"']
    if name:
        escaped = name.replace("\\", "\\\\").replace('"', '\\"')
        lines.append(f'name = "{escaped}"')
    lines.append(f'basis = "{basis}"')
    for section, table in tables.items():
        lines.append("")
        lines.append(f"[{section}]")
        # inf (no limit, no stall) is valid TOML in degrees
        lines.extend(f"{k} = {_fmt(v)}" if k not in _DEGREE_KEYS else f"{_DEGREE_KEYS[k]} = {_rad_to_deg_text(_number(v))}"
                     for k, v in table.items())
    return "\n".join(lines) + "\n"


def _check_basis(basis) -> None:
    if basis not in _BASES:
        raise ParameterError("basis", 'must be "totals" or "hull"', basis)


def to_toml(vehicle, *, name: str = "", basis: str = "totals") -> str:
    """TOML text for a single vehicle; `basis` "totals" (as the paper's tables) or "hull"
    (public as `Vehicle.to_toml`).

    With "totals" the hydrodynamic values are the vehicle's totals, which contain its own
    rudder: `[totals_rudder]` is written equal to `[rudder]` (edit `[rudder]` alone to
    change the rudder on the same hull). Floats are written with `repr`, so reading the
    text back gives the same vehicle to the last bit (hull values for "hull"; totals to
    rounding for "totals").

    **Arguments:** `vehicle` a single vehicle (finite values); `name` an optional
    description written as `name = "..."` (default none); `basis` "totals" (default) or
    "hull".

    **Returns:** the text (str), format `VEHICLE_FORMAT`.
    """
    from ._validate import check_vehicle

    check_vehicle(vehicle, "Vehicle.to_toml")
    _check_basis(basis)
    hydro = vehicle.totals() if basis == "totals" else {k: getattr(vehicle.hull, k) for k in HYDRO_FIELDS}
    tables = {
        "inertia": {k: getattr(vehicle.hull, k) for k in INERTIA_FIELDS},
        "geometry": {k: getattr(vehicle.hull, k) for k in GEOMETRY_FIELDS},
        "hydrodynamics": hydro,
        "rudder": _fins(vehicle.rudder),
    }
    if basis == "totals":
        tables["totals_rudder"] = _fins(vehicle.rudder, degrees=False)
    if vehicle.vertical is not None:
        vertical = {k: getattr(vehicle.vertical, k) for k in VERTICAL_INERTIA_FIELDS}
        vertical.update(vehicle.vertical_totals() if basis == "totals"
                        else {k: getattr(vehicle.vertical, k) for k in VERTICAL_HYDRO_FIELDS})
        tables["vertical"] = vertical
        tables["planes"] = _fins(vehicle.planes)
        if basis == "totals":
            tables["totals_planes"] = _fins(vehicle.planes, degrees=False)
    return _text(tables, name=name, basis=basis)


def preset_toml(preset: str, *, name: str = "", basis: str = "totals") -> str:
    """`to_toml(remus_jax.preset(preset), name=name, basis=basis)`, the same text, computed
    without JAX (`remus_jax._presets.preset_tables`): what `remus-jax template --preset`
    writes.

    **Arguments:** `preset` one of the 3-DOF presets' names ("cfd", "prestero"); `name`,
    `basis` as for `to_toml`.

    **Returns:** the text (str), format `VEHICLE_FORMAT`.
    """
    tables = preset_tables(preset, basis)
    _check_basis(basis)
    return _text(tables, name=name, basis=basis)


def save_vehicle(vehicle, path, *, name: str = "", basis: str = "totals") -> Path:
    """Write a vehicle to a TOML file (its text is `Vehicle.to_toml`).

    **Arguments:** `vehicle` a single vehicle; `path` the file to write (str or `Path`;
    an existing file is replaced); `name`, `basis` as for `Vehicle.to_toml`.

    **Returns:** the `Path` written. A path that cannot be written raises a
    `VehicleFileError` naming it.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError("path", "must be a file path (a str or a pathlib.Path)", type(path).__name__)
    p = Path(path)
    text = to_toml(vehicle, name=name, basis=basis)
    try:
        p.write_text(text, encoding="utf-8")
    except OSError as e:
        raise VehicleFileError(p, None, f"cannot write: {e.strerror or e}") from None
    return p
