"""`remus-jax template`: a preset (or a vehicle file) written as a vehicle TOML file to
edit, every key with a comment giving its unit and meaning.

The text is the library's `rj.Vehicle.to_toml` (so it reads back with `rj.load_vehicle`
as the same vehicle, leaf for leaf; for a preset as it is, the same text written without
starting JAX, `remus_jax._vehicle_file.preset_toml`) with comments added: a header saying how the file
works, one line above each table and one after each key. `remus-jax template --preset
cfd` writes the vehicle the repository's examples/remus100_cfd.toml holds, so a pip-installed
package needs no examples folder.
"""

from __future__ import annotations

import re

from . import _common

#: A description of each preset, the file's `name` by default.
PRESET_NAMES = {"cfd": "REMUS 100, Li & Su CFD coefficients (Table 5) with Table 6",
                "prestero": "REMUS 100, Prestero (2001b) coefficients (Table 5) with Table 6"}

HEADER = """\
# A vehicle for remus_jax (format "remus_jax.vehicle/2"), written by `remus-jax template`.
# Edit the numbers, then use it with `remus-jax analyse --vehicle FILE.toml` (or any
# command's --vehicle) or `remus_jax.load_vehicle("FILE.toml")`. Every key is required,
# except the three rudder keys in degrees; no other key is accepted (docs/usage.md,
# "Vehicle files (TOML)").
#
# Body axes: x forward, y to starboard, z down, from the centre of buoyancy; an axial
# position is negative aft of it. Coefficients are dimensional, as in the paper's tables.
# [rudder] is the rudder pair the vehicle has. With basis = "totals", [hydrodynamics]
# are totals of hull and rudders and [totals_rudder] is the rudder pair they contain;
# the hull's share is the totals minus that pair's share
#   Yuv_fin = -rho cl_alpha area, Yur_fin = Nuv_fin = -rho cl_alpha area arm,
#   Nur_fin = -rho cl_alpha area arm^2,
# and the vehicle is that hull with the [rudder] pair. So: edit [rudder] alone to move
# or resize the rudders on the same hull (the dynamics change as with --arm-scale,
# --area-scale); edit both to say the totals were measured with another rudder.
# With basis = "hull", [hydrodynamics] are the hull's share alone (no [totals_rudder]).
"""

#: The comment above each table.
TABLES = {
    "inertia": "mass, inertia and added masses (Table 6)",
    "geometry": "the hull's size",
    "hydrodynamics": "Eq. 10's coefficients (Tables 5 and 6); u, v, r relative to the water",
    "rudder": "the vehicle's rudder pair (Prestero 2001b); the last three keys are optional",
    "totals_rudder": 'basis = "totals" only: the rudder pair the [hydrodynamics] totals contain',
    "vertical": "the 6-DOF parts: roll and pitch inertia, added masses, weight and buoyancy, the vertical-plane "
                "and roll coefficients (docs/sixdof.md, \"Data\")",
    "planes": "the stern planes, a second fin pair (the keys of [rudder]; the last three optional)",
    "totals_planes": 'basis = "totals" only: the stern planes the [vertical] totals contain',
}

