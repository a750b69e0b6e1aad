"""`remus-jax portrait`: `rj.phase_portrait` over sampled initial states, its summary, and
the figures of Fig. 11 and Fig. 12."""

from __future__ import annotations

from . import _common, analyse

#: The figures `--out` receives, each as PNG and SVG (`_common.save_figure`).
FIGURES = ("portrait", "portrait_3d", "settling", "current")
#: The per-state results `--out` receives (`STATE_COLUMNS`).
STATES_FILE = "states.csv"
#: What `--out` receives (a folder holding only these is a previous output, reused).
OUTPUTS = tuple(f"{name}.{ext}" for name in FIGURES for ext in _common.FIGURE_FORMATS) + (STATES_FILE,)
#: The columns of states.csv, one row per initial state in the order sampled, and their units.
STATE_COLUMNS = (("u_initial", "m/s"), ("v_initial", "m/s"), ("r_initial", "rad/s"),
                 ("u_final", "m/s"), ("v_final", "m/s"), ("r_final", "rad/s"),
                 ("fate", "index into the JSON's equilibria; -1 none, -2 failed"),
                 ("label", "the equilibrium's label, none or failed"),
                 ("t_settled", "s; nan where the trajectory did not settle"),
                 ("status", "remus_jax.Status code"), ("status_name", "its name"))
#: The library's names of the fields the --current-file options set (the errors name the flags).
FIELD_FLAGS = {"t0": "--current-time-offset", "start": "--x0/--y0/--psi0", "tol": "--tol"}
#: The default --tol (per unit U0) of a --current-file portrait. In a field that varies
#: in space the turns are no fixed points of the relative state (u, v, r): the field's
#: gradient along the turn moves them by about the gradient times the turn's size (in the
#: example vortex at 448 m from its centre, |grad c| 6.7e-4 1/s, by up to 5.5e-4 U0), past
#: the library's calm-water 1e-4, while the equilibria lie about 0.33 U0 apart. 1e-2 holds
#: gradients some ten times the example's and stays far below half that distance
#: (docs/currents.md, "Portraits and manoeuvres in a current").
FIELD_TOL = 1e-2
#: The options that place the trajectories in a --current-file field, by attribute.
FILE_OPTIONS = (("--current-time-offset", "current_time_offset"), ("--x0", "x0"), ("--y0", "y0"), ("--psi0", "psi0"))


