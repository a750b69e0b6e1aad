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


def _add_vehicle_args(p: argparse.ArgumentParser, *, rudder_scaling: bool = True, current: bool = True) -> None:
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
    if rudder_scaling:
        _add_rudder_scaling(g)
    _add_operating_point(p, current=current)


def _add_rudder_scaling(g) -> None:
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


def _add_operating_point(p, *, current: bool) -> None:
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
    if not current:
        return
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
    from .. import __version__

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

    d = sub.add_parser(
        "design",
        help="minimal rudder change for straight-line stability; Fig. 14 sweeps",
        description="The critical rudder arm and area factors (where G J - H I = 0, the pitchfork "
        "of Fig. 14), and the smallest change of rudder area and arm together that makes the "
        "straight-running equilibrium stable with a margin: -max Re(lambda) L / U0 >= MARGIN for the "
        "sway-yaw eigenvalues (L the hull length). Solved by Newton's method (optimistix) on the "
        "KKT conditions, verified, with an augmented Lagrangian (optax L-BFGS) where a Newton design "
        "cannot be verified; the margin of the returned design is recomputed from its eigenvalues.",
        epilog=_EPILOG,
    )
    _add_vehicle_args(d, rudder_scaling=False, current=False)
    g = d.add_argument_group("design problem")
    g.add_argument("--margin", type=_finite_float, default=0.0, metavar="M",
                   help="required non-dimensional margin (>= 0; 0 is the stability boundary). Default 0.")
    g.add_argument("--objective", choices=("relative", "log", "area", "arm", "weighted"), default="relative",
                   help="measure of change of the factors a (area), k (arm): relative (a-1)^2+(k-1)^2 "
                   "(default); log log(a)^2+log(k)^2; area (a-1)^2 with k=1; arm (k-1)^2 with a=1; "
                   "weighted wa(a-1)^2+wk(k-1)^2 with --weights")
    g.add_argument("--weights", type=_pair, default=None, metavar="WA,WK", help="weights for --objective weighted")
    g.add_argument("--area-bounds", type=_pair, default=(0.25, 4.0), metavar="LO,HI",
                   help="bounds on the area factor (0 < LO < HI). Default 0.25,4")
    g.add_argument("--arm-bounds", type=_pair, default=(0.25, 4.0), metavar="LO,HI",
                   help="bounds on the arm factor (0 < LO < HI). Default 0.25,4")
    r = d.add_argument_group("robust design")
    r.add_argument("--robust", choices=("none", "presets", "random"), default="none",
                   help="also find one design stable with the margin for every vehicle of a batch: "
                   "'presets' (cfd and prestero) or 'random' (--samples perturbations of the vehicle's "
                   "hydrodynamic coefficients within +-PCT percent). Default none.")
    r.add_argument("--samples", type=int, default=1000, metavar="N", help="vehicles for --robust random. Default 1000.")
    r.add_argument("--perturbation", type=_finite_float, default=10.0, metavar="PCT",
                   help="half-width in percent of the uniform perturbations for --robust random. Default 10.")
    r.add_argument("--seed", type=int, default=0, help="PRNG seed for --robust random. Default 0.")
    o = d.add_argument_group("output")
    o.add_argument("--sweep-points", type=int, default=400, metavar="N",
                   help="factors per Fig. 14 sweep when --out is given. Default 400.")
    o.add_argument("--out", metavar="DIR", help="write fig14_arm.png, fig14_area.png and stability_map.png here")
    o.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    d.set_defaults(func=_cmd_design)

    pp = sub.add_parser(
        "portrait",
        help="phase portrait over many initial states: basins, the stable manifold, currents (Fig. 11, 12)",
        description="Integrates N initial relative states (u, v, r), uniform in a box symmetric in v and "
        "r (u/U0 in [0.1, 1.5], v/U0 and r/U0 in [-0.5, 0.5]), over T1 seconds, classifies which "
        "equilibrium each reaches, and reports the basin fractions. With --out, draws the portrait "
        "in three projections and in 3-D with the saddle's stable manifold Ws, and with a current "
        "the ground-referenced velocities and the drifting paths (Fig. 12).",
        epilog=_EPILOG,
    )
    _add_vehicle_args(pp)
    g = pp.add_argument_group("portrait")
    g.add_argument("--n", type=int, default=10_000, help="number of initial states (>= 1). Default 10000.")
    g.add_argument("--t1", type=_finite_float, default=100.0, metavar="SECONDS", help="horizon (s, > 0). Default 100.")
    g.add_argument("--grid", action="store_true", help="a regular grid (about N points) instead of a random sample")
    g.add_argument("--box", type=_box, default=None, metavar="UMIN,UMAX,VMIN,VMAX,RMIN,RMAX",
                   help="box of initial states per unit U0 (r in 1/m). Default 0.1,1.5,-0.5,0.5,-0.5,0.5")
    g.add_argument("--seed", type=int, default=0, help="seed of the random sample. Default 0.")
    g.add_argument("--trajectories", type=int, default=120, metavar="K", help="trajectories drawn with --out. Default 120.")
    g.add_argument("--devices", type=int, default=None, metavar="N",
                   help="on a CPU, the number of CPU devices to split the chunks across. Default: one per core.")
    g.add_argument("--float32", action="store_true",
                   help="integrate the portrait in single precision at rtol 1e-6 (1.5 times faster without the "
                   "linear tails, about as fast with them; final states within 2e-6 of float64's): enough to "
                   "classify fates. Default float64.")
    g.add_argument("--no-linear-tail", dest="linear_tail", action="store_false",
                   help="step every trajectory to T1 instead of finishing it in closed form once it is inside the "
                   "linear neighbourhood of a stable equilibrium (slower, and near the turning equilibria less "
                   "accurate: docs/portraits.md)")
    o = pp.add_argument_group("output")
    o.add_argument("--out", metavar="DIR",
                   help="write portrait.png, portrait_3d.png, settling.png (and current.png) here")
    o.add_argument("--json", action="store_true", help="print one JSON summary object")
    pp.set_defaults(func=_cmd_portrait)

    mcp = sub.add_parser(
        "montecarlo",
        help="Monte Carlo of currents: path keeping of the nominal rudder and of a changed one",
        description="Samples currents (steady, or slowly varying by a Gauss-Markov process) and initial "
        "disturbances of (v_r, r, psi) around x0, integrates each sample (6 states) from the origin heading "
        "along the earth x axis, and reports path-keeping statistics with 95 %% confidence intervals. With "
        "--arm-scale or --area-scale the changed rudder is run on the same samples as the nominal one. "
        "Chunks are split across all local devices (on a CPU, one device per core: --devices). With --out "
        "the results are stored chunk by chunk (Zarr) and a rerun of the same command resumes; a folder "
        "holding a run of another configuration is refused.",
        epilog=_EPILOG,
    )
    _add_vehicle_args(mcp, current=False)
    g = mcp.add_argument_group("samples")
    g.add_argument("--samples", type=int, default=10_000, help="number of samples (>= 1). Default 10000.")
    g.add_argument("--current-speed-dist", default="rayleigh:0.5", metavar="DIST",
                   help="fixed:S, uniform:A,B, rayleigh:MEAN or lognormal:MEDIAN,SIGMA (m/s). Default rayleigh:0.5")
    g.add_argument("--current-direction-dist", default="uniform:0,360", metavar="DIST",
                   help="fixed:D, uniform:A,B or vonmises:MEAN,KAPPA (degrees towards). Default uniform:0,360")
    g.add_argument("--disturbance", choices=("default", "none"), default="default",
                   help="initial disturbance of (v_r, r, psi) around x0. Default: default")
    g.add_argument("--horizon", type=_finite_float, default=300.0, metavar="SECONDS", help="(s, > 0). Default 300.")
    g.add_argument("--corridor", type=_finite_float, default=10.0, metavar="M", help="corridor half-width (m). Default 10.")
    g.add_argument("--current-variation", default="steady", metavar="MODEL",
                   help="steady, or gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG (a slowly varying current; "
                   "see docs/montecarlo.md for what it neglects). Default steady.")
    g.add_argument("--seed", type=int, default=0, help="PRNG seed. Default 0.")
    r = mcp.add_argument_group("run")
    r.add_argument("--devices", type=int, default=None, metavar="N",
                   help="on a CPU, the number of CPU devices to split the batch across. Default: one per core.")
    r.add_argument("--group", type=int, default=2048, metavar="G",
                   help="samples integrated as one system (one shared step size). Default 2048.")
    r.add_argument("--chunk", type=int, default=8192, metavar="C",
                   help="samples per chunk (a multiple of G; the unit of storage and resume). Default 8192.")
    r.add_argument("--distributed", action="store_true",
                   help="several processes (hosts): call jax.distributed.initialize() first; run the same command "
                   "in every process. The settings below default to the cluster's (SLURM, ...) or JAX_* variables.")
    r.add_argument("--coordinator", metavar="HOST:PORT", default=None, help="with --distributed: process 0's address")
    r.add_argument("--num-processes", type=int, default=None, metavar="N", help="with --distributed")
    r.add_argument("--process-id", type=int, default=None, metavar="I", help="with --distributed")
    o = mcp.add_argument_group("output")
    o.add_argument("--out", metavar="DIR", help="store the samples (DIR/<design>.zarr, resumable) and write "
                   "summary.json, tracks.png, histograms.png and deviation.png here")
    o.add_argument("--json", action="store_true", help="print one JSON summary object")
    mcp.set_defaults(func=_cmd_montecarlo)

    rp = sub.add_parser(
        "reproduce",
        help="reproduce the paper's results: figures, results.json and a report",
        description="Runs every result of the paper (Table 5 verdicts, Eq. 15, Fig. 11, Fig. 12 with "
        "Eq. 17 and 18, Fig. 14) and the results beyond it (the minimal combined rudder change, a "
        "robust design) on the built-in REMUS presets, and writes the figures (PNG and SVG), "
        "results.json and report.md, which sets each statement of the paper beside the computed "
        "value. Results already in DIR/results/ are reused: a rerun redoes only what is missing.",
        epilog=_EPILOG,
    )
    rp.add_argument("--out", metavar="DIR", required=True, help="output folder (created if needed)")
    rp.add_argument("--only", nargs="+", metavar="NAME", help="run only these results (see the report for names)")
    rp.add_argument("--force", action="store_true", help="recompute results already in DIR")
    rp.add_argument("--json", action="store_true", help="print results.json to stdout")
    rp.set_defaults(func=_cmd_reproduce)
    return parser


