"""`remus-jax current-example`: a small example current field written as a CF dataset
(NetCDF or Zarr), made by sampling one of the package's analytic currents (a tide, a
vortex, a shear) on a grid (docs/currents.md, "Example fields").

The dataset is `remus_jax._flows_io.example_dataset`'s; it reads back with
`GriddedCurrent.from_dataset(xarray.open_dataset(FILE))`. A `.nc` file is NetCDF3 (xarray's
scipy engine: scipy comes with JAX), a `.zarr` store Zarr v3.
"""

from __future__ import annotations

import argparse
import os
import shutil
import warnings
from pathlib import Path

from . import _common

#: The kinds of field (remus_jax._flows_io.EXAMPLE_KINDS, repeated here: the parser imports
#: nothing but the standard library; a test checks the two agree).
KINDS = ("tidal", "vortex", "shear")
#: The formats, by the --out file's extension.
FORMATS = {".nc": "netcdf", ".zarr": "zarr"}
#: --origin's default with --lonlat: Woods Hole, Massachusetts (degrees north, east).
DEFAULT_ORIGIN = (41.524, -70.671)
#: The flags of one kind only: flag -> (attribute, kind).
KIND_FLAGS = {"--shear": ("shear", "shear"), "--core": ("core", "vortex"),
              "--duration": ("duration", "tidal"), "--time-step": ("time_step", "tidal")}


def field_file(text: str) -> str:
    """--out's domain: a name ending in .nc or .zarr (before JAX starts)."""
    if Path(text).suffix.lower() not in FORMATS:
        raise argparse.ArgumentTypeError(f"must end in .nc (NetCDF) or .zarr (a Zarr store) (got {text!r})")
    return text


def add_parser(subparsers) -> None:
    p = _common.add_command(
        subparsers, "current-example",
        help="write a small example current field (tide, vortex or shear) as NetCDF or Zarr",
        description="Samples one of the package's analytic currents on a square grid centred on the origin and "
        "writes it as a CF dataset: u (eastward) and v (northward) in m s-1 on x, y in m (or lon, lat in degrees "
        "with --lonlat), the tide also on a time axis. Read it back with "
        "remus_jax.currents.GriddedCurrent.from_dataset(xarray.open_dataset(FILE)) (a .zarr store: "
        "xarray.open_zarr). docs/currents.md, \"Example fields\".",
    )
    f = p.add_argument_group("field")
    f.add_argument("--kind", type=_common.one_of(KINDS), required=True, metavar="KIND",
                   help="tidal: an M2 tide, uniform in space, its ellipse's minor axis a quarter of the major; "
                   "vortex: a Lamb-Oseen vortex at the centre, turning clockwise seen from above; shear: a current "
                   "of one direction whose speed grows linearly to the right of the flow")
    f.add_argument("--speed", type=_common.positive_float, default=0.3, metavar="UC",
                   help="m/s, > 0: the tide's semi-major axis, the vortex's peak speed, the shear's speed at the "
                   "centre. Default 0.3.")
    f.add_argument("--direction", type=_common.finite_float, default=0.0, metavar="DEG",
                   help="degrees from north towards east that the water flows towards (the tide's major axis, "
                   "the shear's flow). Default 0.")
    f.add_argument("--shear", type=_common.finite_float, default=None, metavar="S",
                   help="--kind shear: 1/s, the speed's growth per metre to the right of the flow. Default 1e-4 "
                   "(0.1 to 0.5 m/s across the default 4 km).")
    f.add_argument("--core", type=_common.positive_float, default=None, metavar="M",
                   help="--kind vortex: the core radius r_c (m, > 0); the peak speed is at 1.12 r_c. Default 400.")
    f.add_argument("--duration", type=_common.positive_float, default=None, metavar="H",
                   help="--kind tidal: the time axis's length (h, > 0). Default 12.5 (one M2 period, 12.42 h).")
    f.add_argument("--time-step", type=_common.positive_float, default=None, metavar="MIN",
                   help="--kind tidal: the largest spacing of the time nodes (min, > 0). Default 15.")
    g = p.add_argument_group("grid")
    g.add_argument("--extent", type=_common.positive_float, default=4000.0, metavar="M",
                   help="the side of the square grid (m, > 0), centred on the origin. Default 4000.")
    g.add_argument("--nodes", type=_common.at_least(2), default=None, metavar="N",
                   help="nodes along each side (>= 2). Default 101 (40 m apart), the tide 11 (it is uniform in "
                   "space, so any grid holds it exactly).")
    g.add_argument("--lonlat", action="store_true",
                   help="write lon and lat (degrees_east, degrees_north) about --origin instead of x and y (m)")
    g.add_argument("--origin", type=_common.pair, default=None, metavar="LAT,LON",
                   help=f"with --lonlat: the grid's centre (degrees). Default {DEFAULT_ORIGIN[0]},{DEFAULT_ORIGIN[1]} "
                   "(Woods Hole).")
    o = p.add_argument_group("output")
    o.add_argument("--out", type=field_file, required=True, metavar="FIELD.nc",
                   help="the file to write: FIELD.nc (NetCDF3) or FIELD.zarr (a Zarr v3 store); its folder must "
                   "exist, and an existing one is replaced only with --force")
    o.add_argument("--force", action="store_true", help="replace an existing --out file (or Zarr store)")
    o.add_argument("--json", action="store_true",
                   help="print one JSON object (the file, its format, size and dimensions, the field's parameters)")
    p.set_defaults(run=run)


