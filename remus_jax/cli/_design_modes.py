"""`remus-jax design --pareto` (the trade-off front, `rj.design_front`) and `remus-jax
design --movable` (movable rudders, `rj.movable_rudder`): their options and runs, kept
apart from the plain design of `remus_jax.cli.design`, which hands over to `run` when
either flag is given. Public API only."""

from __future__ import annotations

import argparse
import math

from . import _common

#: What these modes write into --out.
OUTPUTS = ("front.png", "movable.png")

#: The exit status of `remus-jax design` when the design asked for is infeasible (no design
#: in the bounds meets the constraints): the closest one is still printed (and the JSON,
#: with `"feasible": false`, written). 2 is bad input; --pareto, a survey, exits 0.
INFEASIBLE = 1


def grid(text: str):
    """`A:B:N` (N evenly spaced values from A to B, N >= 1) or a comma-separated list."""
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise argparse.ArgumentTypeError(f"expected A:B:N or a comma-separated list (got {text!r})")
        a, b = _common.finite_float(parts[0]), _common.finite_float(parts[1])
        n = _common.at_least(1)(parts[2])
        if n > 1 and not a < b:
            raise argparse.ArgumentTypeError(f"A:B:N needs A < B (got {text!r})")
        return [a + (b - a) * i / (n - 1) for i in range(n)] if n > 1 else [a]
    return [_common.finite_float(x) for x in text.split(",")]


def add_options(d) -> None:
    """The options of both modes, in a group of their own (--max-turning-diameter and
    --rudder, which they share with the plain design, are in remus_jax.cli.design)."""
    g = d.add_argument_group("turning, the trade-off front and movable rudders")
    g.add_argument("--pareto", action="store_true",
                   help="the trade-off front: the least change for each margin of --margins (or each limit of "
                   "--max-turning-diameters at --margin), for the area alone, the arm alone and both; --out "
                   "writes front.png")
    g.add_argument("--margins", type=grid, default=None, metavar="A:B:N",
                   help="the margins of --pareto (A:B:N or a comma-separated list). Default 0:0.3:7")
    g.add_argument("--max-turning-diameters", type=grid, default=None, metavar="A:B:N",
                   help="sweep the turning-diameter limit instead, at --margin (body lengths)")
    g.add_argument("--movable", action="store_true",
                   help="movable rudders (the paper's Fig. 13): one area, a cruise arm stable with --margin and a "
                   "manoeuvring arm that turns within --max-turning-diameter, least total change; --out writes "
                   "movable.png (spiral curves and turning circles of both positions)")


def turning_rudder(args, vehicle=None):
    """--rudder in rad (None: full rudder), checked in degrees against `vehicle`'s
    maximum deflection where one is given."""
    if args.rudder is None:
        return None
    if vehicle is not None:
        from remus_jax import ParameterError

        limit = math.degrees(float(vehicle.rudder.max_deflection))
        if not 0 < args.rudder <= limit:
            raise ParameterError("--rudder", f"must be > 0 and at most the maximum deflection {limit:.4g} deg",
                                 args.rudder)
    return math.radians(args.rudder)


def objective(args, names=None, why=""):
    """--objective (one of `names`, default every name of `remus_jax.tables.OBJECTIVES`;
    `why` said where it is not) with --weights as the library's value, a measure of
    `remus_jax.objectives`."""
    import remus_jax as rj

    names = tuple(rj.tables.OBJECTIVES) if names is None else names
    if args.objective not in names:
        raise rj.ParameterError("objective", f"must be one of {', '.join(names)}{why}", args.objective)
    if args.objective == "weighted":
        if args.weights is None:
            raise rj.ParameterError("weights", 'required with objective="weighted": (w_area, w_arm)')
        try:
            return rj.objectives.Weighted(*args.weights)
        except rj.ParameterError as e:
            raise rj.ParameterError("weights", e.rule, args.weights) from None
    if args.weights is not None:
        raise rj.ParameterError("weights", 'only with objective="weighted"', args.weights)
    return rj.tables.OBJECTIVES[args.objective]()


def run(args, vehicle, label, thrust, outputs) -> int:
    """The run of --pareto or --movable (the library checks the values); `outputs` what
    `remus-jax design` writes into --out."""
    from remus_jax import ParameterError

    if args.pareto and args.movable:
        raise ParameterError("--pareto, --movable", "give one of the two")
    if args.robust != "none":
        raise ParameterError("--robust", "is for the plain design, not with --pareto or --movable")
    if args.movable:
        if args.margins is not None or args.max_turning_diameters is not None:
            raise ParameterError("--margins, --max-turning-diameters", "go with --pareto, not --movable")
    out_dir = _common.output_folder(args.out, "design", outputs) if args.out else None
    if args.movable:
        return _movable(args, vehicle, label, thrust, out_dir)
    return _front(args, vehicle, label, out_dir)