def _cmd_montecarlo(args) -> int:
    import re
    import time

    import jax

    import remus_jax as mc
    from remus_jax import ParameterError, scale_rudder

    base, label = _base_vehicle(args)
    thrust = _resolve_thrust(args, base)
    speed = mc.parse_distribution(args.current_speed_dist, "speed")
    direction = mc.parse_distribution(args.current_direction_dist, "direction")
    variation = mc.parse_current_variation(args.current_variation)
    if args.samples < 1:
        raise ParameterError("--samples", "must be >= 1", args.samples)
    if args.horizon <= 0:
        raise ParameterError("--horizon", "must be > 0", args.horizon)
    if args.corridor <= 0:
        raise ParameterError("--corridor", "must be > 0", args.corridor)
    if args.group < 1:
        raise ParameterError("--group", "must be >= 1", args.group)
    if args.chunk < 1 or args.chunk % args.group:
        raise ParameterError("--chunk", "must be a positive multiple of --group", args.chunk)
    devices = jax.devices()  # every process's devices (the same as the local ones in one process)
    if args.devices is not None and jax.process_count() == 1:
        if args.devices < 1 or len(devices) < args.devices:
            raise ParameterError("--devices", f"only {len(devices)} device(s) in this process", args.devices)
        devices = devices[: args.devices]
    changed = args.area_scale != 1.0 or args.arm_scale != 1.0
    designs = {"nominal": base}
    if changed:
        designs[f"area x{args.area_scale:g}, arm x{args.arm_scale:g}"] = scale_rudder(
            base, area_scale=args.area_scale, arm_scale=args.arm_scale)
    out_dir = _out_dir(args.out) if args.out else None
    results, summaries = {}, {}
    _progress(f"{args.samples} samples per design on {len(devices)} {devices[0].platform} device(s)")
    for name, vehicle in designs.items():
        start = time.perf_counter()
        store = None if out_dir is None else out_dir / (re.sub(r"[^A-Za-z0-9.]+", "_", name).strip("_") + ".zarr")

        def report(done, total, samples_done, name=name, start=start):
            bar = "#" * round(20 * done / total)
            _progress(f"{name}: [{bar:<20}] chunk {done}/{total} ({samples_done}/{args.samples} samples, "
                      f"{time.perf_counter() - start:.1f} s)")

        r = mc.run_montecarlo(
            vehicle, thrust, args.samples, speed=speed, direction=direction, disturbance=args.disturbance,
            variation=variation, horizon=args.horizon, corridor=args.corridor, seed=args.seed, group=args.group,
            chunk=args.chunk, devices=devices, store=store, keep_tracks=min(100, args.samples, args.group) if out_dir else 0,
            progress=report,
        )
        if r.resumed_chunks:
            _progress(f"{name}: {len(r.resumed_chunks)} finished chunk(s) read back from {store}")
        results[name] = r
        summaries[name] = dict(r.summary(), wall_s=time.perf_counter() - start, resumed_chunks=len(r.resumed_chunks),
                               store=None if store is None else str(store))
    last = list(summaries)[-1]
    out = {"vehicle": label, "design": last, "seed": args.seed,
           "current_speed_dist": args.current_speed_dist, "current_direction_dist": args.current_direction_dist,
           "current_variation": args.current_variation, "disturbance": args.disturbance,
           "devices": len(devices), "processes": jax.process_count(), **summaries[last], "designs": summaries}
    if out_dir is not None and jax.process_index() == 0:  # several processes: process 0 writes
        from remus_jax import plotting

        figs = plotting.save(plotting.plot_track_fans(results), out_dir / "tracks")
        figs += plotting.save(plotting.plot_montecarlo_histograms(results), out_dir / "histograms")
        figs += plotting.save(plotting.plot_deviation_profile(results), out_dir / "deviation")
        out["figures"] = figs
        (out_dir / "summary.json").write_text(json.dumps(out, indent=2))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for name, s in summaries.items():
            fx, fy = s["mean_final_position"]
            print(f"{name}: {s['samples']} samples ({s['failed']} failed) in {s['wall_s']:.1f} s; "
                  f"mean final position ({fx:.2f}, {fy:.2f}) m; inside the +-{args.corridor:g} m corridor "
                  f"{s['corridor_fraction']['mean']:.1%}; deviation from a straight line {s['line_deviation']['mean']:.2f} m")
    return 0


