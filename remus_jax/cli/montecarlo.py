"""`remus-jax montecarlo`: `rj.run_montecarlo` for the nominal rudder and a changed one on
the same samples, their summaries and figures.

`--json` prints the run's settings at the top level and each design's summary under
`designs` ({name: summary}); the top level also keeps, for scripts written before, the
statistics of the design named by `design` (the last one run). docs/usage.md lists the keys.

`--autopilot heading|los` runs every design under control (`rj.HeadingAutopilot`, or
`rj.LineOfSight` with it), with the gains of `--kp`, `--ki`, `--kd`, `--lookahead` and
`--los-ki`; each summary then adds the closed-loop statistics, and `--out` adds
control.png (docs/montecarlo.md, "Monte Carlo under control").

`--dof 6` runs `sixdof.montecarlo6` instead (`run6`: the depth autopilot with
`--autopilot heading` or a 3-D line of sight, `--autopilot los`; docs/sixdof.md, "Depth
control"); docs/usage.md lists its JSON's keys.
"""

from __future__ import annotations

import math

from . import _common

#: What `--out` receives (a folder holding only these is a previous output, reused;
#: the library's store check refuses a store of another configuration).
OUTPUTS = ("*.zarr", "summary.json", "tracks.png", "histograms.png", "deviation.png", "control.png",
           "depth_keeping.png")

#: The library's names of fields that a flag of a different name sets (`remus_jax.cli._as_flag`).
FIELD_FLAGS = _common.DISTRIBUTION_FLAGS

#: The options that vary the --current-file field per sample, by attribute, and the
#: parameter of `rj.run_montecarlo`'s `field_variation` each sets.
FIELD_VARIATION_FLAGS = (("current_shift_north", "shift_north"), ("current_shift_east", "shift_east"),
                         ("current_scale", "scale"))

#: The integral gain of `--autopilot los` (m/s): integral line of sight, which removes the
#: steady cross-track offset a cross current leaves; near U0/4, the critically damped
#: value at 1.5 m/s (docs/control.md). The library's `LineOfSight` defaults to plain LOS.
LOS_KI = 0.4
#: Profile times of a run under control (every 2 s over the default 300 s): the rudder's
#: transients show in control.png.
CONTROL_PROFILE = 151
#: How many runs of `--dof 6 --out` keep their histories for the figures (the first ones;
#: one colour each in the figures' palette).
KEEP6 = 5


