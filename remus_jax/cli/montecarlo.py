"""`remus-jax montecarlo`: `rj.run_montecarlo` for the nominal rudder and a changed one on
the same samples, their summaries and figures.

`--json` prints the run's settings at the top level and each design's summary under
`designs` ({name: summary}); the top level also keeps, for scripts written before, the
statistics of the design named by `design` (the last one run). docs/usage.md lists the keys.
"""

from __future__ import annotations

from . import _common

#: What `--out` receives (a folder holding only these is a previous output, reused;
#: the library's store check refuses a store of another configuration).
OUTPUTS = ("*.zarr", "summary.json", "tracks.png", "histograms.png", "deviation.png")


def add_parser(subparsers) -> None:
    mcp = subparsers.add_parser(
        "montecarlo",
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
        epilog=_common.EPILOG,
    )
    _common.add_vehicle_options(mcp, current=False)
    g = mcp.add_argument_group("samples")
    g.add_argument("--samples", type=_common.at_least(1), default=10_000, help="number of samples (>= 1). Default 10000.")
    g.add_argument("--current-speed-dist", default="rayleigh:0.5", metavar="DIST",
                   help="fixed:S, uniform:A,B, rayleigh:MEAN or lognormal:MEDIAN,SIGMA (m/s). Default rayleigh:0.5")
    g.add_argument("--current-direction-dist", default="uniform:0,360", metavar="DIST",
                   help="fixed:D, uniform:A,B or vonmises:MEAN,KAPPA (degrees towards). Default uniform:0,360")
    g.add_argument("--disturbance", default="default", metavar="KIND",
                   help="the initial disturbance of (v_r, r, psi) around x0 of each sample: 'default', normal with "
                   "standard deviations 0.02 U0 (v_r), 0.02 U0 (r, 1/m) and 2 degrees (psi) "
                   "(remus_jax.DEFAULT_DISTURBANCE); 'none', every sample starts exactly at x0. Default: default")
    g.add_argument("--horizon", type=_common.positive_float, default=300.0, metavar="SECONDS",
                   help="how long each sample is integrated (s, > 0): the final position, the time inside the "
                   "corridor and the deviations are of its track over [0, SECONDS]. Default 300.")
    g.add_argument("--corridor", type=_common.positive_float, default=10.0, metavar="M",
                   help="corridor half-width about the intended track, the earth x axis (m, > 0). Default 10.")
    g.add_argument("--current-variation", default="steady", metavar="MODEL",
                   help="steady, or gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG (a slowly varying current; "
                   "see docs/montecarlo.md for what it neglects). Default steady.")
    g.add_argument("--seed", type=_common.integer, default=0, help="PRNG seed. Default 0.")
    r = mcp.add_argument_group("run")
    r.add_argument("--devices", type=_common.at_least(1), default=None, metavar="N",
                   help=_common.devices_help("each chunk") + " With --distributed: per process.")
    r.add_argument("--group", type=_common.at_least(1), default=2048, metavar="G",
                   help="samples integrated as one system (one shared step size; >= 1). Default 2048.")
    r.add_argument("--chunk", type=_common.at_least(1), default=8192, metavar="C",
                   help="samples per chunk (a multiple of G; the unit of storage and resume). Default 8192.")
    r.add_argument("--distributed", action="store_true",
                   help="several processes (hosts): call jax.distributed.initialize() first; run the same command "
                   "in every process. The settings below default to the cluster's (SLURM, ...) or JAX_* variables.")
    r.add_argument("--coordinator", metavar="HOST:PORT", default=None, help="with --distributed: process 0's address")
    r.add_argument("--num-processes", type=_common.at_least(1), default=None, metavar="N", help="with --distributed")
    r.add_argument("--process-id", type=_common.at_least(0), default=None, metavar="I", help="with --distributed")
    o = mcp.add_argument_group("output")
    o.add_argument("--out", metavar="DIR", help="store the samples (DIR/<design>.zarr, resumable) and write "
                   "summary.json (what --json prints), tracks.png, histograms.png and deviation.png here (a new or "
                   "empty folder, or a previous output of remus-jax montecarlo)")
    o.add_argument("--json", action="store_true", help="print one JSON object: the settings, and 'designs' "
                   "with each design's summary")
    mcp.set_defaults(run=run)