def _cmd_reproduce(args) -> int:
    from remus_jax import reproduce

    out = _out_dir(args.out)
    results = reproduce.run_all(out, only=args.only, progress=_progress, force=args.force)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        rows = [s for r in results.values() for s in r.get("statements", [])]
        for s in rows:
            print(f"[{s['verdict']:>10}] {s['paper']}\n             -> {s['computed']}")
        print(f"wrote {out / 'report.md'} and {out / 'results.json'}")
    return 0


def _pair(text: str):
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected two numbers separated by a comma: {text!r}")
    return tuple(_finite_float(x) for x in parts)


def _box(text: str):
    parts = text.split(",")
    if len(parts) != 6:
        raise argparse.ArgumentTypeError(f"expected six numbers umin,umax,vmin,vmax,rmin,rmax: {text!r}")
    x = [_finite_float(p) for p in parts]
    return ((x[0], x[1]), (x[2], x[3]), (x[4], x[5]))


def _progress(msg: str) -> None:
    print(f"remus-jax: {msg}", file=sys.stderr, flush=True)


def _out_dir(path):
    """Create the output folder and check that it is writable, before any computation."""
    import tempfile
    from pathlib import Path

    from remus_jax import ParameterError

    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=p):
            pass
    except OSError as e:
        raise ParameterError("--out", f"cannot write to {str(p)!r}: {e.strerror or e}") from None
    return p