def add_parser(subparsers) -> None:
    mcp = _common.add_command(
        subparsers, "montecarlo", vehicle=dict(current=False),
        help="Monte Carlo of currents: path keeping of the nominal rudder and of a changed one",
        description="Samples currents (steady, or slowly varying by a Gauss-Markov process) and initial "
        "disturbances of (v_r, r, psi) around x0, integrates each sample (6 states) from the origin heading "
        "along the earth x axis, and reports path-keeping statistics with 95 % confidence intervals. With "
        "--arm-scale or --area-scale the changed rudder is run on the same samples as the nominal one. "
        "Chunks are split across all local devices (on a CPU, one device per core: --devices). With --out "
        "the results are stored chunk by chunk (Zarr) and a rerun of the same command resumes; a folder "
        "holding a run of another configuration is refused. --json prints the run's settings and, under "
        "'designs', one summary per design ({name: summary}); the top level also keeps the statistics of the "
        "design named by 'design' (the last one run), as earlier versions printed them.",
    )
    g = mcp.add_argument_group("samples")
    g.add_argument("--samples", type=_common.at_least(1), default=10_000,
                   help="number of samples (>= 1; more than the run stored in --out holds extend it: its samples "
                   "are kept). Default 10000.")
    g.add_argument("--current-speed-dist", default=None, metavar="DIST",
                   help="fixed:S, uniform:A,B, rayleigh:MEAN or lognormal:MEDIAN,SIGMA (m/s). Default rayleigh:0.5 "
                   "(with --current-file: fixed:0, the field alone)")
    g.add_argument("--current-direction-dist", default="uniform:0,360", metavar="DIST",
                   help="fixed:D, uniform:A,B or vonmises:MEAN,KAPPA (degrees towards). Default uniform:0,360")
    g.add_argument("--disturbance", default="default", metavar="KIND",
                   help="the initial disturbance of (v_r, r, psi) around x0 of each sample: 'default', normal with "
                   "standard deviations 0.02 U0 (v_r), 0.02 U0 (r, 1/m) and 2 degrees (psi) "
                   "(remus_jax.tables.DEFAULT_DISTURBANCE); 'none', every sample starts exactly at x0. Default: default")
    g.add_argument("--horizon", type=_common.positive_float, default=300.0, metavar="SECONDS",
                   help="how long each sample is integrated (s, > 0): the final position, the time inside the "
                   "corridor and the deviations are of its track over [0, SECONDS]. Default 300.")
    g.add_argument("--corridor", type=_common.positive_float, default=10.0, metavar="M",
                   help="corridor half-width about the intended track, the earth x axis (m, > 0). Default 10.")
    g.add_argument("--current-variation", default="steady", metavar="MODEL",
                   help="steady, or gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG (a slowly varying current; "
                   "see docs/montecarlo.md for what it neglects). Default steady.")
    g.add_argument("--seed", type=_common.integer, default=0, help="PRNG seed. Default 0.")
    g.add_argument("--current-file", metavar="FIELD.nc", default=None,
                   help="a gridded current (NetCDF, or a Zarr store; remus-jax current-example writes one) that every "
                   "sample runs in, with its Eq. 2 terms, read by remus_jax.currents.open_current, the vehicle "
                   "starting at the grid's (x, y) = (0, 0) (a lon/lat grid: its centre); the sampled uniform current "
                   "is added (--current-speed-dist, default fixed:0). A sample whose path leaves the grid or meets "
                   "land (NaN cells) gets the status left_grid or land (docs/currents.md, 'Monte Carlo and the closed "
                   "loop in a current').")
    g.add_argument("--current-time-offset", type=_common.finite_float, default=None, metavar="S",
                   help="with --current-file: the field's time (s after its first time) at the samples' t = 0; the "
                   "run's times must lie within the file's (with --edge refuse). Default 0.")
    for flag, what in (("--current-shift-north", "moves the field north (m; the vehicle then starts at (-M, 0) in the "
                        "file's frame)"),
                       ("--current-shift-east", "moves the field east (m)")):
        g.add_argument(flag, default=None, metavar="DIST",
                       help=f"with --current-file: each sample's shift of the field, which {what}: fixed:M or "
                       "uniform:A,B (m), drawn per sample (rj.run_montecarlo's field_variation; the draws are stored "
                       "per sample). Default fixed:0.")
    g.add_argument("--current-scale", default=None, metavar="DIST",
                   help="with --current-file: each sample's factor on the field's velocity (no unit): fixed:K, "
                   "uniform:A,B or lognormal:MEDIAN,SIGMA, drawn per sample (field_variation; stored per sample). "
                   "Default fixed:1.")
    _common.add_edge_option(g)
    r = mcp.add_argument_group("run")
    r.add_argument("--devices", type=_common.at_least(1), default=None, metavar="N",
                   help=_common.devices_help("each chunk") + " With --distributed: per process.")
    r.add_argument("--group", type=_common.at_least(1), default=None, metavar="G",
                   help="samples integrated as one system (one shared step size; >= 1). Default 2048 (512 with "
                   "--autopilot).")
    r.add_argument("--chunk", type=_common.at_least(1), default=8192, metavar="C",
                   help="samples per chunk (a multiple of G; the unit of storage and resume). Default 8192.")
    r.add_argument("--distributed", action="store_true",
                   help="several processes (hosts): call jax.distributed.initialize() first; run the same command "
                   "in every process. The settings below default to the cluster's (SLURM, ...) or JAX_* variables.")
    r.add_argument("--coordinator", metavar="HOST:PORT", default=None, help="with --distributed: process 0's address")
    r.add_argument("--num-processes", type=_common.at_least(1), default=None, metavar="N", help="with --distributed")
    r.add_argument("--process-id", type=_common.at_least(0), default=None, metavar="I", help="with --distributed")
    c = mcp.add_argument_group("control (docs/montecarlo.md, 'Monte Carlo under control')")
    c.add_argument("--autopilot", choices=("heading", "los"), default=None,
                   help="steer every sample's rudder: 'heading', a heading autopilot holding heading 0 (PID on "
                   "the heading with yaw-rate feedback, anti-windup; a current carries the vehicle off the track); "
                   "'los', line of sight along the intended track (the earth x axis) with that autopilot, integral "
                   "LOS by default. Default: none (the rudder at zero)")
    c.add_argument("--kp", type=_common.nonnegative_float, default=None, metavar="K",
                   help="the autopilot's proportional gain (rad of rudder per rad of heading error, >= 0: a "
                   "positive rudder turns to port). Default 2.")
    c.add_argument("--ki", type=_common.nonnegative_float, default=None, metavar="K",
                   help="the autopilot's integral gain (1/s, >= 0: a positive rudder turns to port). Default 0.2.")
    c.add_argument("--kd", type=_common.nonnegative_float, default=None, metavar="K",
                   help="the autopilot's yaw-rate gain (s, >= 0: a positive rudder turns to port). Default 1.5.")
    c.add_argument("--lookahead", type=_common.positive_float, default=None, metavar="M",
                   help="with --autopilot los: the lookahead distance (m, > 0). Default 6.")
    c.add_argument("--los-ki", type=_common.nonnegative_float, default=None, metavar="SIGMA",
                   help=f"with --autopilot los: the integral LOS gain (m/s, >= 0; 0 is plain LOS, which keeps a "
                   f"steady offset in a cross current). Default {LOS_KI:g}.")
    six = _common.add_six_dof_options(
        mcp, title="six degrees of freedom (docs/sixdof.md, 'Depth control')",
        dof_help="6: closed-loop depth keeping of the 6-DOF vehicle (the preset's 6-DOF parts, or a vehicle "
                 "file with [vertical] and [planes]) in steady 3-D currents, with W != B as the vehicle has it: "
                 "every sample from the level trim under the depth autopilot (PI on depth, PD on pitch through "
                 "the stern planes) with --autopilot heading on the rudder, or --autopilot los (a 3-D line of sight "
                 "along the earth x axis at --depth, with --lookahead and --los-ki; one of them needed), in one "
                 "batch; --json prints 'summary' (the depth-error statistics) and 'runs' (per sample); --out writes "
                 "summary.json, tracks.png and depth_keeping.png (the first runs' histories). --area-scale, "
                 "--arm-scale, --current-variation, --disturbance, --corridor, --group, --chunk, "
                 "--devices and --distributed are 3-DOF options. Default 3.")
    six.add_argument("--current-vertical-dist", default=None, metavar="DIST",
                     help="with --dof 6: the current's angle below the horizontal (degrees, positive flowing down, "
                     "within +-90): fixed:A, uniform:A,B or vonmises:MEAN,KAPPA. Default uniform:-10,10")
    six.add_argument("--depth", type=_common.finite_float, default=None, metavar="M",
                     help="with --dof 6: the set depth (m, positive down; the trim starts at 0). Default 0.")
    o = mcp.add_argument_group("output")
    o.add_argument("--out", metavar="DIR", help="store the samples (DIR/<design>.zarr, resumable) and write "
                   "summary.json (what --json prints), tracks.png, histograms.png, deviation.png and, with --autopilot, "
                   "control.png here (a new or "
                   "empty folder, or a previous output of remus-jax montecarlo)")
    o.add_argument("--json", action="store_true", help="print one JSON object: the settings, and 'designs' "
                   "with each design's summary")
    mcp.set_defaults(run=run)