#: The comment after each key: its unit and its meaning. Keys of the top level under "".
KEYS = {
    "": {
        "format": "the file format; leave as it is",
        "name": "a description (optional)",
        "basis": '"totals": [hydrodynamics] include a rudder share (as the tables); "hull": they do not',
    },
    "inertia": {
        "m": "kg: the vehicle's mass",
        "Izz": "kg m^2: moment of inertia about the vertical axis",
        "a11": "kg: surge added mass, -X_udot (>= 0)",
        "a22": "kg: sway added mass, -Y_vdot (>= 0)",
        "a26": "kg m/rad: sway-yaw added mass, -Y_rdot (signed)",
        "a66": "kg m^2/rad: yaw added moment of inertia, -N_rdot (>= 0)",
        "xg": "m: the centre of gravity's axial position (relative to the centre of buoyancy)",
    },
    "geometry": {
        "length": "m: the hull length L (rates and diameters are made non-dimensional by it)",
        "tail": "m: the tail's axial position, in (-length, 0) (REMUS 100: the centre of buoyancy 0.611 m "
                "aft of the nose of a 1.33 m hull)",
    },
    "hydrodynamics": {
        "Xuu": "kg/m: surge drag, X = Xu|u| u|u| (< 0)",
        "Yvv": "kg/m: sway force Yv|v| v|v|",
        "Yrr": "kg m/rad^2: sway force Yr|r| r|r|",
        "Yuv": "kg/m: sway force Yuv u v",
        "Yur": "kg/rad: sway force Yur u r",
        "Nvv": "kg: yaw moment Nv|v| v|v|",
        "Nrr": "kg m^2/rad^2: yaw moment Nr|r| r|r|",
        "Nuv": "kg: yaw moment Nuv u v",
        "Nur": "kg m/rad: yaw moment Nur u r",
    },
    "rudder": {
        "rho": "kg/m^3: water density",
        "cl_alpha": "1/rad: the fins' lift-coefficient slope",
        "area": "m^2: fin planform area Sfin (>= 0)",
        "arm": "m: the fins' axial position xfin (negative: aft of the centre of buoyancy)",
        "max_deflection_deg": "deg: the largest rudder angle, in (0, 90)",
        "rate_limit_deg_s": "deg/s: the largest rudder rate (inf: no limit; used by the manoeuvres)",
        "stall_angle_deg": "deg: the fins' stall angle of attack (inf: no stall)",
    },
}
KEYS["totals_rudder"] = {k: KEYS["rudder"][k] for k in ("rho", "cl_alpha", "area", "arm")}
KEYS["vertical"] = {
    "Ixx": "kg m^2: moment of inertia about the longitudinal (roll) axis (> 0)",
    "Iyy": "kg m^2: moment of inertia about the transverse (pitch) axis (> 0)",
    "a33": "kg: heave added mass, -Z_wdot (>= 0)",
    "a44": "kg m^2/rad: roll added moment of inertia, -K_pdot (>= 0)",
    "a55": "kg m^2/rad: pitch added moment of inertia, -M_qdot (>= 0)",
    "a35": "kg m/rad: heave-pitch added mass, -Z_qdot = -M_wdot (signed)",
    "zg": "m: the centre of gravity below the centre of buoyancy (signed)",
    "W": "N: the weight (> 0)",
    "B": "N: the buoyancy (> 0; B = W: neutral)",
    "K_prop": "N m: the propeller's constant roll torque (signed)",
    "Zww": "kg/m: heave force Zw|w| w|w| (hydro-only)",
    "Zqq": "kg m/rad^2: heave force Zq|q| q|q|",
    "Zuw": "kg/m: heave force Zuw u w",
    "Zuq": "kg/rad: heave force Zuq u q",
    "Mww": "kg: pitch moment Mw|w| w|w|",
    "Mqq": "kg m^2/rad^2: pitch moment Mq|q| q|q|",
    "Muw": "kg: pitch moment Muw u w (hydro-only: the Munk moment is written out)",
    "Muq": "kg m/rad: pitch moment Muq u q",
    "Kpp": "kg m^2/rad^2: roll moment Kp|p| p|p|",
}
KEYS["planes"] = {k: v.replace("rudder", "stern-plane") for k, v in KEYS["rudder"].items()}
KEYS["totals_planes"] = {k: KEYS["planes"][k] for k in ("rho", "cl_alpha", "area", "arm")}

_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*) = ")


def add_parser(subparsers) -> None:
    p = _common.add_command(
        subparsers, "template", vehicle=dict(operating_point=False),
        help="write a preset as a vehicle TOML file to edit (units and meanings in comments)",
        description="Writes the vehicle of --preset (or --vehicle, with --area-scale and --arm-scale applied) "
        "as a vehicle TOML file, every key with a comment giving its unit and meaning; edit it and give it to "
        "any command as --vehicle FILE.toml. It reads back as the same vehicle. `remus-jax template --preset "
        "cfd` holds the vehicle of the repository's examples/remus100_cfd.toml. Without --out the text goes to stdout.",
    )
    g = p.add_argument_group("file")
    g.add_argument("--basis", choices=("totals", "hull"), default="totals",
                   help="totals: [hydrodynamics] as the paper's tables, hull and rudders together, with "
                   "[totals_rudder]; hull: the hull's share alone. Default totals.")
    g.add_argument("--name", default=None, metavar="TEXT",
                   help="the file's description. Default: the preset's (and the rudder factors), or the "
                   "--vehicle file's.")
    _common.add_six_dof_options(
        p, "6: the 6-DOF vehicle, with the [vertical], [planes] (and [totals_planes]) tables (docs/sixdof.md): "
        "the preset's, or a --vehicle file's, which must have them. Default 3 (a 6-DOF --vehicle file is "
        "written with its tables either way).")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="FILE.toml", help="write the file here (its folder must exist; an existing "
                   "file is replaced only with --force). Default: stdout.")
    o.add_argument("--force", action="store_true", help="replace an existing --out file")
    o.add_argument("--json", action="store_true", help="with --out: print one JSON object (the file, the vehicle, "
                   "the basis and the name)")
    p.set_defaults(run=run, needs_jax=needs_jax)