def add_parser(subparsers) -> None:
    pp = _common.add_command(
        subparsers, "portrait", vehicle={},
        help="phase portrait over many initial states: basins, the stable manifold, currents (Fig. 11, 12)",
        description="Integrates N initial relative states (u, v, r), uniform in a box symmetric in v and "
        "r (u/U0 in [0.1, 1.5], v/U0 and r/U0 in [-0.5, 0.5]), over T1 seconds, classifies which "
        "equilibrium each reaches, and reports the basin fractions. With --out, draws the portrait "
        "in three projections and in 3-D with the saddle's stable manifold Ws, and with a current "
        "the ground-referenced velocities and the drifting paths (Fig. 12). With --current-file, in a gridded "
        "field read from a NetCDF file or Zarr store: every trajectory in the full state from (--x0, --y0, --psi0) "
        "at --current-time-offset, its fate classified from its final relative state.",
    )
    g = pp.add_argument_group("portrait")
    g.add_argument("--n", "--samples", dest="n", type=_common.at_least(1), default=10_000, metavar="N",
                   help="number of initial states (>= 1; --samples is the same, as in remus-jax montecarlo). "
                   "Default 10000.")
    g.add_argument("--t1", "--horizon", dest="t1", type=_common.positive_float, default=100.0, metavar="SECONDS",
                   help="horizon (s, > 0; --horizon is the same, as in remus-jax montecarlo). Default 100.")
    g.add_argument("--grid", action="store_true", help="a regular grid (about N points) instead of a random sample")
    g.add_argument("--box", type=_common.box, default=None, metavar="UMIN,UMAX,VMIN,VMAX,RMIN,RMAX",
                   help="box of initial states per unit U0 (r in 1/m); a negative first value works as "
                   "'--box -0.2,...' or '--box=-0.2,...'. Default 0.1,1.5,-0.5,0.5,-0.5,0.5")
    g.add_argument("--seed", type=_common.integer, default=0, help="seed of the random sample. Default 0.")
    g.add_argument("--tol", type=_common.positive_float, default=None, metavar="TOL",
                   help="a trajectory has reached an equilibrium when its final relative state (u, v, r) is within "
                   "TOL of it (max norm, per unit U0; r in 1/m): > 0 and below half the smallest distance between "
                   f"the equilibria. Default 1e-4 (calm water's fixed points), {FIELD_TOL:g} with --current-file (in "
                   "a field varying in space the turns drift about their calm-water states; docs/currents.md)")
    g.add_argument("--trajectories", type=_common.at_least(0), default=120, metavar="K",
                   help="trajectories drawn with --out (>= 0). Default 120.")
    g.add_argument("--devices", type=_common.at_least(1), default=None, metavar="N",
                   help=_common.devices_help("the chunks"))
    g.add_argument("--float32", action="store_true",
                   help="integrate the portrait in single precision at rtol 1e-6 (faster without the "
                   "linear tails, about as fast with them; final states within 2e-6 of float64's): enough to "
                   "classify fates. Default float64.")
    g.add_argument("--no-linear-tail", dest="linear_tail", action="store_false",
                   help="step every trajectory to T1 instead of finishing it in closed form once it is inside the "
                   "linear neighbourhood of a stable equilibrium (slower, and near the turning equilibria less "
                   "accurate: docs/portraits.md)")
    c = pp.add_argument_group("current file")
    c.add_argument("--current-file", metavar="FIELD", default=None,
                   help="a gridded current (NetCDF .nc or Zarr .zarr, CF u/v: docs/currents.md) that every trajectory "
                   "is integrated through, in the full state (u_r, v_r, r, x, y, psi) with Eq. 2's terms; not with "
                   "--current-speed")
    c.add_argument("--current-time-offset", type=_common.finite_float, default=None, metavar="S",
                   help="the start time, seconds after the file's first time (its time origin). Default 0.")
    _common.add_edge_option(c)
    c.add_argument("--x0", type=_common.finite_float, default=None, metavar="M",
                   help="the start's north position in the field's frame (m). Default 0.")
    c.add_argument("--y0", type=_common.finite_float, default=None, metavar="M",
                   help="the start's east position in the field's frame (m). Default 0.")
    c.add_argument("--psi0", type=_common.finite_float, default=None, metavar="DEG",
                   help="the start's heading (degrees from north towards east). Default 0.")
    o = pp.add_argument_group("output")
    o.add_argument("--out", metavar="DIR", help="write the figures " + ", ".join(FIGURES[:3]) + " (and " + FIGURES[3] +
                   " with a current), each as PNG and SVG, and " + STATES_FILE + " (one row per initial state: "
                   "initial and final state, fate, settling time, status) here (a new or empty folder, or a previous "
                   "output of remus-jax portrait)")
    o.add_argument("--json", action="store_true", help="print one JSON summary object (the per-state results are "
                   "in DIR/" + STATES_FILE + ")")
    pp.set_defaults(run=run)