def run(args) -> int:
    import re
    import time

    import remus_jax as rj
    from remus_jax._montecarlo import stored_config
    from remus_jax.cli._distributions import parse_current_variation, parse_distribution

    if args.current_speed_dist is None:  # the field alone, unless a uniform current is asked for
        args.current_speed_dist = "rayleigh:0.5" if args.current_file is None else "fixed:0"
    if args.dof == 6:
        return run6(args)
    _common.refuse_six_dof_options(args, (("--neutral", "neutral"), ("--current-vertical-dist", "current_vertical_dist"),
                                          ("--depth", "depth")))
    if args.distributed:
        _common.start_distributed(args)  # before anything else starts JAX's backends
    _common.start_jax(cpu_devices=args.devices or _common.default_cpu_devices())
    if args.current_file is None:
        for name, value in [("current_time_offset", args.current_time_offset)] + [
                (name, getattr(args, name)) for name, _ in FIELD_VARIATION_FLAGS]:
            if value is not None:
                raise rj.ParameterError(name, "needs --current-file (it varies the field of that file)", value)
    field, field_variation = _field(args)
    base, label = _common.base_vehicle(args)
    thrust = _common.thrust(args, base)
    speed = parse_distribution(args.current_speed_dist, "speed")
    direction = parse_distribution(args.current_direction_dist, "direction")
    variation = parse_current_variation(args.current_variation)
    controller = _controller(args)
    devices = _common.devices(args.devices, every_process=True)
    designs = {"nominal": base}
    if args.area_scale != 1.0 or args.arm_scale != 1.0:
        designs[f"area x{args.area_scale:g}, arm x{args.arm_scale:g}"] = _common.scaled(base, args)
    out_dir = _common.output_folder(args.out, "montecarlo", OUTPUTS) if args.out else None
    index, processes = _common.process()

    results, summaries = {}, {}
    where = f"{len(devices)} {devices[0].platform} device(s)"
    for name, vehicle in designs.items():
        start = time.perf_counter()
        store = None if out_dir is None else out_dir / (re.sub(r"[^A-Za-z0-9.]+", "_", name).strip("_") + ".zarr")

        # A store of this run with fewer samples is extended: its kept tracks stay those it has.
        before = None if store is None else stored_config(store)
        grows = before is not None and int(before.get("samples", 0)) < args.samples
        keep = min(100, args.samples, args.group or 100) if out_dir else 0  # (the default groups hold 100)
        if grows and isinstance(before.get("keep_tracks"), int):
            keep = min(keep, before["keep_tracks"])

        def report(done, total, samples_done, name=name, start=start, store=store):
            if done == 0:  # before the first chunk, after run_montecarlo has checked its input (one-line errors)
                if name == "nominal":
                    _common.progress(f"{args.samples} samples per design on {where}")
                what = ("" if store is None else f"a new store {store}, " if before is None else
                        f"extending {store} from {before['samples']} samples, " if grows else
                        f"{store}: verifying its finished chunks, ")
                _common.progress(f"{name}: starting: {total} chunk(s); {what}compiling, then integrating chunk by "
                                 "chunk")
                return
            bar = "#" * round(20 * samples_done / args.samples)  # by samples: the last chunk may be a short one
            _common.progress(f"{name}: [{bar:<20}] chunk {done}/{total} ({samples_done}/{args.samples} samples, "
                             f"{time.perf_counter() - start:.1f} s)")

        r = rj.run_montecarlo(
            vehicle, thrust, args.samples, speed=speed, direction=direction, disturbance=args.disturbance,
            variation=variation, horizon=args.horizon, corridor=args.corridor, seed=args.seed, group=args.group,
            chunk=args.chunk, devices=devices, store=store, progress=report,
            keep_tracks=keep,
            **({} if controller is None else {"controller": controller, "n_profile": CONTROL_PROFILE}),
            **({} if field is None else {"current_field": field, "field_variation": field_variation}),
        )
        if r.resumed_chunks:
            _common.progress(f"{name}: {r.resumed_chunks} finished chunk(s) read back from {store}")
        results[name] = r
        # resumed_chunks: how many chunks were read back from the store (r.resumed_chunks, an int).
        summaries[name] = dict(r.summary(), wall_s=time.perf_counter() - start, resumed_chunks=r.resumed_chunks,
                               store=None if store is None else str(store))
    out = _common.identity(args, label)
    out.update(thrust=float(thrust), samples=args.samples, seed=args.seed,
               current_speed_dist=args.current_speed_dist, current_direction_dist=args.current_direction_dist,
               current_variation=args.current_variation, disturbance=args.disturbance, horizon=args.horizon,
               corridor=args.corridor, group=next(iter(results.values())).config["group"], chunk=args.chunk,
               devices=len(devices),
               processes=processes)
    if controller is not None:
        out["autopilot"] = args.autopilot
    if field is not None:
        out.update(current_file=str(args.current_file), current_time_offset=float(args.current_time_offset or 0.0))
        r0 = next(iter(results.values()))
        # What identifies the field: the file (its bytes' SHA-256), the edge rule, the
        # time offset and the variation; each sample's draws are in the result (and store).
        out["current_field"] = dict(_common.file_identity(args.current_file), edge=field.edge,
                                    time_offset=float(args.current_time_offset or 0.0),
                                    field_variation=r0.config["field_variation"],
                                    numbers_sha256=r0.config["current_field"]["sha256"],
                                    water_displacement=r0.config["water_displacement"])
    # Kept for the scripts that read them: the statistics of the design named by `design`
    # (the last one run: the changed rudder when one is given) at the top level, as before.
    last = list(summaries)[-1]
    out.update({k: v for k, v in summaries[last].items() if k not in out}, design=last, designs=summaries)
    if out_dir is not None and index == 0:  # several processes: process 0 writes
        from remus_jax import plotting
        from remus_jax.plotting._common import uniform_current_drawn

        # Under control the figures say which controller acted (not the open loop's note).
        under = None if controller is None else plotting.controller_label(next(iter(results.values())).controller)
        titled = (lambda text: None) if under is None else (lambda text: f"{text}; under {under}")  # noqa: E731
        r0 = next(iter(results.values()))
        # Under control the tracks run along a narrow corridor: a stretched cross-track axis.
        fans = plotting.plot_track_fans if controller is None else plotting.plot_closed_loop_tracks
        captions, each = {}, f"{len(r0.status)} samples per design ({', '.join(results)})"
        coloured = ("each coloured by the direction its current flows towards" if uniform_current_drawn(results)
                    else "in the field alone (no uniform current drawn: one colour)")
        figs = _common.save_figure(fans(results, title=titled(f"Tracks over {r0.horizon:g} s in sampled currents")),
                                   out_dir / "tracks", f"Earth-frame tracks over {r0.horizon:g} s of the kept samples "
                                   f"of {each}, {coloured}; the corridor about the intended track (the x axis) "
                                   "dashed.", captions)
        figs += _common.save_figure(plotting.plot_montecarlo_histograms(results, title=titled(
            f"Path keeping over {r0.horizon:g} s, {len(r0.status)} samples per design")), out_dir / "histograms",
            f"Histograms of {each}: the largest distance from the best straight line, the largest cross-track "
            "distance and the final x, designs overlaid.", captions)
        figs += _common.save_figure(plotting.plot_deviation_profile(results, title=titled(
            f"Deviation against time, {len(r0.status)} samples")), out_dir / "deviation",
            f"The distance from the intended track |y(t)| against time, {each}: the median and the 5-95 % band.",
            captions)
        if controller is not None:
            figs += _common.save_figure(plotting.plot_closed_loop_profiles(results), out_dir / "control",
                                        f"Under {under}: the cross-track error and the rudder angle against time, "
                                        f"{each}: median, 5-95 % band, largest value.", captions)
        out.update(figures=figs, captions=captions)
        (out_dir / "summary.json").write_text(_common.json_text(out))
    if args.json:
        _common.emit_json(out)
    else:
        drawn = not (args.current_direction_dist.startswith("fixed") or args.current_speed_dist == "fixed:0")
        _common.emit("\n".join([format_design(name, s, drawn) for name, s in summaries.items()]
                                + _common.figure_lines(out)))
    return 0


