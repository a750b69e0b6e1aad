"""`remus-jax design`: the critical rudder scales, the minimal rudder change, robust
designs and Fig. 14, from `rj.critical_scale`, `rj.optimise_rudder` (also with
`robust=True`) and `rj.bifurcation_diagram`."""

from __future__ import annotations

from . import _common, _design_modes

#: What `--out` receives (a folder holding only these is a previous output, reused).
OUTPUTS = ("fig14_arm.png", "fig14_area.png", "stability_map.png") + _design_modes.OUTPUTS

#: The library's names of fields that a flag of a different name sets (`remus_jax.cli._as_flag`
#: names the flag in a ParameterError): `rj.perturbed_vehicles(..., n, percent)` and the
#: design functions' `turning_rudder`.
def _percent(text: str) -> float:
    """--perturbation's own domain, checked as the command line is read (with or without --robust)."""
    import argparse

    x = _common.finite_float(text)
    if not 0 <= x < 100:
        raise argparse.ArgumentTypeError(f"must be in [0, 100) (got {x!r})")
    return x


FIELD_FLAGS = {"percent": "--perturbation", "n": "--samples", "turning_rudder": "--rudder"}

#: The names of --objective: those of `remus_jax.tables.OBJECTIVES` (tests/test_cli.py checks
#: they agree), written here so that a wrong name is refused before JAX starts.
OBJECTIVE_NAMES = ("relative", "log", "area", "arm", "weighted")


def add_parser(subparsers) -> None:
    d = _common.add_command(
        subparsers, "design", vehicle=dict(rudder_scaling=False, current=False),
        help="minimal rudder change for straight-line stability; Fig. 14",
        description="The critical rudder arm and area scales (where G J - H I = 0, the pitchfork "
        "of Fig. 14), and the smallest change of rudder area and arm together that makes the "
        "straight-running equilibrium stable with a margin: -max Re(lambda) L / U0 >= MARGIN for the "
        "sway-yaw eigenvalues (L the hull length). Solved by Newton's method (optimistix) on the "
        "KKT conditions, verified, with an augmented Lagrangian (optax L-BFGS) where a Newton design "
        "cannot be verified; the margin of the returned design is recomputed from its eigenvalues. With "
        "--max-turning-diameter the design must also turn within that steady diameter (body lengths) at "
        "--rudder (default full rudder); the diameter is recomputed and reported with the active constraints.",
    )
    g = d.add_argument_group("design problem")
    g.add_argument("--margin", type=_common.finite_float, default=0.0, metavar="M",
                   help="required non-dimensional margin (>= 0; 0 is the stability boundary). Default 0.")
    g.add_argument("--objective", type=_common.one_of(OBJECTIVE_NAMES), default="relative", metavar="NAME",
                   help="measure of change of the factors a (area), k (arm): relative (a-1)^2+(k-1)^2 "
                   "(default); log log(a)^2+log(k)^2; area (a-1)^2 with k=1; arm (k-1)^2 with a=1; "
                   "weighted wa(a-1)^2+wk(k-1)^2 with --weights")
    g.add_argument("--weights", type=_common.pair, default=None, metavar="WA,WK",
                   help="weights for --objective weighted")
    g.add_argument("--area-bounds", type=_common.pair, default=(0.25, 4.0), metavar="LO,HI",
                   help="bounds on the area scale (0 < LO < HI). Default 0.25,4")
    g.add_argument("--max-boom", type=float, default=None, metavar="M",
                   help="bound the rudder arm by geometry: the rudders at most M metres aft of the hull's tail "
                   "(0: no extension). Default: no geometric bound")
    g.add_argument("--arm-bounds", type=_common.pair, default=(0.25, 4.0), metavar="LO,HI",
                   help="bounds on the arm scale (0 < LO < HI). Default 0.25,4")
    g.add_argument("--max-turning-diameter", type=_common.positive_float, default=None, metavar="D_OVER_L",
                   help="also require the steady turning diameter at --rudder to be at most D_OVER_L body "
                   "lengths (> 0). Default: no turning constraint (the design's diameter is still reported)")
    g.add_argument("--rudder", type=_common.positive_float, default=None, metavar="DEG",
                   help="the rudder angle of that steady turn (deg, > 0, at most the rudder's maximum "
                   "deflection). Default: the maximum deflection (full rudder)")
    r = d.add_argument_group("robust design")
    r.add_argument("--robust", choices=("none", "presets", "random"), default="none",
                   help="also find one design stable with the margin for every vehicle of a batch: "
                   "'presets' (every built-in preset) or 'random' (--samples perturbations of the vehicle's "
                   "hydrodynamic coefficients within +-PCT percent). Default none.")
    r.add_argument("--samples", type=_common.at_least(1), default=1000, metavar="N",
                   help="vehicles for --robust random (>= 1). Default 1000.")
    r.add_argument("--perturbation", type=_percent, default=10.0, metavar="PCT",
                   help="half-width in percent (0 <= PCT < 100) of the uniform perturbations for --robust "
                   "random. Default 10.")
    r.add_argument("--seed", type=_common.integer, default=0, help="PRNG seed for --robust random. Default 0.")
    _design_modes.add_options(d)  # --pareto, --margins, --max-turning-diameters, --movable
    _design_modes.add_plane_options(d)  # --plane vertical|both and its speeds
    o = d.add_argument_group("output")
    o.add_argument("--sweep-points", type=_common.at_least(2), default=400, metavar="N",
                   help="about N points per branch of each Fig. 14 diagram when --out is given (the continuation's "
                   "largest step is 2.5/(N-1)) (>= 2). Default 400.")
    o.add_argument("--out", metavar="DIR", help="write " + ", ".join(OUTPUTS) + " here (a new or empty folder, "
                   "or a previous output of remus-jax design)")
    o.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    d.set_defaults(run=run)