def run(args) -> int:
    import re
    import time

    import remus_jax as rj

    if args.distributed:
        _common.start_distributed(args)  # before anything else starts JAX's backends
    _common.start_jax(cpu_devices=args.devices or _common.default_cpu_devices())
    base, label = _common.base_vehicle(args)
    thrust = _common.thrust(args, base)
    speed = rj.parse_distribution(args.current_speed_dist, "speed")
    direction = rj.parse_distribution(args.current_direction_dist, "direction")
    variation = rj.parse_current_variation(args.current_variation)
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

        def report(done, total, samples_done, name=name, start=start):
            if done == 1 and name == "nominal":  # after run_montecarlo has checked its input: errors stay one line
                _common.progress(f"{args.samples} samples per design on {where}")
            bar = "#" * round(20 * done / total)
            _common.progress(f"{name}: [{bar:<20}] chunk {done}/{total} ({samples_done}/{args.samples} samples, "
                             f"{time.perf_counter() - start:.1f} s)")

        r = rj.run_montecarlo(
            vehicle, thrust, args.samples, speed=speed, direction=direction, disturbance=args.disturbance,
            variation=variation, horizon=args.horizon, corridor=args.corridor, seed=args.seed, group=args.group,
            chunk=args.chunk, devices=devices, store=store, progress=report,
            keep_tracks=min(100, args.samples, args.group) if out_dir else 0,
        )
        if r.resumed_chunks:
            _common.progress(f"{name}: {len(r.resumed_chunks)} finished chunk(s) read back from {store}")
        results[name] = r
        summaries[name] = dict(r.summary(), wall_s=time.perf_counter() - start, resumed_chunks=len(r.resumed_chunks),
                               store=None if store is None else str(store))
    out = _common.identity(args, label)
    out.update(thrust=float(thrust), samples=args.samples, seed=args.seed,
               current_speed_dist=args.current_speed_dist, current_direction_dist=args.current_direction_dist,
               current_variation=args.current_variation, disturbance=args.disturbance, horizon=args.horizon,
               corridor=args.corridor, group=args.group, chunk=args.chunk, devices=len(devices),
               processes=processes)
    # Kept for the scripts that read them: the statistics of the design named by `design`
    # (the last one run: the changed rudder when one is given) at the top level, as before.
    last = list(summaries)[-1]
    out.update({k: v for k, v in summaries[last].items() if k not in out}, design=last, designs=summaries)
    if out_dir is not None and index == 0:  # several processes: process 0 writes
        import json

        from remus_jax import plotting

        figs = plotting.save(plotting.plot_track_fans(results), out_dir / "tracks")
        figs += plotting.save(plotting.plot_montecarlo_histograms(results), out_dir / "histograms")
        figs += plotting.save(plotting.plot_deviation_profile(results), out_dir / "deviation")
        out["figures"] = figs
        (out_dir / "summary.json").write_text(json.dumps(out, indent=2))
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit("\n".join(format_design(name, s) for name, s in summaries.items()))
    return 0


def format_design(name: str, s: dict) -> str:
    """One line per design from its summary (`MonteCarloResult.summary()` and the run's keys)."""
    def num(x, spec):
        return "n/a" if x is None else format(x, spec)  # None: no successful sample

    fx, fy = s["mean_final_position"]
    line = (f"{name}: {s['samples']} samples ({s['failed']} failed) in {s['wall_s']:.1f} s; "
            f"mean final position ({num(fx, '.2f')}, {num(fy, '.2f')}) m; inside the +-{s['corridor_half_width']:g} m "
            f"corridor {num(s['corridor_fraction']['mean'], '.1%')}; circling (a full turn or more) "
            f"{num(s['circling_fraction']['mean'], '.1%')}, {num(s['turns']['mean'], '.1f')} turns on average; "
            f"deviation from a straight line {num(s['line_deviation']['mean'], '.2f')} m "
            f"(of the {s['line_deviation_not_circling']['samples']} not circling: "
            f"{num(s['line_deviation_not_circling']['mean'], '.2f')} m; a circling track's is its loops' size)")
    # Further statistics of the summary (e.g. distances) print here as the library reports them.
    return line
