"""`remus-jax simulate`: one run of the vehicle (`rj.simulate`), its time series as CSV.

The CSV (docs/usage.md, "A simulated run as CSV") has a header line and one row per
sample time t = 0, dt, 2 dt, ... up to t1: `t, x, y, psi, u, v, r, rudder_deg, u_water,
v_water` in s, m, m, rad, m/s, m/s, rad/s, deg, m/s, m/s. `u`, `v` are the body-frame
velocities over ground (what a DVL in bottom lock measures), `u_water`, `v_water` those
relative to the water (the model's state); in calm water the two pairs are equal. This
is the format a later identification feature reads (`t, x, y, psi` required).
"""

from __future__ import annotations

import argparse
import math
import sys

from . import _common

#: The CSV's columns, in order, with their units.
COLUMNS = (("t", "s"), ("x", "m"), ("y", "m"), ("psi", "rad"), ("u", "m/s"), ("v", "m/s"), ("r", "rad/s"),
           ("rudder_deg", "deg"), ("u_water", "m/s"), ("v_water", "m/s"))
#: The most rows one run may write (about 2 GB of CSV).
MAX_ROWS = 10**7
#: The default step budget per second of simulated time (at least `MIN_STEPS`): a
#: full-rudder turn of the REMUS takes about 4 steps per second at rtol 1e-8.
STEPS_PER_SECOND = 100
MIN_STEPS = 100_000


def triple(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers U,V,R separated by commas (got {text!r})")
    return tuple(_common.finite_float(x) for x in parts)


def add_parser(subparsers) -> None:
    p = _common.add_command(
        subparsers, "simulate", vehicle={},
        help="one run of the vehicle: its time series (t, x, y, psi, u, v, r, rudder) as CSV",
        description="Integrates the full horizontal-plane model (Eq. 11 with the rudder, Eq. 16, and a steady "
        "current) from an initial state, by default straight running at x0 from the origin along the earth x "
        "axis, with the rudder held at --rudder degrees (optionally from --rudder-step seconds on, zero before), "
        "and writes the states every --dt seconds up to --t1 as CSV with a header line: t (s), x, y (m, earth "
        "frame), psi (rad, heading, not wrapped), u, v (m/s, body frame, over ground), r (rad/s), rudder_deg "
        "(deg; positive turns to port), u_water, v_water (m/s, body frame, relative to the water; equal to u, v "
        "in calm water). Without --out the CSV goes to stdout.",
    )
    g = p.add_argument_group("run")
    g.add_argument("--rudder", type=_common.finite_float, default=0.0, metavar="DEG",
                   help="rudder angle (deg, within the maximum deflection; positive turns to port). Default 0.")
    g.add_argument("--rudder-step", type=_common.nonnegative_float, default=None, metavar="SECONDS",
                   help="hold the rudder at 0 until this time (s, >= 0, < --t1), then at --rudder (a step). "
                   "Default: --rudder from the start.")
    g.add_argument("--initial", type=triple, default=None, metavar="U,V,R",
                   help="initial velocities relative to the water (u m/s, v m/s, r rad/s). Default x0 = (U0, 0, 0), "
                   "straight running.")
    g.add_argument("--perturb", type=triple, default=(0.0, 0.0, 0.0), metavar="DU,DV,DR",
                   help="added to the initial velocities (m/s, m/s, rad/s): a disturbed straight run. Default 0,0,0.")
    g.add_argument("--position", type=_common.pair, default=(0.0, 0.0), metavar="X,Y",
                   help="initial position in the earth frame (m). Default 0,0.")
    g.add_argument("--heading", type=_common.finite_float, default=0.0, metavar="DEG",
                   help="initial heading psi (deg from the earth x axis). Default 0.")
    g.add_argument("--t1", "--horizon", dest="t1", type=_common.positive_float, default=60.0, metavar="SECONDS",
                   help="duration (s, > 0). Default 60.")
    g.add_argument("--dt", type=_common.positive_float, default=0.1, metavar="SECONDS",
                   help=f"sample interval (s, > 0, <= --t1; at most {MAX_ROWS:.0e} rows). Default 0.1.")
    s = p.add_argument_group("integrator (diffrax Tsit5, adaptive steps)")
    s.add_argument("--rtol", type=_common.positive_float, default=1e-8, help="relative tolerance. Default 1e-8.")
    s.add_argument("--atol", type=_common.positive_float, default=1e-10, help="absolute tolerance. Default 1e-10.")
    s.add_argument("--max-steps", type=_common.at_least(1), default=None, metavar="N",
                   help=f"step budget (>= 1). Default {STEPS_PER_SECOND} per second of --t1, at least {MIN_STEPS}.")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="FILE.csv", help="write the CSV to this file (its folder must exist; an "
                   "existing file is replaced only with --force). Default: the CSV on stdout.")
    o.add_argument("--force", action="store_true", help="replace an existing --out file")
    o.add_argument("--json", action="store_true", help="with --out: print one JSON summary object (the file, the "
                   "settings, the columns and units, the final state)")
    p.set_defaults(run=run)