def run(args) -> int:
    import math

    import numpy as np

    import remus_jax as rj

    _design_modes.check_plane_flags(args)  # before JAX starts
    _common.start_jax()
    vehicle, label = _common.vehicle(args)
    if args.plane != "horizontal":
        return _design_modes.run_plane(args, vehicle, label)
    # The thrust matters only to the figures and the other modes (the design's eigenvalues do not
    # depend on it): computed, and a --speed or --thrust checked, where given or needed; no model
    # is compiled for it otherwise.
    given = args.speed is not None or args.thrust is not None
    thrust = _common.thrust(args, vehicle) if given or args.pareto or args.movable or args.out else None
    if args.pareto or args.movable:
        return _design_modes.run(args, vehicle, label, thrust, OUTPUTS)
    max_dr = float(vehicle.rudder.max_deflection)
    turning_rudder = _design_modes.turning_rudder(args, vehicle)  # rad; None: full rudder
    kwargs = dict(objective=_design_modes.objective(args), area_bounds=args.area_bounds,
                  arm_bounds=args.arm_bounds, max_boom=args.max_boom, max_turning_diameter=args.max_turning_diameter,
                  turning_rudder=turning_rudder)
    # The robust batch first: the library checks --samples and --perturbation before any optimisation.
    batch = None
    if args.robust == "presets":
        batch, what = rj.stack_vehicles([rj.preset(n) for n in rj.tables.PRESETS]), "presets " + " and ".join(rj.tables.PRESETS)
    elif args.robust == "random":
        batch = rj.perturbed_vehicles(vehicle, _common.prng_key(args.seed), args.samples, args.perturbation)
        what = f"{args.samples} perturbations of +-{args.perturbation:g}% (seed {args.seed})"
    out_dir = _common.output_folder(args.out, "design", OUTPUTS) if args.out else None

    result = rj.optimise_rudder(vehicle, args.margin, **kwargs)  # validates the design problem first
    _common.progress("critical scales")
    out = _common.identity(args, label)
    out.update(margin=args.margin, objective=kwargs["objective"].name, max_turning_diameter=args.max_turning_diameter,
               turning_rudder_deg=math.degrees(max_dr if turning_rudder is None else turning_rudder),
               critical_arm_scale=rj.critical_scale(vehicle, "arm"),
               critical_area_scale=rj.critical_scale(vehicle, "area"),
               optimum=result.to_dict())
    if batch is not None:
        _common.progress(f"robust design over {what}")
        robust = rj.optimise_rudder(batch, args.margin, robust=True, **kwargs)
        each = rj.optimise_rudder(batch, args.margin, **kwargs)
        out["robust"] = {
            "vehicles": what,
            "n": int(np.shape(batch.hull.m)[0]),
            "design": robust.to_dict(),
            "per_vehicle": {
                "feasible_fraction": float(np.mean(np.asarray(each.feasible))),
                "area_scale": _spread(each.area_scale),
                "arm_scale": _spread(each.arm_scale),
            },
        }
    if out_dir is not None:
        from remus_jax import plotting

        figures, captions = [], {}
        for which in ("arm", "area"):
            _common.progress(f"continuing the equilibria along the {which} factor")
            n = args.sweep_points
            diagram = rj.bifurcation_diagram(vehicle, thrust, which, (0.5, 3.0), ds_max=min(1.0, 2.5 / (n - 1)),
                                             max_points=4 * n)
            critical = out[f"critical_{which}_scale"]
            figures += _common.save_figure(
                plotting.plot_bifurcation(diagram), out_dir / f"fig14_{which}",
                f"Fig. 14, the rudder {which} scale: the forward equilibria (u, v, r) by continuation from 0.5 to 3 "
                f"(stable blue, unstable red); "
                + ("no critical scale in that range." if critical is None else
                   f"the turning circles merge into x0 at the critical scale {critical:.4f} (G J - H I = 0), "
                   "the pitchfork."), captions)
        _common.progress("stability map")
        a = np.linspace(*args.area_bounds, 161)
        k = np.linspace(*args.arm_bounds, 161)
        grid = rj.stability_map(vehicle, a, k)
        o = out["optimum"]
        figures += _common.save_figure(
            plotting.plot_stability_map(a, k, grid, margin=args.margin, result=result), out_dir / "stability_map",
            f"The stability margin -max Re(lambda) L/U0 over the area and arm scales, the stability boundary and the "
            f"margin {args.margin:g} (dashed), with the least change that reaches it: area x{o['area_scale']:.4f}, "
            f"arm x{o['arm_scale']:.4f} ({'feasible' if o['feasible'] else 'infeasible'}).", captions)
        out.update(figures=figures, captions=captions)
    # Infeasible: the closest design is still the answer, printed as it is, and the exit
    # status says that it is not what was asked for.
    designs = [out["optimum"]] + ([out["robust"]["design"]] if "robust" in out else [])
    out["feasible"] = all(o["feasible"] for o in designs)
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit(format_summary(out))
    if not out["feasible"]:
        bad = next(o for o in designs if not o["feasible"])
        _common.progress(f"infeasible: {infeasible_what(bad, robust=bad is not out['optimum'])}; "
                         + "; ".join(violations(bad)))
        return _design_modes.INFEASIBLE
    return 0