def _front(args, vehicle, label, out_dir) -> int:
    import numpy as np

    import remus_jax as rj

    if args.margins is not None and args.max_turning_diameters is not None:
        raise rj.ParameterError("--margins, --max-turning-diameters", "give one of the two grids")
    combined = objective(args, ("relative", "log", "weighted"),
                         " (the combined family's measure; the single-factor families are 'area' and 'arm')")
    common = dict(objective=combined, area_bounds=args.area_bounds,
                  arm_bounds=args.arm_bounds, max_boom=args.max_boom, turning_rudder=turning_rudder(args, vehicle))
    if args.max_turning_diameters is not None:
        if args.max_turning_diameter is not None:
            raise rj.ParameterError("--max-turning-diameter", "is swept by --max-turning-diameters here")
        what = f"{len(args.max_turning_diameters)} turning-diameter limits at margin {args.margin:g}"
        kw = dict(max_turning_diameters=args.max_turning_diameters, margin=args.margin)
    else:
        margins = args.margins if args.margins is not None else list(np.linspace(0.0, 0.3, 7))
        what = f"{len(margins)} margins"
        kw = dict(margins=margins, max_turning_diameter=args.max_turning_diameter)
    front = rj.design_front(vehicle, **kw, **common)  # validates the grid and the problem first
    _common.progress(f"the trade-off front over {what}: three families")
    nominal = rj.steady_turning_diameter(vehicle, turning_rudder(args))
    nominal_d = float(nominal.diameter_over_length) if bool(nominal.ok) else None
    nominal_m = float(rj.stability_margin(vehicle))
    out = _common.identity(args, label)
    out.update(mode="pareto", nominal={"turning_diameter": nominal_d, "margin": nominal_m}, front=front.to_dict())
    if out_dir is not None:
        from remus_jax import plotting

        fig = plotting.plot_design_front(front, nominal_diameter=nominal_d, nominal_margin=nominal_m)
        captions = {}
        out["figures"] = _common.save_figure(
            fig, out_dir / "front",
            f"The trade-off front over {what}: the straight-line stability margin against the steady turning "
            f"diameter (body lengths), one curve per family of designs (the area alone, the arm alone, both), each "
            f"design coloured by its change from the nominal rudder; the nominal rudder dotted.", captions)
        out["captions"] = captions
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit(_front_summary(out))
    return 0


def _front_summary(d: dict) -> str:
    def num(x, fmt=".4f"):
        return "-" if x is None else format(x, fmt)

    f = d["front"]
    lines = [f"vehicle     {d['vehicle']}",
             f"nominal     turning diameter {num(d['nominal']['turning_diameter'], '.3f')} L, "
             f"margin {d['nominal']['margin']:.4f}",
             f"front       the least change ({f['objective']}) for each {f['swept'].replace('_', ' ')}, "
             f"turning at {f['turning_rudder_deg']:.4g} deg",
             f"{'family':<10} {'margin':>8} {'D max':>7} {'area x':>8} {'arm x':>8} {'change':>8} {'diameter L':>10}"]
    for name, points in f["families"].items():
        for p in points:
            note = "" if p["feasible"] else "  infeasible"
            lines.append(f"{name:<10} {p['margin']:>8.4f} {num(p['max_turning_diameter'], '.3f'):>7} "
                         f"{p['area_scale']:>8.4f} {p['arm_scale']:>8.4f} {p['change']:>8.4f} "
                         f"{num(p['turning_diameter'], '.4f'):>10}{note}")
    lines += _common.figure_lines(d)
    return "\n".join(lines)