def sample_times(t1: float, dt: float):
    """The sample times k dt, k = 0 .. floor(t1 / dt) (t1 itself the last when it is a
    multiple of dt to rounding), each rounded to 15 significant digits (3 x 0.1 s is
    0.3 s, not 0.30000000000000004 s); refuses more than `MAX_ROWS`."""
    import numpy as np

    from remus_jax import ParameterError

    if dt > t1:
        raise ParameterError("--dt", f"must be <= --t1 ({t1:g} s)", dt)
    last = math.floor(t1 / dt * (1 + 1e-12))
    if last + 1 > MAX_ROWS:
        raise ParameterError("--dt", f"--t1 {t1:g} s every {dt:g} s gives {last + 1:,} rows, more than {MAX_ROWS:,}: "
                             "give a larger --dt or a shorter --t1")
    ts = np.array([float(f"{t:.15g}") for t in (np.arange(last + 1) * dt).tolist()])
    if abs(ts[-1] - t1) <= 1e-12 * t1:
        ts[-1] = t1
    return ts


def run(args) -> int:
    import numpy as np

    import remus_jax as rj

    _common.json_needs_out(args, "FILE.csv", "CSV")
    vehicle, label, thrust = _common.start(args)
    current = _common.current(args)
    ts = sample_times(args.t1, args.dt)
    step = args.rudder_step
    if step is not None and not step < args.t1:
        raise rj.ParameterError("--rudder-step", f"must be < --t1 ({args.t1:g} s)", step)
    dr = math.radians(args.rudder)
    max_deg = math.degrees(float(vehicle.rudder.max_deflection))
    if abs(dr) > float(vehicle.rudder.max_deflection) * (1 + 1e-12):
        raise rj.ParameterError("--rudder", f"must be within the maximum deflection +-{max_deg:g} deg", args.rudder)
    out_path = _common.output_file(args.out, force=args.force, suffix=".csv") if args.out else None

    U0 = float(rj.forward_speed(vehicle, thrust))
    nu0 = np.array((U0, 0.0, 0.0) if args.initial is None else args.initial) + np.array(args.perturb)
    y0 = np.concatenate([nu0, args.position, [math.radians(args.heading)]])
    budget = args.max_steps or max(MIN_STEPS, math.ceil(STEPS_PER_SECOND * args.t1))
    settings = dict(current=current, rtol=args.rtol, atol=args.atol, max_steps=budget)

    # The rudder as pieces held constant: zero until --rudder-step, then --rudder; each
    # piece integrated on its own, so that no step straddles the jump. A piece is (its
    # times, which of them are sample times, the rudder in rad and as the CSV's degrees).
    if step is None or step == 0:
        pieces = [(ts, np.ones(len(ts), bool), dr, args.rudder)]
    else:
        before, after = ts[ts < step], ts[ts > step]
        on_grid = bool(np.any(ts == step))
        pieces = [(np.append(before, step), np.append(np.ones(len(before), bool), False), 0.0, 0.0),
                  (np.append(step, after), np.append(on_grid, np.ones(len(after), bool)), dr, args.rudder)]
    rows, rudder, status, y = [], [], 0, y0
    for times, keep, angle, degrees in pieces:
        if len(times) < 2:  # a step at the last sample time: that sample is the state there
            ys = y[None, :]
        else:
            _common.progress(f"integrating {times[-1] - times[0]:g} s with the rudder at {degrees:g} deg")
            traj = rj.simulate(vehicle, thrust, y, times, rudder=angle, **settings)
            ys = np.asarray(traj.ys)
            status = int(traj.status)
        y = ys[-1]
        rows.append(ys[keep])
        rudder.append(np.full(int(keep.sum()), float(degrees)))
        if status:
            break
    ys, rudder = np.concatenate(rows), np.concatenate(rudder)
    reached = np.all(np.isfinite(ys), axis=1)
    if not np.all(reached):  # an integration that stopped: the rows before it
        n = int(np.argmin(reached))
        ys, rudder = ys[:n], rudder[:n]
    ground = np.asarray(rj.ground_velocity(ys[:, :3], ys[:, 5], current)) if len(ys) else np.zeros((0, 3))
    table = np.column_stack([ts[:len(ys)], ys[:, 3], ys[:, 4], ys[:, 5], ground[:, 0], ground[:, 1], ys[:, 2],
                             rudder, ys[:, 0], ys[:, 1]])
    if out_path is None:
        for chunk in csv_chunks(table):
            sys.stdout.write(chunk)
        sys.stdout.flush()
    else:
        _common.write_file(out_path, csv_chunks(table))
    complete = status == 0 and len(table) == len(ts)
    if not complete:
        name = rj.Status(status).name
        stop = f"t = {table[-1, 0]:g} s" if len(table) else "the start"
        hint = " (give a larger --max-steps or a looser --rtol)" if status == rj.Status.max_steps_reached else ""
        print(f"remus-jax: warning: the integration stopped at {stop}: {name}{hint}; {len(table)} of {len(ts)} rows "
              "written", file=sys.stderr)
    if out_path is not None:
        out = _common.identity(args, label)
        out.update(
            file=str(out_path), U0=_common.speed(args, vehicle, thrust), thrust=float(thrust),
            rudder={"area_scale": args.area_scale, "arm_scale": args.arm_scale, "max_deflection_deg": max_deg},
            rudder_deg=args.rudder, rudder_step_s=step,
            current=None if current is None else {"speed": args.current_speed, "direction_deg": args.current_direction},
            initial=dict(zip(("u_water", "v_water", "r", "x", "y", "psi"), map(float, y0))),
            t1=args.t1, dt=args.dt, rows=len(table), expected_rows=len(ts), rtol=args.rtol, atol=args.atol,
            max_steps=budget, status=status, status_name=rj.Status(status).name,
            columns=[c for c, _ in COLUMNS], units=dict(COLUMNS),
            final=dict(zip((c for c, _ in COLUMNS), map(float, table[-1]))) if len(table) else None,
        )
        if args.json:
            _common.emit_json(out)
        else:
            _common.emit(format_summary(out))
    return 0 if complete else 1