def infeasible_what(o: dict, robust: bool = False) -> str:
    """What an infeasible problem's design (`DesignResult.to_dict()`, `feasible` False) is:
    the library's answer when no design in the bounds meets the constraints."""
    need = f"margin {o['margin']:g}" if not robust else f"margin {o['margin']:g} for every vehicle"
    largest = "largest worst margin" if robust else "largest margin"
    dmax = o.get("max_turning_diameter")
    if o.get("method") != "max_margin":
        return f"the design found does not meet the constraints ({o.get('method')})"
    if dmax is None:
        return f"no design in the bounds has {need}; the design reported is the one of {largest} there"
    if "turning_diameter" in o["violated_constraints"]:
        return (f"no design in the bounds turns within {dmax:g} L; the design reported is the one of "
                "smallest turning diameter there")
    return (f"no design in the bounds that turns within {dmax:g} L has {need}; the design reported is the one of "
            f"{largest} of those")


def violations(o: dict) -> list[str]:
    """Each constraint the design `o` misses, with its value, the requirement and by how much."""
    lines = []
    if "margin" in o["violated_constraints"]:
        lines.append(f"margin {o['margin_achieved']:.6g}, needs >= {o['margin']:g} "
                     f"({o['margin'] - o['margin_achieved']:.6g} short)")
    if "turning_diameter" in o["violated_constraints"]:
        dmax = o["max_turning_diameter"]
        if o["turning_diameter"] is None:
            lines.append(f"steady turn not solved ({o['turning_status']}), needs a diameter <= {dmax:g} L")
        else:
            lines.append(f"turning diameter {o['turning_diameter']:.4f} L, needs <= {dmax:g} L "
                         f"({o['turning_diameter'] - dmax:.4f} L over)")
    return lines