def _movable(args, vehicle, label, thrust, out_dir) -> int:
    import remus_jax as rj

    if args.objective != "relative" or args.weights is not None:
        raise rj.ParameterError("--objective", "movable rudders minimise the total relative change "
                              "(a-1)^2 + (kc-1)^2 + (km-1)^2; no other measure")
    if args.max_turning_diameter is None:
        raise rj.ParameterError("--max-turning-diameter", "required with --movable (the manoeuvring position's limit)")
    r = rj.movable_rudder(vehicle, args.margin, max_turning_diameter=args.max_turning_diameter,
                          turning_rudder=turning_rudder(args, vehicle), area_bounds=args.area_bounds,
                          arm_bounds=args.arm_bounds, max_boom=args.max_boom)
    out = _common.identity(args, label)
    out.update(mode="movable", movable=r.to_dict())
    if out_dir is not None:
        from remus_jax import plotting

        curves, circles = [], []
        for name, v in zip(("cruise", "manoeuvre"), r.vehicles(vehicle)):
            _common.progress(f"{name}: spiral curve and turning circle")
            curve = rj.spiral_curve(v, thrust)
            test = rj.turning_test(v, thrust, float(r.turning_rudder))
            curves.append(curve)
            # Twice the time to 180 deg: the whole circle (the rudder held beyond the test's end).
            t1 = 2.2 * test.time_180 if math.isfinite(test.time_180) else None
            circles.append((test, rj.manoeuvre_history(test, t1=t1)))
            out["movable"][name].update(spiral=curve.to_dict(), turning_circle=test.to_dict())
        captions = {}
        out["figures"] = _common.save_figure(
            plotting.plot_movable_rudder(r, curves, circles), out_dir / "movable",
            f"Movable rudders: the spiral curves and the turning circles (body lengths) of the cruise position (arm "
            f"x{float(r.cruise_arm_scale):.4f}) and the manoeuvring position (arm x{float(r.manoeuvre_arm_scale):.4f}), "
            f"area x{float(r.area_scale):.4f}, turning at {math.degrees(float(r.turning_rudder)):.4g} deg.",
            captions)
        out["captions"] = captions
    out["feasible"] = out["movable"]["feasible"]
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit(_movable_summary(out))
    if not out["feasible"]:
        _common.progress("infeasible: no movable rudder in the bounds was found that has the cruise margin and "
                         "the manoeuvring diameter; the design reported is the solver's last iterate: "
                         + "; ".join(_movable_violations(out["movable"])))
        return INFEASIBLE
    return 0


def _movable_violations(r: dict) -> list[str]:
    """What the movable design `r` (`MovableDesign.to_dict()`) misses, and by how much."""
    lines = []
    c, m = r["cruise"], r["manoeuvre"]
    if c["margin"] < r["margin"]:
        lines.append(f"cruise margin {c['margin']:.6g}, needs >= {r['margin']:g} "
                     f"({r['margin'] - c['margin']:.6g} short)")
    dmax = r["max_turning_diameter"]
    if m["turning_diameter"] is None:
        lines.append(f"manoeuvring turn not solved, needs a diameter <= {dmax:g} L")
    elif m["turning_diameter"] > dmax:
        lines.append(f"manoeuvring diameter {m['turning_diameter']:.4f} L, needs <= {dmax:g} L "
                     f"({m['turning_diameter'] - dmax:.4f} L over)")
    return lines or ["within both requirements to rounding, but not verified"]


def _movable_summary(d: dict) -> str:
    r = d["movable"]
    lines = [f"vehicle     {d['vehicle']}",
             f"movable     area x{r['area_scale']:.6f} ({r['area']:.6g} m^2), total change {r['change']:.6g}; "
             + (f"feasible, {'converged' if r['converged'] else 'not converged'} ({r['method']})" if r["feasible"] else
                f"INFEASIBLE: no design found in the bounds meets both requirements; the design reported is the "
                f"solver's last iterate ({r['method']})")]
    for name, need in (("cruise", f"margin >= {r['margin']:g}"),
                       ("manoeuvre", f"diameter <= {r['max_turning_diameter']:g} L")):
        m = r[name]
        diameter = "not solved" if m["turning_diameter"] is None else f"{m['turning_diameter']:.4f} L"
        lines.append(f"{name:<11} arm x{m['arm_scale']:.6f} ({m['arm']:.4g} m): margin {m['margin']:+.4f} "
                     f"({'stable' if m['straight_line_stable'] else 'unstable'}), turning diameter {diameter} "
                     f"at {r['turning_rudder_deg']:.4g} deg  [{need}]")
    if not r["feasible"]:
        lines.append(f"violated    {'; '.join(_movable_violations(r))}")
    lines += _common.figure_lines(d)
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# --plane vertical|both: the stern-plane design and the whole tail (6-DOF; docs/sixdof.md,
# "Stern-plane design")

#: The values of --plane: today's rudder design (the default), the stern planes, the whole tail.
PLANES = ("horizontal", "vertical", "both")