def _cmd_design(args) -> int:
    import numpy as np

    import remus_jax as design
    from remus_jax import ParameterError, perturbed_vehicles, preset, stack_vehicles

    vehicle, label = _resolve_vehicle(args)
    thrust = _resolve_thrust(args, vehicle)
    kwargs = dict(objective=args.objective, weights=args.weights, area_bounds=args.area_bounds, arm_bounds=args.arm_bounds)
    if args.robust == "random":
        if args.samples < 1:
            raise ParameterError("--samples", "must be >= 1", args.samples)
        if not 0 <= args.perturbation < 100:
            raise ParameterError("--perturbation", "must be in [0, 100)", args.perturbation)
    if args.sweep_points < 2:
        raise ParameterError("--sweep-points", "must be >= 2", args.sweep_points)
    out_dir = _out_dir(args.out) if args.out else None

    # The optimiser validates the design problem (a bad one fails here, before any work).
    result = design.optimise_rudder(vehicle, args.margin, **kwargs)
    _progress("critical factors")
    out = {"preset": label if args.vehicle is None else None, "vehicle": label, "margin": args.margin,
           "objective": args.objective,
           "critical_arm_scale": design.critical_scale(vehicle, "arm"),
           "critical_area_scale": design.critical_scale(vehicle, "area")}
    out["optimum"] = result.to_dict()
    if args.robust != "none":
        import jax

        if args.robust == "presets":
            batch, what = stack_vehicles([preset("cfd"), preset("prestero")]), "presets cfd and prestero"
        else:
            batch = perturbed_vehicles(vehicle, jax.random.key(args.seed), args.samples, args.perturbation)
            what = f"{args.samples} perturbations of +-{args.perturbation:g}% (seed {args.seed})"
        _progress(f"robust design over {what}")
        robust = design.robust_rudder(batch, args.margin, **kwargs)
        each = design.optimise_rudder_batch(batch, args.margin, **kwargs)
        out["robust"] = {
            "vehicles": what,
            "n": int(np.shape(batch.hull.m)[0]),
            "design": robust.to_dict(),
            "per_vehicle": {
                "feasible_fraction": float(np.mean(np.asarray(each.feasible))),
                "area_scale": _stats(each.area_scale),
                "arm_scale": _stats(each.arm_scale),
            },
        }
    if out_dir is not None:
        from remus_jax import plotting

        figures = []
        for which in ("arm", "area"):
            _progress(f"sweeping the {which} factor ({args.sweep_points} factors)")
            sweep = design.rudder_sweep(vehicle, thrust, np.linspace(0.5, 3.0, args.sweep_points), which)
            figures += plotting.save(plotting.plot_bifurcation(sweep), out_dir / f"fig14_{which}")
        _progress("stability map")
        a = np.linspace(*args.area_bounds, 161)
        k = np.linspace(*args.arm_bounds, 161)
        grid = design.stability_map(vehicle, a, k)
        figures += plotting.save(
            plotting.plot_stability_map(a, k, grid, margin=args.margin, result=result), out_dir / "stability_map"
        )
        out["figures"] = figures
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(_format_design(out))
    return 0