def _field(args):
    """The field of --current-file (None without it), read with the --edge rule, and its
    `field_variation`: the time offset, and the shifts and scale of --current-shift-north,
    --current-shift-east and --current-scale (distributions drawn per sample), checked at
    the edge: a file that cannot be read, or that lacks u or v, or whose times do not
    cover the run's (with --edge refuse), or a distribution's text that is not one of its
    kinds, is a one-line error naming the variable or the flag."""
    from remus_jax.cli._distributions import parse_distribution

    offset = float(args.current_time_offset or 0.0)
    variation = {"time_offset": offset}
    for name, parameter in FIELD_VARIATION_FLAGS:  # before the file is read: a typo costs nothing
        if getattr(args, name) is not None:
            variation[parameter] = parse_distribution(getattr(args, name), parameter, field=name)
    # every sample starts at the origin, heading north (docs/currents.md, "Monte Carlo and the closed loop in a current")
    field = _common.open_field(args, time_field="current_time_offset", t_start=offset, t_end=offset + args.horizon,
                               start=(0.0, 0.0) if args.current_file is not None else None)
    return (None, None) if field is None else (field, variation)


#: The line says the current's directions cancel in the mean final position where that
#: position lies closer to the start than this fraction of the mean distance from it.
CANCEL_FRACTION = 0.9