# The 6-DOF options (dest, flag) and the plain design's options each mode refuses (dest,
# flag, its default).
_PLANE_FLAGS = (("max_speed", "--max-speed"), ("min_speed", "--min-speed"), ("n_speeds", "--n-speeds"),
                ("neutral", "--neutral"), ("vertical_margin", "--vertical-margin"),
                ("separate_arms", "--separate-arms"))
_NOT_WITH_PLANES = (("pareto", "--pareto", False), ("movable", "--movable", False), ("robust", "--robust", "none"),
                    ("max_boom", "--max-boom", None), ("out", "--out", None), ("margins", "--margins", None),
                    ("max_turning_diameters", "--max-turning-diameters", None))
_NOT_WITH_VERTICAL = (("max_turning_diameter", "--max-turning-diameter", None), ("rudder", "--rudder", None),
                      ("vertical_margin", "--vertical-margin", None), ("separate_arms", "--separate-arms", False))


def add_plane_options(d) -> None:
    """The options of --plane vertical and --plane both."""
    g = d.add_argument_group("stern planes and the whole tail (6-DOF, docs/sixdof.md)")
    g.add_argument("--plane", choices=PLANES, default="horizontal",
                   help="horizontal: the rudder design above (default); vertical: the least change of the stern "
                   "planes' area and arm that gives the heave-pitch modes at the level trim a largest real part "
                   "<= -MARGIN (1/s) at every speed from --min-speed to --max-speed; both: the rudders and the "
                   "stern planes together, the rudders' margin --margin (as above), the planes' --vertical-margin, "
                   "optionally --max-turning-diameter (the preset's 6-DOF parts, or a vehicle file with [vertical] "
                   "and [planes])")
    g.add_argument("--max-speed", type=_common.positive_float, default=None, metavar="U",
                   help="with --plane vertical|both (required): the highest speed of the grid (m/s)")
    g.add_argument("--min-speed", type=_common.positive_float, default=None, metavar="U",
                   help="with --plane vertical|both: the lowest speed of the grid (m/s). Default 0.5")
    g.add_argument("--n-speeds", type=_common.at_least(1), default=None, metavar="N",
                   help="with --plane vertical|both: the grid's number of speeds (>= 1). Default 8")
    g.add_argument("--vertical-margin", type=_common.finite_float, default=None, metavar="M",
                   help="with --plane both: the stern planes' margin (1/s, >= 0). Default 0")
    g.add_argument("--separate-arms", action="store_true",
                   help="with --plane both: the rudders and the stern planes each get their own arm scale "
                   "(default: one arm scale for both pairs, as REMUS's cruciform tail)")
    g.add_argument("--neutral", action="store_true", help="with --plane vertical|both: neutral buoyancy, B = W")


def check_plane_flags(args) -> None:
    """The combinations of --plane with the other options, checked before JAX starts:
    a ParameterError naming the flag."""
    from remus_jax._errors import ParameterError

    if args.plane == "horizontal":
        for dest, flag in _PLANE_FLAGS:
            if getattr(args, dest) not in (None, False):
                raise ParameterError(flag, "is a --plane vertical|both option: give --plane with it")
        return
    refused = _NOT_WITH_PLANES + (_NOT_WITH_VERTICAL if args.plane == "vertical" else ())
    for dest, flag, default in refused:
        if getattr(args, dest) != default:
            raise ParameterError(flag, f"is not an option of --plane {args.plane}")
    if args.max_speed is None:
        raise ParameterError("--max-speed", f"required with --plane {args.plane} (m/s)")
    if args.plane == "both" and args.objective != "relative":
        raise ParameterError("--objective", "the whole tail minimises the relative change of every scale; "
                             "no other measure", args.objective)


def _vehicle6(args, vehicle):
    """The 6-DOF vehicle: the preset's 6-DOF version, or the file's, which must have
    [vertical] and [planes]; with --neutral, B = W."""
    import equinox as eqx

    import remus_jax as rj

    if args.vehicle is None:
        return rj.preset(args.preset or "cfd", dof=6, neutral=args.neutral)
    for part in ("vertical", "planes"):
        if getattr(vehicle, part) is None:
            raise rj.ParameterError("--vehicle", f"{args.vehicle}: --plane {args.plane} needs the [{part}] table "
                                    "(a 3-DOF vehicle file has none)")
    return eqx.tree_at(lambda x: x.vertical.B, vehicle, vehicle.vertical.W) if args.neutral else vehicle