def _cmd_portrait(args) -> int:
    import time

    import numpy as np

    import remus_jax as P
    from remus_jax import ParameterError, forward_speed, simulate

    vehicle, label = _resolve_vehicle(args)
    thrust = _resolve_thrust(args, vehicle)
    current = _resolve_current(args)
    if args.n < 1:
        raise ParameterError("--n", "must be >= 1", args.n)
    if args.t1 <= 0:
        raise ParameterError("--t1", "must be > 0", args.t1)
    if args.trajectories < 0:
        raise ParameterError("--trajectories", "must be >= 0", args.trajectories)
    out_dir = _out_dir(args.out) if args.out else None
    U0 = float(forward_speed(vehicle, thrust))
    box = P.DEFAULT_BOX if args.box is None else args.box
    initial = P.sample_box(args.n, U0, box, seed=args.seed, grid=args.grid)
    start = time.perf_counter()

    def progress(done, total):
        _progress(f"integrated {done}/{total} initial states")

    import jax

    devices = jax.devices()
    if args.devices is not None:
        if args.devices < 1 or len(devices) < args.devices:
            raise ParameterError("--devices", f"must be between 1 and {len(devices)} (the devices in this process)",
                                 args.devices)
        devices = devices[: args.devices]
    precision = dict(dtype="float32", method=P.Lanes(rtol=1e-6, atol=1e-8)) if args.float32 else {}
    result = P.phase_portrait(vehicle, thrust, initial, t1=args.t1, progress=progress, devices=devices,
                              linear_tail=args.linear_tail, **precision)
    out = {"preset": label if args.vehicle is None else None, "vehicle": label, "U0": U0, "thrust": float(thrust)}
    out.update(result.summary())
    out["wall_s"] = time.perf_counter() - start
    out["dtype"] = "float32" if args.float32 else "float64"
    out["devices"] = len(devices)
    out["linear_tail"] = bool(args.linear_tail)
    if current is not None:
        turns = [e for e in result.equilibria if e.stable and e.turning_circle is not None]
        out["current"] = {
            "speed": float(current.speed),
            "direction_deg": float(np.degrees(float(current.direction))),
            "limit_cycle_radius": float(current.speed),
            "drift_per_turn": [float(current.speed) * e.turning_circle.period for e in turns],
        }
    if out_dir is not None:
        from remus_jax import plotting

        k = min(args.trajectories, args.n)
        figures = []
        trajs, manifold = None, None
        if k:
            _progress(f"integrating {k} trajectories to draw")
            trajs = np.asarray(simulate(vehicle, thrust, initial[:k], np.linspace(0, args.t1, 400)).ys)
        try:
            _progress("stable manifold of x0")
            box = np.array(P.DEFAULT_BOX) * U0
            box[0] = (0.0, 2.0 * U0)
            manifold, _ = P.stable_manifold(vehicle, thrust, n=96, box=box)
        except ParameterError:
            manifold = None  # x0 is not a saddle with a 2-D stable manifold
        figures += plotting.save(plotting.plot_portrait(result, trajectories=trajs, manifold=manifold), out_dir / "portrait")
        figures += plotting.save(plotting.plot_portrait_3d(result, trajectories=trajs, manifold=manifold), out_dir / "portrait_3d")
        if result.t_settled is not None and np.any(np.isfinite(result.t_settled)):
            figures += plotting.save(plotting.plot_settling(result), out_dir / "settling")
        if current is not None:
            _progress("trajectories in the current")
            m = min(6, args.n)
            y6 = np.concatenate([initial[:m], np.zeros((m, 3))], axis=1)
            ts = np.linspace(0, max(args.t1, 3 * max((e.turning_circle.period for e in result.equilibria if e.turning_circle), default=0)), 1500)
            ys = np.asarray(simulate(vehicle, thrust, y6, ts, current=current).ys)
            figures += plotting.save(plotting.plot_current(ts, ys, current, result.equilibria), out_dir / "current")
        out["figures"] = figures
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        lines = [f"vehicle {label}: {out['n']} initial states over {args.t1:g} s in {out['wall_s']:.2f} s"]
        lines += [f"  -> {k:<16} {v:8.4f}" for k, v in out["basin_fractions"].items() if k != "failed"]
        lines.append(f"  failed trajectories: {out['failed']}")
        settled = {k: v for k, v in out["settling_s"].items() if v is not None}
        if settled:
            lines.append("  settled (linear tail) after " + ", ".join(
                f"{k}: median {v['median']:.1f} s, max {v['max']:.1f} s" for k, v in settled.items()))
        if "current" in out:
            c = out["current"]
            lines.append(f"current {c['speed']:g} m/s: limit cycles of radius {c['speed']:g} m/s; drift per turn "
                         + ", ".join(f"{d:.4f} m" for d in c["drift_per_turn"]))
        lines += [f"wrote {f}" for f in out.get("figures", [])]
        print("\n".join(lines))
    return 0


