"""`remus-jax codesign`: the rudder and the autopilot designed together against tuning the
gains alone, from `rj.codesign` (docs/codesign.md)."""

from __future__ import annotations

from . import _common

#: What `--out` receives (a folder holding only these is a previous output, reused;
#: each figure as PNG and SVG).
OUTPUTS = ("codesign.json", "codesign_history.png", "codesign_tracks.png")

#: The library's names of fields that a flag of a different name sets (`remus_jax.cli._as_flag`).
FIELD_FLAGS = _common.DISTRIBUTION_FLAGS

#: The default price of the rudder effort, per autopilot: m^2/rad^2 against a line of
#: sight's squared cross-track error, dimensionless against a heading autopilot's heading error.
DEFAULT_WEIGHT = {"los": 100.0, "heading": 1.0}


def add_parser(subparsers) -> None:
    d = _common.add_command(
        subparsers, "codesign", vehicle=dict(rudder_scaling=False, current=False),
        help="rudder and autopilot gains designed together; does straight-line stability pay?",
        description="Minimise the expected closed-loop cost J = mean <e^2> + W mean <delta^2> "
        "(+ S ((a-1)^2 + (k-1)^2)) over sampled currents, e the cross-track error of line-of-sight path "
        "following (or the heading error of a heading autopilot) and delta the rudder angle, with respect to "
        "the rudder's area and arm scales a, k and the gains together: optax Adam on the parameters' "
        "logarithms, projected onto their bounds, the gradient through diffrax's checkpointed adjoint. "
        "Compared with tuning the gains alone for the nominal rudder and for the passive-stability design "
        "(remus-jax design --margin M).",
    )
    g = d.add_argument_group("control and cost")
    g.add_argument("--autopilot", choices=("los", "heading"), default="los",
                   help="los: integral line-of-sight path following along the x axis (cost: cross-track error); "
                   "heading: a heading autopilot holding heading 0 (cost: heading error). Default los.")
    g.add_argument("--weight", type=_common.nonnegative_float, default=None, metavar="W",
                   help="price of the rudder effort mean <delta^2> (rad^2): m^2/rad^2 for los (default "
                   f"{DEFAULT_WEIGHT['los']:g}), dimensionless for heading (default {DEFAULT_WEIGHT['heading']:g})")
    g.add_argument("--size-weight", type=_common.nonnegative_float, default=0.0, metavar="S",
                   help="price of the rudder change (a-1)^2 + (k-1)^2 (the model has no rudder drag). Default 0.")
    g.add_argument("--horizon", type=_common.positive_float, default=60.0, metavar="SECONDS",
                   help="closed-loop run from straight running, on the path (s). Default 60.")
    g.add_argument("--kp", type=_common.finite_float, default=None,
                   help="start value of kp (default the autopilot's, 2)")
    g.add_argument("--ki", type=_common.finite_float, default=None, help="start value of ki (1/s; default 0.2)")
    g.add_argument("--kd", type=_common.finite_float, default=None, help="start value of kd (s; default 1.5)")
    g.add_argument("--lookahead", type=_common.positive_float, default=6.0, metavar="M",
                   help="start value of the line of sight's lookahead (m). Default 6.")
    g.add_argument("--los-ki", type=_common.nonnegative_float, default=0.3, metavar="SIGMA",
                   help="start value of the integral line of sight's gain (m/s). Default 0.3.")
    g.add_argument("--free", default=None, metavar="NAMES",
                   help="comma-separated parameters to optimise together: area_scale, arm_scale, kp, ki, kd, and "
                   "for los lookahead, los_ki. Default all of them.")
    s = d.add_argument_group("samples")
    s.add_argument("--samples", type=_common.at_least(1), default=256, metavar="N",
                   help="sampled currents (>= 1). Default 256.")
    s.add_argument("--current-speed-dist", default="rayleigh:0.3", metavar="DIST",
                   help="current speed distribution (as remus-jax montecarlo's). Default rayleigh:0.3.")
    s.add_argument("--current-direction-dist", default="uniform:0,360", metavar="DIST",
                   help="current direction distribution (degrees). Default uniform:0,360.")
    s.add_argument("--disturbance", choices=("default", "none"), default="default",
                   help="initial disturbances of sway, yaw rate and heading (as remus-jax montecarlo's). "
                   "Default default.")
    s.add_argument("--seed", type=_common.integer, default=0, help="PRNG seed. Default 0.")
    o = d.add_argument_group("optimiser")
    o.add_argument("--steps", type=_common.at_least(0), default=60, metavar="K",
                   help="Adam steps per run (>= 0; three runs). Default 60.")
    o.add_argument("--learning-rate", type=_common.positive_float, default=0.05, metavar="LR",
                   help="Adam's step on the parameters' logarithms. Default 0.05.")
    o.add_argument("--margin", type=_common.nonnegative_float, default=0.05, metavar="M",
                   help="stability margin of the passive-stability design. Default 0.05.")
    out = d.add_argument_group("output")
    out.add_argument("--out", metavar="DIR", help="write " + ", ".join(OUTPUTS) + " (each figure also as SVG) here "
                     "(a new or empty folder, or a previous output of remus-jax codesign)")
    out.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    d.set_defaults(run=run)