def run(args) -> int:
    import time

    import jax.numpy as jnp

    import remus_jax as rj

    vehicle, label, thrust = _common.start(args, cpu_devices=args.devices or _common.default_cpu_devices())
    current = _common.current(args)
    field, place = file_current(args, current)
    U0 = float(rj.forward_speed(vehicle, thrust))
    initial = rj.sample_box(args.n, U0, rj.tables.DEFAULT_BOX if args.box is None else args.box, seed=args.seed,
                            grid=args.grid)
    devices = _common.devices(args.devices)
    out_dir = _common.output_folder(args.out, "portrait", OUTPUTS) if args.out else None
    start = time.perf_counter()

    def progress(done, total):
        _common.progress(f"integrated {done}/{total} initial states")

    precision = dict(dtype=jnp.float32, method=rj.Lanes(rtol=1e-6, atol=1e-8)) if args.float32 else {}
    if field is not None:
        precision.update(current=field, start=place["start"], t0=place["t0"])
    tol = check_tol(args, field)
    result = rj.phase_portrait(vehicle, thrust, initial, t1=args.t1, tol=tol, progress=progress, devices=devices,
                               tails=args.linear_tail and field is None, **precision)
    out = _common.identity(args, label)
    out.update(U0=_common.speed(args, vehicle, thrust), thrust=float(thrust))  # the speed asked for
    out.update(result.summary())
    out.update(wall_s=time.perf_counter() - start, dtype="float32" if args.float32 else "float64",
               devices=len(devices), linear_tail=bool(result.tails), tol=tol,
               offset_from_equilibria=offsets(result, U0))
    if field is not None:
        out["current_file"] = dict(path=str(args.current_file), states=result.states, x0=place["start"][0],
                                   y0=place["start"][1], psi0_deg=args.psi0 or 0.0, t0=place["t0"],
                                   time_origin=None if field.time_origin is None else str(field.time_origin),
                                   edge=field.edge)
    turns = []
    if current is not None:
        # What a current does to the turning circles is the analysis's (drift per turn, Eq. 18).
        analysis = rj.analyse(vehicle, thrust, current=current).to_dict()
        turns = analyse.stable_turns(analysis)
        # The key scripts read: the ground-referenced velocities circle at radius Uc (docs/theory.md, Eq. 18).
        out["current"] = dict(analysis["current"], limit_cycle_radius=analysis["current"]["speed"])
    if out_dir is not None:
        out["states_file"] = str(write_states(result, out_dir / STATES_FILE))
        captions = {}
        out["figures"] = _figures(args, vehicle, thrust, current, initial, result, U0, out_dir, captions, field,
                                  place)
        out["captions"] = captions
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit(format_summary(out, args.t1, turns))
    return 0


def check_tol(args, field) -> float:
    """The classification's tolerance (per unit U0): --tol, else the library's 1e-4, or
    `FIELD_TOL` with --current-file. `rj.phase_portrait` checks its rule (below half the
    smallest distance between the equilibria; the error names --tol: `FIELD_FLAGS`)."""
    return args.tol if args.tol is not None else FIELD_TOL if field is not None else 1e-4


def offsets(result, U0: float) -> dict:
    """For each equilibrium, the largest distance (max norm, per unit U0) of the final
    relative states classified as reaching it (None where none did): 0 to rounding at a
    fixed point the trajectories converge to, larger in a field where the turn drifts about
    its calm-water state."""
    import numpy as np

    final, fate = np.asarray(result.final), np.asarray(result.fate)
    out = {}
    for i, (label, e) in enumerate(zip(result.labels, result.equilibria)):
        mine = final[fate == i]
        out[label] = None if not len(mine) else float(np.max(np.abs(mine - np.asarray(e.state))) / U0)
    return out


def file_current(args, current):
    """The --current-file field (`remus_jax.currents.open_current`; its errors name the flag
    and the variable) and where the trajectories start in it, `{"start": (x0, y0, psi0
    rad), "t0": s}`; `(None, None)` without the flag, whose placing options are then
    refused, as is the flag together with --current-speed."""
    import math

    import remus_jax as rj

    if args.current_file is None:
        for flag, attr in FILE_OPTIONS:
            if getattr(args, attr) is not None:
                raise rj.ParameterError(flag, "places the trajectories in a --current-file field: give --current-file")
        _common.open_field(args, time_field="t0", t_start=0.0, t_end=0.0)  # --edge refused without the file
        return None, None
    if current is not None:
        raise rj.ParameterError("--current-file", "is a current of its own: give it or --current-speed, not both")
    t0 = args.current_time_offset or 0.0
    field = _common.open_field(args, time_field="t0", t_start=t0, t_end=t0 + args.t1,
                               start=(args.x0 or 0.0, args.y0 or 0.0), start_field="--x0, --y0")
    start = (args.x0 or 0.0, args.y0 or 0.0, math.radians(args.psi0 or 0.0))
    return field, {"start": start, "t0": t0}