def _stats(x):
    import numpy as np

    x = np.asarray(x)
    return {"min": float(np.min(x)), "median": float(np.median(x)), "max": float(np.max(x))}


def _format_design(d: dict) -> str:
    def fmt(x):
        return "none in bounds" if x is None else f"{x:.6f}"

    o = d["optimum"]
    lines = [
        f"vehicle               {d['vehicle']}",
        f"critical arm factor   {fmt(d['critical_arm_scale'])}  (G J - H I = 0; the paper: about 2)",
        f"critical area factor  {fmt(d['critical_area_scale'])}",
        f"objective             {d['objective']}, margin {d['margin']:g}",
        f"optimum               area x{o['area_scale']:.6f} ({o['area']:.6g} m^2), arm x{o['arm_scale']:.6f} ({o['arm']:.6g} m)",
        f"                      objective {o['objective']:.6g}, margin achieved {o['margin_achieved']:.6g}",
        f"                      {'feasible' if o['feasible'] else 'INFEASIBLE within the bounds'}, "
        f"{'converged' if o['converged'] else 'not converged'}: "
        + (f"KKT Newton, {o['iterations']} steps" if o.get("method") == "kkt_newton"
           else f"augmented Lagrangian, {o['iterations']} outer iterations"),
    ]
    if "robust" in d:
        r = d["robust"]["design"]
        lines.append(
            f"robust ({d['robust']['vehicles']}): area x{r['area_scale']:.6f}, arm x{r['arm_scale']:.6f}, "
            f"worst margin {r['margin_achieved']:.6g}, {'feasible' if r['feasible'] else 'INFEASIBLE'}"
        )
    for f in d.get("figures", []):
        lines.append(f"wrote {f}")
    return "\n".join(lines)


