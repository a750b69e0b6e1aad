"""The `remus-jax` command. Thin: it parses, validates, calls the public API and prints.

Errors in the input end the command with exit status 2 and one line on stderr
(`remus-jax: error: ...`), never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

_EPILOG = "Float64 is enabled for every computation. Exit status: 0 success, 2 invalid input."


def _finite_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be finite: {text!r}")
    return x


def _add_vehicle_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("vehicle")
    src = g.add_mutually_exclusive_group()
    src.add_argument(
        "--preset",
        choices=("cfd", "prestero"),
        default=None,
        help="built-in REMUS 100 coefficients: 'cfd' (Li & Su CFD, Table 5) or 'prestero' "
        "(Prestero 2001b); both with Table 6 (a22 = 35.5 kg). Default: cfd.",
    )
    src.add_argument("--vehicle", metavar="FILE.toml", help="a vehicle TOML file (format: docs/usage.md)")
    g.add_argument(
        "--area-scale",
        type=_finite_float,
        default=1.0,
        metavar="K",
        help="multiply the rudder planform area Sfin by K (hull share kept). Default 1.",
    )
    g.add_argument(
        "--arm-scale",
        type=_finite_float,
        default=1.0,
        metavar="K",
        help="multiply the rudder arm xfin by K (the paper's kappa). Default 1.",
    )
    op = p.add_argument_group("operating point")
    prop = op.add_mutually_exclusive_group()
    prop.add_argument(
        "--speed",
        type=_finite_float,
        default=None,
        metavar="U0",
        help="straight-running surge speed U0 (m/s, > 0); sets T = -Xu|u| U0^2. Default 1.5.",
    )
    prop.add_argument("--thrust", type=_finite_float, default=None, metavar="T", help="propeller thrust T (N, > 0)")
    op.add_argument(
        "--current-speed",
        type=_finite_float,
        default=0.0,
        metavar="UC",
        help="speed of a steady uniform current (m/s, >= 0). Default 0 (calm water).",
    )
    op.add_argument(
        "--current-direction",
        type=_finite_float,
        default=0.0,
        metavar="DEG",
        help="direction the current flows towards, degrees from the earth x axis. Default 0.",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="remus-jax",
        description="Differentiable dynamics of the REMUS 100 AUV in ocean current (Li & Su, ISOPE 2015).",
        epilog=_EPILOG,
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"remus-jax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    a = sub.add_parser(
        "analyse",
        help="equilibria and straight-line stability of a vehicle (Eq. 13-17)",
        description="Straight-running equilibrium x0, its Jacobian eigenvalues (Eq. 14), the criteria "
        "of Eq. 15, every equilibrium of the horizontal-plane system found by Newton's method from "
        "many starting points, and the steady turning circles (Eq. 17).",
        epilog=_EPILOG,
    )
    _add_vehicle_args(a)
    a.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    a.set_defaults(func=_cmd_analyse)
    return parser


def _resolve_vehicle(args):
    from .vehicle import preset, scale_rudder
    from .vehicle_file import load_vehicle

    if args.vehicle is not None:
        vehicle, label = load_vehicle(args.vehicle), args.vehicle
    else:
        label = args.preset or "cfd"
        vehicle = preset(label)
    if args.area_scale != 1.0 or args.arm_scale != 1.0:
        vehicle = scale_rudder(vehicle, area_scale=args.area_scale, arm_scale=args.arm_scale)
    return vehicle, label


def _resolve_thrust(args, vehicle):
    from .stability import thrust_for_speed
    from .vehicle import DEFAULT_SPEED

    if args.thrust is not None:
        if args.thrust <= 0:
            from ._errors import ParameterError

            raise ParameterError("--thrust", "must be > 0", args.thrust)
        return args.thrust
    speed = DEFAULT_SPEED if args.speed is None else args.speed
    if speed <= 0:
        from ._errors import ParameterError

        raise ParameterError("--speed", "must be > 0", speed)
    return float(thrust_for_speed(vehicle, speed))


def _resolve_current(args):
    from ._errors import ParameterError
    from .dynamics import Current

    if args.current_speed < 0:
        raise ParameterError("--current-speed", "must be >= 0", args.current_speed)
    if args.current_speed == 0:
        return None
    return Current.from_degrees(args.current_speed, args.current_direction)


def _cmd_analyse(args) -> int:
    from .analysis import analyse

    vehicle, label = _resolve_vehicle(args)
    thrust = _resolve_thrust(args, vehicle)
    current = _resolve_current(args)
    result = analyse(vehicle, thrust, current=current)
    out = {"preset": label if args.vehicle is None else None, "vehicle": label}
    out["rudder"] = {"area_scale": args.area_scale, "arm_scale": args.arm_scale}
    out.update(result.to_dict())
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(_format_analysis(out))
    return 0


def _c(z) -> str:
    re, im = z
    return f"{re:+.6f}" if im == 0 else f"{re:+.6f}{im:+.6f}j"


def _format_analysis(d: dict) -> str:
    lines = [
        f"vehicle              {d['vehicle']}  (rudder area x{d['rudder']['area_scale']:g}, arm x{d['rudder']['arm_scale']:g})",
        f"U0                   {d['U0']:.6f} m/s",
        f"thrust T             {d['thrust']:.6f} N",
        f"x0 eigenvalues       {', '.join(_c(z) for z in d['x0_eigenvalues'])}  (1/s)",
        f"G + J                {d['criteria']['G_plus_J']:+.6e}  (stable needs < 0)",
        f"G J - H I            {d['criteria']['GJ_minus_HI']:+.6e}  (stable needs > 0)",
        f"straight-line stable {'yes' if d['straight_line_stable'] else 'no'}",
        "",
        f"{'u (m/s)':>10} {'v (m/s)':>10} {'r (rad/s)':>10}  {'kind':<14} {'radius (m)':>10} {'period (s)':>10}  eigenvalues (1/s)",
    ]
    for e in d["equilibria"]:
        tc = e["turning_circle"]
        rad = f"{tc['radius']:10.4f}" if tc else f"{'-':>10}"
        per = f"{tc['period']:10.4f}" if tc else f"{'-':>10}"
        lines.append(
            f"{e['u']:10.6f} {e['v']:+10.6f} {e['r']:+10.6f}  {e['kind']:<14} {rad} {per}  "
            + ", ".join(_c(z) for z in e["eigenvalues"])
        )
    if d["turning_radius"] is not None:
        lines += ["", f"stable turning circles: radius {d['turning_radius']:.4f} m (to port and to starboard)"]
    cur = d.get("current")
    if cur:
        lines.append(f"current {cur['speed']:g} m/s towards {cur['direction_deg']:g} deg:")
        for drift in cur["drift_per_turn"]:
            lines.append(f"  a turning circle drifts {drift:.4f} m per turn")
        if "straight_run_at_heading_0" in cur:
            s = cur["straight_run_at_heading_0"]
            lines.append(
                f"  straight run at heading 0: ground speed {s['ground_speed']:.4f} m/s, crab angle {s['crab_angle_deg']:+.4f} deg"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    from ._errors import ParameterError, VehicleFileError

    try:
        return args.func(args)
    except (ParameterError, VehicleFileError) as e:
        print(f"remus-jax: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("remus-jax: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