def _spread(x) -> dict:
    import numpy as np

    x = np.asarray(x)
    return {"min": float(np.min(x)), "median": float(np.median(x)), "max": float(np.max(x))}


def _how(o: dict) -> str:
    """How the design `o` was found."""
    return {"kkt_newton": f"KKT Newton, {o['iterations']} steps",
            "augmented_lagrangian": f"augmented Lagrangian, {o['iterations']} outer iterations",
            "max_margin": f"a grid and Nelder-Mead, {o['iterations']} steps"}.get(o.get("method"), str(o.get("method")))


def format_summary(d: dict) -> str:
    def fmt(x):
        return "none in bounds" if x is None else f"{x:.6f}"

    o = d["optimum"]
    # The paper's statement is about its REMUS (the presets), not about a user's vehicle.
    paper = "; the paper: about 2" if d["preset"] == "cfd" else ""  # the paper's claim is about its CFD REMUS
    lines = [
        f"vehicle               {d['vehicle']}",
        f"critical arm scale   {fmt(d['critical_arm_scale'])}  (G J - H I = 0{paper})",
        f"critical area scale  {fmt(d['critical_area_scale'])}",
        f"objective             {d['objective']}, margin {d['margin']:g}",
        f"optimum               area x{o['area_scale']:.6f} ({o['area']:.6g} m^2), arm x{o['arm_scale']:.6f} ({o['arm']:.6g} m)",
        f"                      objective {o['objective']:.6g}, margin achieved {o['margin_achieved']:.6g}",
        "                      " + (f"feasible, {'converged' if o['converged'] else 'not converged'}: {_how(o)}"
                                     if o["feasible"] else f"INFEASIBLE: {infeasible_what(o)} ({_how(o)})"),
    ]
    if o.get("turning_status") is not None:
        limit = "" if d.get("max_turning_diameter") is None else f" (at most {d['max_turning_diameter']:g} L)"
        turn = ("not solved: " + o["turning_status"] if o["turning_diameter"] is None
                else f"{o['turning_diameter']:.4f} L")
        lines.append(f"                      steady turning diameter at {o['turning_rudder_deg']:g} deg "
                     f"rudder {turn}{limit}")
        lines.append(f"                      active constraints: {', '.join(o['active_constraints']) or 'none'}")
    if not o["feasible"]:
        lines.append(f"                      violated: {'; '.join(violations(o))}")
    if "aft_of_tail" in o:
        where = ("at the tail" if abs(o["aft_of_tail"]) < 5e-4
                 else f"{o['aft_of_tail']:.3f} m aft of the tail (on an extension)" if o["aft_of_tail"] > 0
                 else f"{-o['aft_of_tail']:.3f} m forward of the tail")
        lines.append(f"                      rudders {where}")
    if "robust" in d:
        r = d["robust"]["design"]
        lines.append(
            f"robust ({d['robust']['vehicles']}): area x{r['area_scale']:.6f}, arm x{r['arm_scale']:.6f}, "
            f"worst margin {r['margin_achieved']:.6g}, "
            + ("feasible" if r["feasible"] else
               f"INFEASIBLE: {infeasible_what(r, robust=True)}; violated: {'; '.join(violations(r))}")
        )
    lines += _common.figure_lines(d)
    return "\n".join(lines)