def write_states(result, path):
    """The per-state results of a `PhasePortrait` as CSV (`STATE_COLUMNS`, a header line
    first); floats with all their digits, so the file reads back to the same numbers."""
    import csv
    import io

    import numpy as np

    import remus_jax as rj

    names = list(result.labels) + ["failed", "none"]  # fate -2: failed, -1: none
    settled = np.full(len(result.fate), np.nan) if result.t_settled is None else np.asarray(result.t_settled)

    def rows():
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([c for c, _ in STATE_COLUMNS])
        for a, b, fate, t, status in zip(np.asarray(result.initial).tolist(), np.asarray(result.final).tolist(),
                                         np.asarray(result.fate).tolist(), settled.tolist(),
                                         np.asarray(result.status).tolist()):
            w.writerow([*map(repr, a), *map(repr, b), fate, names[fate], repr(t), status,
                        rj.Status(status).name])
            if buf.tell() > 1 << 16:
                yield buf.getvalue()
                buf.seek(0)
                buf.truncate()
        yield buf.getvalue()

    _common.write_file(path, rows())
    return path


def _fractions(result) -> str:
    return ", ".join(f"{k} {v:.1%}" for k, v in result.basin_fractions.items() if v > 0)


def _figures(args, vehicle, thrust, current, initial, result, U0, out_dir, captions, field=None,
             place=None) -> list[str]:
    import numpy as np

    import remus_jax as rj
    from remus_jax import plotting

    k = min(args.trajectories, args.n)
    figures = []
    trajs = None
    if k:
        _common.progress(f"integrating {k} trajectories to draw")
        if field is None:
            trajs = np.asarray(rj.simulate(vehicle, thrust, initial[:k], np.linspace(0, args.t1, 400)).ys)
        else:  # in the field, in the full state from the start; the relative states drawn
            paths = _field_paths(vehicle, thrust, field, place, initial[:k], args.t1)
            trajs = paths[..., :3]
    try:
        _common.progress("stable manifold of x0")
        box = np.array(rj.tables.DEFAULT_BOX) * U0
        box[0] = (0.0, 2.0 * U0)
        manifold = rj.stable_manifold(vehicle, thrust, box)
    except rj.ParameterError:
        manifold = None  # x0 is not a saddle with a 2-D stable manifold
    n = len(result.fate)
    ws = "; the stable manifold Ws of x0 divides the basins" if manifold is not None else ""
    figures += _common.save_figure(
        plotting.plot_portrait(result, trajectories=trajs, manifold=manifold), out_dir / "portrait",
        f"Phase portrait in three projections (u-v, u-r, v-r): {n} initial states coloured by the equilibrium they "
        f"reach within {args.t1:g} s ({_fractions(result)}), {k} of their trajectories, the saddle x0 (open) and "
        f"the stable turning equilibria (filled){ws} (seen edge-on in the v-r panel).", captions)
    figures += _common.save_figure(
        plotting.plot_portrait_3d(result, trajectories=trajs, manifold=manifold), out_dir / "portrait_3d",
        f"The phase portrait in 3-D: {k} trajectories coloured by fate and the equilibria"
        + (", with the stable manifold Ws of x0 as a surface." if manifold is not None else "."), captions)
    if result.t_settled is not None and np.any(np.isfinite(result.t_settled)):
        t = np.asarray(result.t_settled)[np.isfinite(result.t_settled)]
        figures += _common.save_figure(
            plotting.plot_settling(result), out_dir / "settling",
            f"When each trajectory came close enough to its stable equilibrium for the linear tail to finish it: "
            f"{t.size} of {n} settled, after a median {np.median(t):.1f} s (at most {np.max(t):.1f} s).", captions)
    if field is not None and k:
        m = min(6, k)
        tracks = {f"initial state {i}": paths[i, :, 3:5] for i in range(m)}
        figures += _common.save_figure(
            plotting.plot_current_field(field, place["t0"], tracks=tracks), out_dir / "current",
            f"The field of {args.current_file} at {place['t0']:g} s with the earth-frame paths of {m} of the "
            f"trajectories over {args.t1:g} s from ({place['start'][0]:g} m, {place['start'][1]:g} m).", captions)
    if current is not None:
        _common.progress("trajectories in the current")
        m = min(6, args.n)
        y6 = np.concatenate([initial[:m], np.zeros((m, 3))], axis=1)
        periods = [e.turning_circle.period for e in result.equilibria if e.turning_circle]
        ts = np.linspace(0, max(args.t1, 3 * max(periods, default=0)), 1500)
        ys = np.asarray(rj.simulate(vehicle, thrust, y6, ts, current=current).ys)
        figures += _common.save_figure(
            plotting.plot_current(ts, ys, current, result.equilibria), out_dir / "current",
            f"In the current of {args.current_speed:g} m/s towards {args.current_direction:g} deg: the "
            f"ground-referenced body velocities (u, v) of {m} trajectories over {ts[-1]:.0f} s, which circle at radius "
            f"Uc about the calm-water turning equilibria (dashed), and their earth-frame paths, turning circles "
            f"drifting with the current (Fig. 12).", captions)
    return figures