def csv_chunks(table, rows_per_chunk: int = 20_000):
    """The CSV text of `table` (rows of `COLUMNS`), header first, in chunks; each float
    as Python's shortest repr, which reads back to the same float."""
    yield ",".join(c for c, _ in COLUMNS) + "\n"
    for start in range(0, len(table), rows_per_chunk):
        block = table[start:start + rows_per_chunk].tolist()
        yield "".join(",".join(map(repr, row)) + "\n" for row in block)


def format_summary(d: dict) -> str:
    f = d["final"]
    last = 0.0 if f is None else f["t"]
    lines = [f"wrote {d['file']}: {d['rows']} rows, t = 0 to {last:g} s every {d['dt']:g} s, rudder "
             f"{d['rudder_deg']:g} deg" + ("" if d["rudder_step_s"] is None else f" from {d['rudder_step_s']:g} s")
             + f" ({d['status_name']})",
             "columns " + ", ".join(f"{c} ({u})" for c, u in d["units"].items())]
    if f is not None:
        lines.append(f"final   t = {f['t']:g} s: position ({f['x']:.3f}, {f['y']:.3f}) m, heading "
                     f"{math.degrees(f['psi']):.2f} deg, over ground u = {f['u']:.4f}, v = {f['v']:+.4f} m/s, "
                     f"r = {f['r']:+.5f} rad/s")
    return "\n".join(lines)