def _progress_every(steps: int, start: str):
    every = max(1, steps // 5)

    def progress(name, step, total, cost, failed):
        if cost is None:  # a run starts
            _common.progress(f"{start}: {name}" if name == "codesign" else name)
        elif step % every == 0 or step == total:
            _common.progress(f"{name}: step {step}/{total}, J = {cost:.6g}" + (f", {failed} failed" if failed else ""))

    return progress


def run(args) -> int:
    import optax

    import remus_jax as rj
    from remus_jax.cli._distributions import parse_distribution

    vehicle, label, thrust = _common.start(args)
    speed = parse_distribution(args.current_speed_dist, "speed")
    direction = parse_distribution(args.current_direction_dist, "direction")
    gains = {k: getattr(args, k) for k in ("kp", "ki", "kd") if getattr(args, k) is not None}
    pilot = rj.HeadingAutopilot(**gains)
    if args.autopilot == "los":
        controller = rj.LineOfSight(lookahead=args.lookahead, ki=args.los_ki, autopilot=pilot)
    else:
        controller = pilot
    from remus_jax._control._codesign import _check_free

    names = tuple(rj.codesign_parameters(vehicle, controller))
    # checked here, before the currents are sampled (a compiled program): a wrong name is one line at once
    free = names if args.free is None else _check_free([n.strip() for n in args.free.split(",") if n.strip()], names)
    weight = DEFAULT_WEIGHT[args.autopilot] if args.weight is None else args.weight
    out_dir = _common.output_folder(args.out, "codesign", OUTPUTS) if args.out else None

    currents = rj.sample_currents(args.seed, args.samples, speed, direction)
    U0 = float(rj.forward_speed(vehicle, thrust))
    disturbances = rj.sample_disturbances(args.seed, args.samples, U0, args.disturbance)
    start = f"{args.samples} sampled currents, {args.steps} steps per run (the first step compiles)"
    result = rj.codesign(vehicle, thrust, controller, currents, t1=args.horizon, weight=weight,
                         size_weight=args.size_weight, steps=args.steps, optimiser=optax.adam(args.learning_rate),
                         free=free, margin=args.margin, disturbances=disturbances,
                         progress=_progress_every(args.steps, start))
    out = _common.identity(args, label)
    out.update(autopilot=args.autopilot, current_speed_dist=speed.to_text(),
               current_direction_dist=direction.to_text(), disturbance=args.disturbance, seed=args.seed,
               learning_rate=args.learning_rate, **result.to_dict())
    if out_dir is not None:
        from remus_jax import plotting

        captions = {}
        figures = _common.save_figure(
            plotting.plot_codesign_history(result), out_dir / "codesign_history",
            f"The closed-loop cost J of every Adam step ({args.steps} per run) of the three runs: the gains alone for "
            f"the nominal rudder, the gains alone for the passive-stable rudder (margin {args.margin:g}), and the "
            f"rudder and the gains together; each run's returned iterate marked.", captions)
        _common.progress("tracks before and after")
        k = min(args.samples, 20)
        first = rj.Current(speed=currents.speed[:k], direction=currents.direction[:k])
        runs = {}
        for name, params in (("nominal rudder, start gains", rj.codesign_parameters(vehicle, controller)),
                             ("co-designed", result.codesign.params)):
            v, c = rj.apply_codesign(params, vehicle, controller)
            y0 = _starts(rj, v, thrust, c, disturbances[:k])
            runs[name] = rj.simulate_closed_loop(v, thrust, c, y0, args.horizon, current=first)
        fig = plotting.plot_codesign_tracks(runs, cross_track=args.autopilot == "los")
        error = "cross-track error" if args.autopilot == "los" else "heading error"
        figures += _common.save_figure(
            fig, out_dir / "codesign_tracks",
            f"The first {k} sampled currents, closed loop over {args.horizon:g} s, before (the nominal rudder, the "
            f"start gains) and after the co-design: the tracks, the {error} and the rudder angle against time.",
            captions)
        out.update(figures=figures, captions=captions)
        out["json_file"] = str(out_dir / "codesign.json")
        (out_dir / "codesign.json").write_text(_common.json_text(out))
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit(format_summary(out))
    return 0


def _starts(rj, vehicle, thrust, controller, disturbances):
    """The samples' initial states as the cost has them: straight running on the path (or
    at the set heading), disturbed."""
    import numpy as np

    d = np.asarray(disturbances)
    y0 = np.zeros((d.shape[0], 6))
    y0[:, 0] = float(rj.forward_speed(vehicle, thrust))
    y0[:, 1], y0[:, 2] = d[:, 0], d[:, 1]
    x0, y0_track, course = controller.intended_track()  # the controller's own track (a heading's: the origin)
    y0[:, 3], y0[:, 4], y0[:, 5] = float(x0), float(y0_track), float(course) + d[:, 2]
    return y0


_TITLES = {"codesign": "rudder and gains together", "gains_only": "gains alone, nominal rudder",
           "passive_stable": "gains alone, passive-stable rudder"}


def format_summary(d: dict) -> str:
    s = d["settings"]
    lines = [f"vehicle      {d['vehicle']}, autopilot {d['autopilot']}, {s['samples']} currents "
             f"({d['current_speed_dist']}, {d['current_direction_dist']} deg), {s['t1']:g} s, weight {s['weight']:g}, "
             f"size weight {s['size_weight']:g}"]
    for name, r in d["runs"].items():
        p, c = r["params"], r["cost"]
        gains = ", ".join(f"{k} {v:.4g}" for k, v in p.items() if k not in ("area_scale", "arm_scale"))
        failed = f", {c['failed']} of {c['samples']} samples failed" if c["failed"] else ""
        lines += [
            f"{_TITLES[name]:<36} J {c['cost']:.6g} (tracking {c['tracking']:.4g}, effort {c['effort']:.4g} rad^2, "
            f"size {c['size']:.4g}){failed}",
            f"{'':<36} area x{p['area_scale']:.4f}, arm x{p['arm_scale']:.4f}, {gains}",
            f"{'':<36} stability margin {r['stability_margin']:+.4f} "
            f"({'straight-line stable' if r['straight_line_stable'] else 'unstable'}); J at the start "
            f"{r['start_cost']['cost']:.6g}",
        ]
    a = d["answer"]
    verdict = "pays" if a["stability_pays"] else "does not pay"
    lines.append(f"answer       passive straight-line stability {verdict}: the passive-stable rudder with tuned gains "
                 f"costs {abs(a['saving_passive_vs_gains_only']):.1%} {'less' if a['stability_pays'] else 'more'} "
                 f"than the nominal rudder with tuned gains; the co-design {a['codesign_vs_gains_only']:.1%} less, "
                 f"and is {'straight-line stable' if a['codesign_straight_line_stable'] else 'straight-line unstable'} "
                 f"(margin {a['codesign_stability_margin']:+.4f})")
    lines += _common.figure_lines(d) + ([f"wrote {d['json_file']}"] if "json_file" in d else [])
    return "\n".join(lines)