def _field_paths(vehicle, thrust, field, place, initial, t1):
    """The trajectories of `initial` (k, 3) in `field` from the start, saved at 400 times
    over [t0, t0 + t1]: (k, 400, 6) (NaN where a trajectory failed)."""
    import numpy as np

    import remus_jax as rj

    y6 = np.concatenate([initial, np.broadcast_to(place["start"], (len(initial), 3))], axis=1)
    return np.asarray(rj.simulate(vehicle, thrust, y6, np.linspace(place["t0"], place["t0"] + t1, 400),
                                  current=field).ys)


def format_summary(out: dict, t1: float, turns: list[str]) -> str:
    lines = [f"vehicle {out['vehicle']}: {out['n']} initial states over {t1:g} s in {out['wall_s']:.2f} s"]
    lines += [f"  -> {k:<16} {v:8.4f}" for k, v in out["basin_fractions"].items() if k != "failed"]
    lines.append(f"  failed trajectories: {out['failed']}")
    settled = {k: v for k, v in out["settling_s"].items() if v is not None}
    if settled:
        lines.append("  settled (linear tail) after " + ", ".join(
            f"{k}: median {v['median']:.1f} s, max {v['max']:.1f} s" for k, v in settled.items()))
    if "current" in out:
        c = out["current"]
        lines.append(f"current {c['speed']:g} m/s: limit cycles of radius {c['limit_cycle_radius']:g} m/s; drift per turn "
                     + ", ".join(f"{d:.4f} m ({side})" for side, d in zip(turns, c["drift_per_turn"])))
    if "current_file" in out:
        c = out["current_file"]
        lines.append(f"in the field of {c['path']}: the full state from ({c['x0']:g} m, {c['y0']:g} m, "
                     f"{c['psi0_deg']:g} deg) at {c['t0']:g} s")
        reached = {k: v for k, v in out["offset_from_equilibria"].items() if v is not None}
        lines.append(f"  fates: final relative state within --tol {out['tol']:g} (per unit U0) of an equilibrium; "
                     + ("in the field they lie up to " + ", ".join(f"{v:.2g} from {k}" for k, v in reached.items())
                        + " (the turns drift about their calm-water states)" if reached else "none reached one"))
    if "states_file" in out:
        lines.append(f"wrote {out['states_file']}: the fate of each initial state (columns: docs/usage.md)")
    lines += _common.figure_lines(out)
    return "\n".join(lines)