def format_design(name: str, s: dict, random_directions: bool = True) -> str:
    """One line per design from its summary (`MonteCarloResult.summary()` and the run's
    keys); `random_directions` whether the samples' current directions are drawn (then,
    where the mean final position is closer to the start than `CANCEL_FRACTION` of the
    mean distance, the line says that they cancel in it)."""
    def num(x, spec):
        return "n/a" if x is None else format(x, spec)  # None: no successful sample

    fx, fy = s["mean_final_position"]
    mean_distance = s["distance_from_start"]["mean"]
    # the directions cancel where they are drawn and the mean final position is visibly
    # (by a tenth or more) closer to the start than the samples are on average
    cancel = (random_directions and None not in (fx, fy, mean_distance)
              and math.hypot(fx, fy) < CANCEL_FRACTION * mean_distance)
    why = ", ".join(f"{k} {v}" for k, v in s.get("status_counts", {}).items() if k != "success")
    failed = f"{s['failed']} failed" + (f": {why}" if s["failed"] and why else "")
    line = (f"{name}: {s['samples']} samples ({failed}) in {s['wall_s']:.1f} s; "
            f"distance from the start {num(s['distance_from_start']['mean'], '.2f')} m on average, "
            f"{num(s['water_distance']['mean'], '.2f')} m through the water (mean final position "
            f"({num(fx, '.2f')}, {num(fy, '.2f')}) m{': directions cancel in it' if cancel else ''}); inside the +-{s['corridor_half_width']:g} m "
            f"corridor {num(s['corridor_fraction']['mean'], '.1%')}; circling (a full turn or more) "
            f"{num(s['circling_fraction']['mean'], '.1%')}, {num(s['turns']['mean'], '.1f')} turns on average; "
            f"deviation from a straight line {num(s['line_deviation']['mean'], '.2f')} m "
            f"(of the {s['line_deviation_not_circling']['samples']} not circling: "
            f"{num(s['line_deviation_not_circling']['mean'], '.2f')} m; a circling track's is its loops' size)")
    if "rudder_rms_deg" in s:  # under control
        line += (f"\n  under control: cross-track error RMS {num(s['cross_track_rms']['mean'], '.2f')} m, largest "
                 f"{num(s['cross_track_max']['max'], '.2f')} m; rudder RMS {num(s['rudder_rms_deg']['mean'], '.2f')} "
                 f"deg, total variation {num(s['rudder_total_variation_deg']['mean'], '.1f')} deg; command at the "
                 f"maximum deflection {num(s['saturation_time_fraction']['mean'], '.2%')} of the time")
    return line