def _base_vehicle(args):
    """The vehicle of --preset or --vehicle, before any rudder scaling, and its label."""
    from remus_jax import load_vehicle, preset

    if args.vehicle is not None:
        return load_vehicle(args.vehicle), args.vehicle
    label = args.preset or "cfd"
    return preset(label), label


def _resolve_vehicle(args):
    from remus_jax import scale_rudder

    vehicle, label = _base_vehicle(args)
    area_scale, arm_scale = getattr(args, "area_scale", 1.0), getattr(args, "arm_scale", 1.0)
    if area_scale != 1.0 or arm_scale != 1.0:
        vehicle = scale_rudder(vehicle, area_scale=area_scale, arm_scale=arm_scale)
    return vehicle, label


def _resolve_thrust(args, vehicle):
    from remus_jax import DEFAULT_SPEED, thrust_for_speed

    if args.thrust is not None:
        if args.thrust <= 0:
            from remus_jax import ParameterError

            raise ParameterError("--thrust", "must be > 0", args.thrust)
        return args.thrust
    speed = DEFAULT_SPEED if args.speed is None else args.speed
    if speed <= 0:
        from remus_jax import ParameterError

        raise ParameterError("--speed", "must be > 0", speed)
    return float(thrust_for_speed(vehicle, speed))


def _resolve_current(args):
    from remus_jax import Current, ParameterError

    if args.current_speed < 0:
        raise ParameterError("--current-speed", "must be >= 0", args.current_speed)
    if args.current_speed == 0:
        return None
    return Current.from_degrees(args.current_speed, args.current_direction)


def _cmd_analyse(args) -> int:
    from remus_jax import analyse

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


def _configure_jax(args) -> None:
    """Float64 for every result; for `montecarlo` and `portrait` on a CPU, one CPU device
    per core (or --devices), and jax.distributed with `montecarlo --distributed`. Device settings take effect only
    before JAX starts its backends (as in a fresh `remus-jax` process)."""
    import os

    import jax

    jax.config.update("jax_enable_x64", True)
    if getattr(args, "func", None) in (_cmd_montecarlo, _cmd_portrait):
        if getattr(args, "distributed", False):
            from remus_jax import ParameterError

            try:
                # CPU devices of several processes talk through gloo (harmless on GPUs).
                jax.config.update("jax_cpu_collectives_implementation", "gloo")
                jax.distributed.initialize(coordinator_address=args.coordinator, num_processes=args.num_processes,
                                           process_id=args.process_id)
            except Exception as e:  # a cluster set-up problem: one line, not a traceback
                raise ParameterError("--distributed", f"jax.distributed.initialize() failed: {e}") from None
        want = args.devices if args.devices is not None else (os.cpu_count() or 1)
        try:
            jax.config.update("jax_num_cpu_devices", max(int(want), 1))
        except RuntimeError:  # the backends already started (remus-jax called in-process)
            pass


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from remus_jax import ParameterError, StoreError, VehicleFileError

    try:
        _configure_jax(args)
        return args.func(args)
    except (ParameterError, VehicleFileError, StoreError) as e:
        print(f"remus-jax: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("remus-jax: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