def annotate(text: str) -> str:
    """`Vehicle.to_toml`'s text with the header, a comment above each table and one after
    each key (aligned). A key without a comment in `KEYS` is refused (a field added to the
    format must be described here)."""
    lines, section = [HEADER.rstrip("\n"), ""], ""
    body = []
    for line in text.splitlines():
        m = re.fullmatch(r"\[(\w+)\]", line)
        if m:
            section = m[1]
            body.append((f"{line}", f"{TABLES[section]}"))
            continue
        k = _KEY.match(line)
        if k and not section:  # the top-level keys: the comment above (the name may be long)
            body += [(f"# {k[1]}: {KEYS[section][k[1]]}", None), (line, None)]
        elif k:
            body.append((line, KEYS[section][k[1]]))
        else:
            body.append((line, None))
    # Comments aligned within each table (and within the top-level keys).
    blocks, block = [], []
    for code, note in body:
        if not code:
            blocks.append(block)
            block = []
        block.append((code, note))
    blocks.append(block)
    for block in blocks:
        width = max((len(code) for code, note in block if note), default=0)
        lines += [code if note is None else f"{code:<{width}}  # {note}" for code, note in block]
    return "\n".join(lines) + "\n"


def default_name(args) -> str:
    if args.vehicle is not None:
        import tomllib
        from pathlib import Path

        try:
            name = tomllib.loads(Path(args.vehicle).read_text(encoding="utf-8")).get("name")
        except (OSError, ValueError):
            name = None
        base = name if isinstance(name, str) and name else f"from {args.vehicle}"
    else:
        base = PRESET_NAMES.get(args.preset or "cfd", args.preset or "cfd")
        if args.dof == 6:
            base += ", 6-DOF (docs/sixdof.md)" + (", neutral (B = W)" if args.neutral else "")
    if args.area_scale != 1.0 or args.arm_scale != 1.0:
        base += f", rudder area x{args.area_scale:g}, arm x{args.arm_scale:g}"
    return base


def needs_jax(args) -> bool:
    """Whether the file needs JAX: a preset as it is does not (its numbers are
    remus_jax._presets'); a vehicle file, or a preset with its rudder scaled, is built as
    every command builds it."""
    return args.vehicle is not None or args.area_scale != 1.0 or args.arm_scale != 1.0 or args.dof == 6


def run(args) -> int:
    from remus_jax import ParameterError
    from remus_jax._presets import check_preset
    from remus_jax._vehicle_file import VEHICLE_FORMAT, preset_toml

    _common.json_needs_out(args, "FILE.toml", "file")
    _common.refuse_six_dof_options(args, (("--neutral", "neutral"),))
    plain = not needs_jax(args)
    if plain:
        label = check_preset(args.preset or "cfd")
    else:
        _common.start_jax()
        vehicle, label = _common.vehicle(args)
        if args.dof == 6:
            vehicle = _common.vehicle6(args, vehicle)
    out_path = _common.output_file(args.out, force=args.force, suffix=".toml") if args.out else None
    name = default_name(args) if args.name is None else args.name
    if not name.isprintable():  # (a TOML basic string holds no line break or control character)
        raise ParameterError("--name", "must be one line of printable text", name)
    text = annotate(preset_toml(label, name=name, basis=args.basis) if plain
                    else vehicle.to_toml(name=name, basis=args.basis))
    if out_path is None:
        _common.emit(text.rstrip("\n"))
        return 0
    _common.write_file(out_path, [text])
    out = _common.identity(args, label)
    out.update(file=str(out_path), basis=args.basis, name=name, format=VEHICLE_FORMAT,
               rudder={"area_scale": args.area_scale, "arm_scale": args.arm_scale})
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit(f"wrote {out_path}: {name} (basis {args.basis}); edit it, then give it as --vehicle {out_path}")
    return 0