def _controller(args):
    """The controller of --autopilot and the gain options (None without --autopilot);
    a gain option that does not apply is refused, naming it."""
    import remus_jax as rj

    given = {flag: getattr(args, name) for flag, name in (("--kp", "kp"), ("--ki", "ki"), ("--kd", "kd"),
                                                         ("--lookahead", "lookahead"), ("--los-ki", "los_ki"))
             if getattr(args, name) is not None}
    if args.autopilot is None:
        if given:
            raise rj.ParameterError(next(iter(given)), "sets a gain of the autopilot: give --autopilot heading or los")
        return None
    gains = {k: given[f"--{k}"] for k in ("kp", "ki", "kd") if f"--{k}" in given}
    pilot = rj.HeadingAutopilot(**gains)
    if args.autopilot == "heading":
        for flag in ("--lookahead", "--los-ki"):
            if flag in given:
                raise rj.ParameterError(flag, "applies to --autopilot los only", given[flag])
        return pilot
    extra = {"lookahead": given["--lookahead"]} if "--lookahead" in given else {}  # else the library's 6 m
    return rj.LineOfSight(ki=given.get("--los-ki", LOS_KI), autopilot=pilot, **extra)


#: The 3-DOF options --dof 6 refuses when given other than their defaults (flag, name, default).
_THREE_DOF_ONLY = (("--area-scale", "area_scale", 1.0), ("--arm-scale", "arm_scale", 1.0),
                   ("--current-variation", "current_variation", "steady"), ("--disturbance", "disturbance", "default"),
                   ("--corridor", "corridor", 10.0), ("--group", "group", None), ("--chunk", "chunk", 8192),
                   ("--devices", "devices", None), ("--distributed", "distributed", False),
                   ("--current-file", "current_file", None), ("--current-time-offset", "current_time_offset", None),
                   ("--current-shift-north", "current_shift_north", None),
                   ("--current-shift-east", "current_shift_east", None), ("--current-scale", "current_scale", None),
                   ("--edge", "edge", None))