def run_plane(args, vehicle, label) -> int:
    """--plane vertical (`rj.sixdof.optimise_planes`) or --plane both (`rj.sixdof.optimise_tail`)."""
    from remus_jax import sixdof

    v = _vehicle6(args, vehicle)
    grid = dict(max_speed=args.max_speed, min_speed=0.5 if args.min_speed is None else args.min_speed,
                n_speeds=8 if args.n_speeds is None else args.n_speeds)
    out = _common.identity(args, label)
    if args.plane == "vertical":
        r = sixdof.optimise_planes(v, args.margin, objective=objective(args), area_bounds=args.area_bounds,
                                   arm_bounds=args.arm_bounds, **grid)
        d = r.to_dict()
        out.update(plane="vertical", margin=args.margin, objective=args.objective, **grid, planes=d)
    else:
        vm = 0.0 if args.vertical_margin is None else args.vertical_margin
        r = sixdof.optimise_tail(v, args.margin, vm, shared_arm=not args.separate_arms,
                                 max_turning_diameter=args.max_turning_diameter,
                                 turning_rudder=turning_rudder(args, v), area_bounds=args.area_bounds,
                                 arm_bounds=args.arm_bounds, **grid)
        d = r.to_dict()
        out.update(plane="both", margin=args.margin, vertical_margin=vm, shared_arm=not args.separate_arms, **grid,
                   max_turning_diameter=args.max_turning_diameter, tail=d)
    out["feasible"] = bool(d["feasible"])
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit(_plane_summary(out))
    if d["status"] != "success":
        untrimmed = _untrimmed(v, d["speeds"]) if any(m is None or m != m for m in d["max_real"]) else []
        if untrimmed:
            trimmed = [U for U in d["speeds"] if U not in untrimmed]
            higher = f" (--min-speed {min(trimmed):g})" if trimmed and max(untrimmed) < min(trimmed) else ""
            why = (f"no level trim at {', '.join(f'{U:g}' for U in untrimmed)} m/s with the vehicle's stern planes (they "
                   f"cannot hold the buoyancy there); try --neutral (B = W) or a higher --min-speed{higher}")
        elif d["status"] == "infeasible":
            why = (f"the largest margin within the bounds is {d['max_margin']:.6g} 1/s (the max-margin solve); "
                   f"the design reported is its {'planes' if args.plane == 'vertical' else 'tail'}")
        else:
            why = "no design was verified (the solver did not converge)"
        _common.progress(f"{d['status']}: {why} (margin achieved {d['margin_achieved']:.6g} 1/s, needs >= "
                         f"{d['margin']:g})")
        return INFEASIBLE
    return 0


def _untrimmed(v, speeds) -> list:
    """The speeds of the design's grid at which the 6-DOF vehicle `v`, as given, has no
    level trim (`sixdof.trim` refuses it, naming vertical.B)."""
    import remus_jax as rj
    from remus_jax import sixdof

    out = []
    for U in speeds:
        try:
            sixdof.trim(v, U)
        except rj.ParameterError as e:
            if e.field != "vertical.B":
                raise
            out.append(U)
    return out


def _plane_summary(d: dict) -> str:
    grid = f"{d['n_speeds']} speeds from {d['min_speed']:g} to {d['max_speed']:g} m/s"
    if d["plane"] == "vertical":
        p = d["planes"]
        lines = [f"vehicle     {d['vehicle']}",
                 f"planes      area x{p['area_scale']:.6f} ({p['area']:.6g} m^2), arm x{p['arm_scale']:.6f} "
                 f"({p['arm']:.6g} m); objective {d['objective']} {p['objective']:.6g}"]
        margin = p["margin_achieved"]
    else:
        t = d["tail"]
        lines = [f"vehicle     {d['vehicle']}",
                 f"rudders     area x{t['rudder_area_scale']:.6f}, arm x{t['rudder_arm_scale']:.6f}; "
                 f"margin achieved {t['horizontal_margin_achieved']:.6g} (needs >= {d['margin']:g})",
                 f"planes      area x{t['plane_area_scale']:.6f}, arm x{t['plane_arm_scale']:.6f}"
                 + (" (one arm for both pairs)" if d["shared_arm"] else ""),
                 f"            objective {t['objective']:.6g}; steady turning diameter "
                 + ("not solved" if t["turning_diameter"] is None else f"{t['turning_diameter']:.4f} L")]
        p, margin = t, t["margin_achieved"]
    lines.append(f"heave-pitch largest real part <= {-margin:.6g} 1/s over {grid} (needs <= {-p['margin']:g}); "
                 f"{p['status']} (SQP, {p['iterations']} iterations)")
    return "\n".join(lines)