def check_options(args) -> None:
    """The rules between the flags (a ParameterError naming the flag)."""
    from remus_jax import ParameterError

    for flag, (name, kind) in KIND_FLAGS.items():
        if getattr(args, name) is not None and args.kind != kind:
            raise ParameterError(flag, f"is for --kind {kind} only (got --kind {args.kind})")
    if args.origin is not None and not args.lonlat:
        raise ParameterError("--origin", "needs --lonlat (without it the grid is in x, y metres)")


def output_path(args) -> Path:
    """--out checked before any computation: a .nc file as every command's output file; a
    .zarr store likewise, and with --force replaced only if it is a Zarr store."""
    from remus_jax import ParameterError

    p = Path(args.out)
    if FORMATS[p.suffix.lower()] == "netcdf":
        return _common.output_file(p, force=args.force, suffix=".nc")
    if not p.parent.is_dir():
        raise ParameterError("--out", f"the folder {str(p.parent)!r} does not exist")
    if p.exists():
        if not args.force:
            raise ParameterError("--out", f"{str(p)!r} exists: give --force to replace it, or another name")
        if not (p.is_dir() and ((p / "zarr.json").is_file() or (p / ".zgroup").is_file())):
            raise ParameterError("--out", f"{str(p)!r} is not a Zarr store: it is not replaced, even with --force")
    return p


def write(ds, path: Path) -> None:
    """`ds` written to `path` through a hidden temporary file (or store) beside it, moved
    into place at the end: an interrupted write leaves no half file."""
    from remus_jax import ParameterError

    tmp = path.parent / f".{path.name}.remus-jax-{os.getpid()}.tmp"
    old = path.parent / f".{path.name}.remus-jax-{os.getpid()}.old"
    try:
        if FORMATS[path.suffix.lower()] == "netcdf":
            ds.to_netcdf(tmp, engine="scipy", format="NETCDF3_64BIT")
            os.replace(tmp, path)
            return
        with warnings.catch_warnings():  # (zarr's note that Zarr v3 has no consolidated metadata in its spec yet)
            warnings.filterwarnings("ignore", message="Consolidated metadata is currently not part")
            ds.to_zarr(tmp, mode="w", consolidated=True)  # so that a plain xarray.open_zarr reads it at once
        if path.exists():
            path.rename(old)
        tmp.rename(path)
    except OSError as e:
        raise ParameterError("--out", f"cannot write {str(path)!r}: {e.strerror or e}") from None
    finally:
        for leftover in (tmp, old):
            if leftover.is_dir():
                shutil.rmtree(leftover)
            elif leftover.exists():
                leftover.unlink()


def size_of(path: Path) -> int:
    """The bytes of a file, or of every file in a store."""
    if path.is_dir():
        return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return path.stat().st_size


def run(args) -> int:
    import math

    check_options(args)
    path = output_path(args)
    _common.start_jax()
    from remus_jax._flows_io import example_dataset

    origin = (args.origin or DEFAULT_ORIGIN) if args.lonlat else None
    kw = {"shear": args.shear, "core": args.core,
          "duration": None if args.duration is None else args.duration * 3600.0,
          "time_step": None if args.time_step is None else args.time_step * 60.0}
    ds = example_dataset(args.kind, extent=args.extent, nodes=args.nodes, speed=args.speed,
                         direction=math.radians(args.direction), origin=origin,
                         **{k: v for k, v in kw.items() if v is not None})
    write(ds, path)
    fmt = FORMATS[path.suffix.lower()]
    params = {k[len("example_"):]: v for k, v in ds.attrs.items() if k.startswith("example_")}
    dims = {str(d): int(n) for d, n in ds.sizes.items()}
    size = size_of(path)
    opener = "xarray.open_zarr" if fmt == "zarr" else "xarray.open_dataset"
    out = {"file": str(path), "format": fmt, "bytes": size, "kind": args.kind, "current": params,
           "coordinates": "lon/lat" if args.lonlat else "x/y", "origin": None if origin is None else list(origin),
           "dims": dims, "variables": sorted(map(str, ds.data_vars)), "description": ds.attrs["comment"],
           "read_with": f"remus_jax.currents.GriddedCurrent.from_dataset({opener}({str(path)!r}))"}
    if args.json:
        _common.emit_json(out)
        return 0
    n = params["nodes"]
    times = f", {dims['time']} times" if "time" in dims else ""
    _common.emit(f"wrote {path} ({'NetCDF3' if fmt == 'netcdf' else 'Zarr'}, {size / 1000:.0f} kB): "
                 f"{ds.attrs['comment']}; {n} x {n} nodes over {args.extent / 1000:g} x {args.extent / 1000:g} km"
                 f"{times}; read it with {out['read_with']}")
    return 0