def run6(args) -> int:
    """`--dof 6`: `sixdof.montecarlo6` for the 6-DOF vehicle under the depth autopilot and the
    heading autopilot of --kp, --ki, --kd (`--autopilot heading`), or a `sixdof.LineOfSight3D`
    along the earth x axis at the set depth (`--autopilot los`: the 3-DOF path and its
    --lookahead, --los-ki); its summary and runs (docs/sixdof.md, "Depth control")."""
    import time

    from remus_jax import ParameterError

    for flag, name, default in _THREE_DOF_ONLY:
        if getattr(args, name) != default:
            raise ParameterError(flag, "is not an option of --dof 6 (a 3-DOF Monte Carlo option)", getattr(args, name))
    if args.autopilot is None:
        raise ParameterError("--autopilot", "--dof 6 needs --autopilot heading or los (the depth autopilot on the "
                             "stern planes, the heading autopilot or line of sight on the rudder)")
    from remus_jax import sixdof
    from remus_jax.cli._distributions import parse_distribution

    out_dir = _common.output_folder(args.out, "montecarlo", OUTPUTS) if args.out else None
    base, label = _common.base_vehicle(args)
    v = _common.vehicle6(args, base)
    speed = None if args.thrust is not None else (_common.default_speed() if args.speed is None else args.speed)
    dists = {name: parse_distribution(text, quantity) for name, text, quantity in (
        ("current_speed", args.current_speed_dist, "speed"), ("current_direction", args.current_direction_dist,
                                                               "direction"),
        ("current_vertical", args.current_vertical_dist or VERTICAL_DIST, "direction"))}
    horizontal = _controller(args)  # the heading autopilot, or the line of sight along the earth x axis
    los = args.autopilot == "los"
    depth = args.depth or 0.0
    try:
        tr = sixdof.trim(v, speed, thrust=args.thrust)
    except ParameterError as e:
        raise _common.no_trim(args, v, e) from None
    pilot = sixdof.DepthAutopilot.from_trim(tr, heading=horizontal.autopilot if los else horizontal)
    if los:  # the 3-DOF path (the earth x axis) at the set depth
        pilot = sixdof.LineOfSight3D(horizontal=horizontal, z0=depth, gamma=0.0, autopilot=pilot)
    start = time.perf_counter()
    _common.progress(f"{args.samples} samples of the 6-DOF closed loop: compiling, then integrating")
    mc = sixdof.montecarlo6(v, args.samples, **dists, seed=args.seed, depth=0.0 if los else depth,
                            duration=args.horizon, settle=0.5 * args.horizon, autopilot=pilot, thrust=args.thrust,
                            speed=speed, keep_tracks=0 if out_dir is None else min(KEEP6, args.samples))
    out = _common.identity(args, label)
    out.update(dof=6, neutral=args.neutral, samples=args.samples, seed=args.seed,
               current_speed_dist=args.current_speed_dist, current_direction_dist=args.current_direction_dist,
               current_vertical_dist=args.current_vertical_dist or VERTICAL_DIST, horizon=args.horizon,
               depth=depth, autopilot=args.autopilot)
    if los:
        out.update(lookahead=float(horizontal.lookahead), los_ki=float(horizontal.ki))
    out.update(summary=mc.summary(), runs=mc.to_dict(), wall_s=time.perf_counter() - start)
    if out_dir is not None:
        out.update(_figures6(mc, out_dir, args.horizon, "a line of sight along the x axis" if los else
                             "the heading autopilot"))
        (out_dir / "summary.json").write_text(_common.json_text(out))
    if args.json:
        _common.emit_json(out)
    else:
        s = out["summary"]
        num = lambda d, key, spec: "n/a" if d is None else format(d[key], spec)  # noqa: E731
        _common.emit(f"6-DOF depth keeping: {s['n']} samples ({s['n'] - s['n_success']} failed) over "
                     f"{args.horizon:g} s in 3-D currents; depth error RMS "
                     f"{num(s['depth_error_rms'], 'mean', '.4f')} m on average (95 % of runs below "
                     f"{num(s['depth_error_rms'], 'p95', '.4f')} m); largest after {0.5 * args.horizon:g} s "
                     f"{num(s['depth_error_max'], 'max', '.2e')} m; final |error| at most "
                     f"{num(s['final_depth_error'], 'max', '.2e')} m; cross-track RMS "
                     f"{num(s['cross_track_rms'], 'mean', '.2f')} m ("
                     + ("line of sight along the x axis at the set depth)" if los else
                        "a heading autopilot holds the heading)")
                     + "".join("\n" + line for line in _common.figure_lines(out)))
    return 0


def _figures6(mc, out_dir, horizon: float, steering: str) -> dict:
    """tracks.png and depth_keeping.png of the kept runs of `--dof 6 --out`: the JSON's
    `figures` and `captions`."""
    from remus_jax import plotting, sixdof

    kept = mc.tracks
    k = len(kept.status)
    runs = [(f"run {i + 1}", sixdof.Simulation6(final=kept.states[i, -1], status=kept.status[i], ts=kept.ts[i],
                                                ys=kept.states[i])) for i in range(k)]
    captions: dict = {}
    figs = _common.save_figure(plotting.plot_track3d(runs, title=f"6-DOF tracks over {horizon:g} s in sampled 3-D "
                                                     f"currents, under the depth autopilot and {steering}"),
                               out_dir / "tracks", f"Earth-frame tracks of the first {k} of {len(mc.status)} samples "
                               "(x_N, y_E, depth positive down), each from the level trim at the origin.", captions)
    figs += _common.save_figure(plotting.plot_depth_keeping(mc), out_dir / "depth_keeping",
                                f"The depth error, cross-track error and stern-plane angle against time of the first "
                                f"{k} samples, each labelled by its current.", captions)
    return {"figures": figs, "captions": captions}


#: The default of --current-vertical-dist (degrees below the horizontal).
VERTICAL_DIST = "uniform:-10,10"
