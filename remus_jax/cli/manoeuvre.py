"""`remus-jax manoeuvre`: the standard manoeuvres of ship practice, by simulation (turning
circle, zig-zag, pull-out), the steady-turn (spiral) curve's folds and loop by continuation
(`rj.spiral_curve`), the Nomoto model and the IMO MSC.137(76) table (ship criteria, used by
analogy)."""

from __future__ import annotations

import math
import warnings

from . import _common

#: What `--out` receives (a folder holding only these is a previous output, reused).
OUTPUTS = ("turning_circle.png", "zigzag.png", "spiral.png")

CRITERIA_NOTE = ("IMO MSC.137(76) manoeuvring standards for ships, applied to the AUV by analogy "
                 "(turning circle at the maximum deflection; overshoot limits by L/U)")


def add_parser(subparsers) -> None:
    p = _common.add_command(
        subparsers, "manoeuvre", vehicle=dict(current=False),
        help="turning circle, zig-zag, pull-out, spiral folds, Nomoto model and the IMO table",
        description="Simulates the standard manoeuvres from straight running at x0: a turning circle with "
        "a rudder step (advance and transfer at 90 deg of heading change, tactical diameter at 180 deg, "
        "steady diameter, drift angle, speed loss, in metres and body lengths), a zig-zag test, a pull-out "
        "(the residual yaw rate after the rudder returns to zero), the folds of the steady-turn curve, the "
        "first-order Nomoto model (from the linearisation at x0, and fitted to the zig-zag) and the IMO "
        "MSC.137(76) standards (ship criteria, used by analogy). Calm water; positive rudder angles turn "
        "the vehicle to port.",
    )
    g = p.add_argument_group("manoeuvres")
    g.add_argument("--rudder", type=_common.finite_float, default=None, metavar="DEG",
                   help="rudder angle of the turning circle and the pull-out (deg, nonzero, within the maximum "
                   "deflection; negative turns to starboard). Default: the maximum deflection.")
    g.add_argument("--zigzag", type=_common.positive_float, default=10.0, metavar="DEG",
                   help="the zig-zag test DEG/DEG: the rudder angle and the heading change at which it is reversed "
                   "(deg, > 0, within the maximum deflection). Default 10 (the 10/10 test).")
    g.add_argument("--rudder-rate", type=_common.positive_float, default=None, metavar="DEG_PER_S",
                   help="the rudder's rate limit (deg/s, > 0) for every manoeuvre. Default: the vehicle's "
                   "rudder.rate_limit (inf for the presets: the rudder steps instantaneously).")
    six = _common.add_six_dof_options(
        p, "6: also the 6-DOF turning circle (from the level trim, the rudder stepped to the "
        "turning circle's angle: roll and depth change beside advance, transfer and tactical "
        "diameter), the open-loop stern-plane step (--plane-step, for 10 s) and the pitch zig-zag (--pitch-zigzag) "
        "(the preset's 6-DOF parts, or a vehicle file with [vertical] and [planes]). Default 3.")
    six.add_argument("--plane-step", type=_common.finite_float, default=None, metavar="DEG",
                     help="with --dof 6: the stern-plane step from the trim's angle (deg, nonzero; negative: nose "
                     "up; the trim's angle plus the step within the planes' maximum deflection). Default -5.")
    six.add_argument("--pitch-zigzag", type=_common.positive_float, default=None, metavar="DEG",
                     help="with --dof 6: the pitch zig-zag DEG/DEG about the trim (deg, > 0; the trim's angle "
                     "+-DEG within the planes' maximum deflection). Default 5.")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="DIR", help="write " + " and ".join(OUTPUTS) + " here (a new or empty folder, "
                   "or a previous output of remus-jax manoeuvre)")
    o.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(run=run)


def run(args) -> int:
    import remus_jax as rj

    _common.refuse_six_dof_options(args, (("--neutral", "neutral"), ("--plane-step", "plane_step"),
                                          ("--pitch-zigzag", "pitch_zigzag")))
    if args.plane_step == 0:
        raise rj.ParameterError("--plane-step", "must be nonzero (deg)", args.plane_step)
    vehicle, label, thrust = _common.start(args)
    v6 = _common.vehicle6(args, vehicle) if args.dof == 6 else None  # (a 3-DOF vehicle file refused first)
    max_dr = float(vehicle.rudder.max_deflection)
    max_deg = math.degrees(max_dr)
    rudder = max_dr if args.rudder is None else math.radians(args.rudder)
    if args.rudder is not None and (args.rudder == 0 or abs(rudder) > max_dr * (1 + 1e-12)):
        raise rj.ParameterError("--rudder", f"must be nonzero and within the maximum deflection +-{max_deg:g} deg",
                                args.rudder)
    if math.radians(args.zigzag) > max_dr * (1 + 1e-12):
        raise rj.ParameterError("--zigzag", f"must be within the maximum deflection {max_deg:g} deg", args.zigzag)
    # Every manoeuvre at the same rate: --rudder-rate, or the vehicle's (None: the library's default).
    rate = None if args.rudder_rate is None else math.radians(args.rudder_rate)
    rate_used = float(vehicle.rudder.rate_limit) if rate is None else rate
    six = six_dof(args, v6, rudder) if args.dof == 6 else None  # (first: a 6-DOF refusal comes at once)
    out_dir = _common.output_folder(args.out, "manoeuvre", OUTPUTS) if args.out else None

    _common.progress("turning circles")
    angles = [rudder] if rudder == max_dr else [rudder, max_dr]
    circles = rj.turning_test(vehicle, thrust, angles, rate_limit=rate)
    turn, at_max = circles[0], circles[len(angles) - 1]
    _common.progress("zig-zag")
    zz = rj.zigzag_test(vehicle, thrust, math.radians(args.zigzag), rate_limit=rate)
    zz10 = zz if args.zigzag == 10.0 else (
        rj.zigzag_test(vehicle, thrust, math.radians(10.0), rate_limit=rate) if max_deg >= 10 else None)
    zz20 = rj.zigzag_test(vehicle, thrust, math.radians(20.0), rate_limit=rate) if max_deg >= 20 else None
    _common.progress("pull-out")
    pull = rj.pullout_test(vehicle, thrust, rudder, rate_limit=rate)
    _common.progress("spiral curve (continuation)")
    curve = rj.spiral_curve(vehicle, thrust)
    linear = rj.nomoto(vehicle, thrust)
    fit = rj.fit_nomoto(zz) if zz.ok else None

    U0 = _common.speed(args, vehicle, thrust)  # the speed asked for (1.5, not 1.4999999999999998)
    out = _common.identity(args, label)
    out["rudder"] = {"area_scale": args.area_scale, "arm_scale": args.arm_scale, "max_deflection_deg": max_deg,
                     "rudder_rate_deg_per_s": math.degrees(rate_used)}
    t = turn.to_dict()
    out.update(U0=U0, thrust=float(thrust), length=t["length"])
    out["spiral"] = {**curve.to_dict(), "U0": U0, "method": "rj.spiral_curve: pseudo-arclength continuation from "
                     "x0 over +-the maximum deflection, folds located to 1e-10"}
    out["turning_circle"] = {
        "rudder_deg": t["rudder_deg"], "rudder_rate_deg_per_s": math.degrees(t["rudder_rate"]),
        **{k: t[k] for k in ("advance", "transfer", "tactical_diameter", "steady_diameter", "advance_L", "transfer_L",
                             "tactical_diameter_L", "steady_diameter_L", "drift_angle_deg", "speed_loss", "steady_r",
                             "time_90", "time_180", "direction", "status")},
    }
    out["zigzag"] = {"name": zz.name, **{k: v for k, v in zz.to_dict().items()
                                         if k not in ("rudder_rate", "length", "speed")}}
    out["pullout"] = {k: v for k, v in pull.to_dict().items() if k != "rudder_rate"}
    out["pullout"]["rudder_rate_deg_per_s"] = math.degrees(pull.rate_limit)
    out["nomoto"] = linear.to_dict()
    out["nomoto_zigzag_fit"] = fit.to_dict() if fit is not None else {"status": zz.status_name}
    out["criteria"] = {"note": CRITERIA_NOTE,
                       "table": [c.to_dict() for c in rj.imo_criteria(at_max, zz10, zz20)]}
    if six is not None:
        out.update(six)
    if out_dir is not None:
        out["captions"] = {}
        out["figures"] = _figures(vehicle, thrust, label, turn, zz, curve, out_dir, out["captions"])
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit("\n".join([format_table(out)] + _common.figure_lines(out)))
    return 0


#: The keys of the "turning_circle_6dof" block (docs/sixdof.md, "3-D manoeuvres").
TURN6_KEYS = ("advance", "transfer", "tactical_diameter", "roll_deg", "depth_change", "rudder_deg", "stern_plane_deg",
              "time_90", "time_180", "status")


def six_dof(args, v, rudder) -> dict:
    """The "turning_circle_6dof", "stern_plane_step" and "pitch_zigzag" blocks of --dof 6 (docs/sixdof.md,
    "3-D manoeuvres") for the 6-DOF vehicle `v`: the 6-DOF turning circle at the turning
    circle's rudder angle, the --plane-step stern-plane step (default -5 deg) for 10 s and
    the --pitch-zigzag pitch zig-zag (default 5/5), each from the level trim. Run before the
    3-DOF manoeuvres, so that a vehicle with no trim, or a step the planes cannot make, is
    refused at once; the library's `angle` errors name the flag."""
    import remus_jax as rj
    from remus_jax import sixdof

    speed = None if args.thrust is not None else (_common.default_speed() if args.speed is None else args.speed)
    _common.check_trim6(args, v, speed)
    step_deg = -5.0 if args.plane_step is None else args.plane_step
    zz_deg = 5.0 if args.pitch_zigzag is None else args.pitch_zigzag
    try:
        _common.progress("6-DOF stern-plane step")
        step = sixdof.stern_plane_step(v, math.radians(step_deg), thrust=args.thrust, speed=speed).to_dict()
    except rj.ParameterError as e:
        raise rj.ParameterError("--plane-step", e.rule, step_deg) if e.field == "angle" else e from None
    try:
        _common.progress("6-DOF pitch zig-zag")
        zz = sixdof.pitch_zigzag(v, math.radians(zz_deg), thrust=args.thrust, speed=speed).to_dict()
    except rj.ParameterError as e:
        raise rj.ParameterError("--pitch-zigzag", e.rule, zz_deg) if e.field == "angle" else e from None
    _common.progress("6-DOF turning circle")
    tc = sixdof.turning_circle6(v, rudder, thrust=args.thrust, speed=speed).to_dict()
    return {"turning_circle_6dof": {k: tc[k] for k in TURN6_KEYS},
            "stern_plane_step": {"step_deg": step_deg, "duration": 10.0, **step}, "pitch_zigzag": zz}


def _pitch_at(step: dict, t: float) -> str:
    """The stern-plane step's pitch (deg, 3 decimals) at time `t` (s), linear between the
    saved samples; "-" where the run stopped before `t`."""
    import numpy as np

    ts, pitch = np.asarray(step["ts"], float), np.asarray(step["pitch_deg"], float)
    ok = np.isfinite(pitch)
    return "-" if not ok.any() or ts[ok][-1] < t else f"{float(np.interp(t, ts[ok], pitch[ok])):.3f}"


def _figures(vehicle, thrust, label, turn, zz, curve, out_dir, captions) -> list[str]:
    import remus_jax as rj
    from remus_jax import plotting

    figures = []
    if turn.ok:
        # One full circle and a bit: twice the time to 180 deg.
        track = rj.manoeuvre_history(turn, 201, t1=2.2 * turn.time_180)
        fig = plotting.plot_turning_circles([(f"rudder {math.degrees(turn.rudder):g} deg", turn, track[:2])])
        figures += _common.save_figure(fig, out_dir / "turning_circle", f"The turning circle at "
                                       f"{math.degrees(turn.rudder):g} deg rudder from straight running: the track, "
                                       f"marked at 90 deg (advance, transfer) and 180 deg (tactical diameter "
                                       f"{turn.tactical_diameter_L:.3f} L) of heading change.", captions)
    else:
        warnings.warn(f"turning circle {turn.status_name}: turning_circle.png not written")
    if zz.ok:
        figures += _common.save_figure(plotting.plot_zigzag(zz, rj.manoeuvre_history(zz, 201)), out_dir / "zigzag",
                                       f"The {zz.name} zig-zag: the heading and the rudder angle against time, the "
                                       "overshoots marked.", captions)
    else:  # e.g. a rudder inside the spiral loop's width cannot check the yaw (docs/manoeuvres.md)
        warnings.warn(f"zig-zag {zz.name} {zz.status_name}: zigzag.png not written")
    _common.progress("direct spiral test (for the figure)")
    direct = rj.spiral_test(vehicle, thrust)
    figures += _common.save_figure(plotting.plot_spiral_curves([(label, curve)], tests=[(label, direct)]),
                                   out_dir / "spiral", "The spiral curve: the steady yaw rate against the rudder "
                                   "angle by continuation (stable solid, unstable dashed, folds crossed, the "
                                   "hysteresis loop shaded), with the direct spiral test's steps (triangles).",
                                   captions)
    return figures


def _num(x, fmt="{:.4f}"):
    return "-" if x is None or not math.isfinite(x) else fmt.format(x)


def _rate(deg_per_s) -> str:
    """A rudder rate for the table: "step" for none (null or inf)."""
    return "step" if deg_per_s is None or math.isinf(deg_per_s) else f"{deg_per_s:g} deg/s"


def format_table(d: dict) -> str:
    tc, zz, po, nm = d["turning_circle"], d["zigzag"], d["pullout"], d["nomoto"]
    L = d["length"]
    lines = [
        f"vehicle              {d['vehicle']}  (rudder area x{d['rudder']['area_scale']:g}, "
        f"arm x{d['rudder']['arm_scale']:g},"
        f" max deflection {d['rudder']['max_deflection_deg']:g} deg)",
        f"U0                   {d['U0']:.6f} m/s   L = {L:g} m",
        "",
        f"turning circle       rudder {tc['rudder_deg']:g} deg ({tc['direction']}), "
        f"{_rate(tc['rudder_rate_deg_per_s'])}: "
        f"{tc['status']}",
        f"  advance            {_num(tc['advance'])} m  ({_num(tc['advance_L'], '{:.3f}')} L)",
        f"  transfer           {_num(tc['transfer'])} m  ({_num(tc['transfer_L'], '{:.3f}')} L)",
        f"  tactical diameter  {_num(tc['tactical_diameter'])} m  ({_num(tc['tactical_diameter_L'], '{:.3f}')} L)",
        f"  steady diameter    {_num(tc['steady_diameter'])} m  ({_num(tc['steady_diameter_L'], '{:.3f}')} L)",
        f"  drift angle        {_num(tc['drift_angle_deg'], '{:.3f}')} deg;  "
        f"speed loss {_num(tc['speed_loss'], '{:.3f}')}",
        f"zig-zag {zz['name']:<12} {zz['status']}: first overshoot {_num(zz['first_overshoot_deg'], '{:.3f}')} deg, "
        f"second {_num(zz['second_overshoot_deg'], '{:.3f}')} deg, period {_num(zz['period_s'], '{:.3f}')} s",
        f"pull-out             residual yaw rate {po['residual_r']:+.6f} rad/s "
        f"({'runs straight' if po['straight'] else 'keeps turning'}): {po['status']}",
        f"spiral curve         {len(d['spiral']['folds'])} fold(s), loop width {d['spiral']['loop_width_deg']:.6f} deg "
        f"({'spans' if d['spiral']['ok'] else 'does NOT span'} +-{d['rudder']['max_deflection_deg']:g} deg: "
        f"{', '.join(d['spiral']['status'])})",
    ]
    for f in d["spiral"]["folds"]:
        lines.append(f"  fold at            {f['rudder_deg']:+.6f} deg, r = {f['r']:+.6f} rad/s")
    lines.append(f"Nomoto (linear, x0)  K = {nm['K']:+.5f} 1/s, T = {nm['T']:+.5f} s")
    fit = d["nomoto_zigzag_fit"]
    if "K" in fit:
        lines.append(f"Nomoto (zig-zag fit) K = {fit['K']:+.5f} 1/s, T = {fit['T']:+.5f} s "
                     f"(R^2 of r' {fit['r_squared']:.3f})")
    if "turning_circle_6dof" in d:
        t6, st, zz = d["turning_circle_6dof"], d["stern_plane_step"], d["pitch_zigzag"]
        lines += [
            f"6-DOF turning circle rudder {t6['rudder_deg']:g} deg from the trim (stern planes "
            f"{t6['stern_plane_deg']:.3f} deg): {t6['status']}",
            f"  advance {_num(t6['advance'])} m, transfer {_num(t6['transfer'])} m, tactical diameter "
            f"{_num(t6['tactical_diameter'])} m",
            f"  at 180 deg: roll {_num(t6['roll_deg'], '{:.3f}')} deg, depth change {_num(t6['depth_change'])} m",
            f"stern-plane step     {st['step_deg']:g} deg for {st['duration']:g} s (planes at "
            f"{st['stern_plane_deg']:.3f} deg): pitch {_pitch_at(st, 5.0)} deg at 5 s, largest pitch "
            f"{st['max_pitch_deg']:.3f} deg, depth change {st['depth'][-1] - st['depth'][0]:+.4f} m: {st['status']}",
            f"pitch zig-zag {zz['angle_deg']:g}/{zz['angle_deg']:g}  first overshoot "
            f"{_num(zz['first_overshoot_deg'], '{:.3f}')} deg, second {_num(zz['second_overshoot_deg'], '{:.3f}')} deg, "
            f"period {_num(zz['period'], '{:.3f}')} s: {zz['status']}",
        ]
    lines += ["", d["criteria"]["note"] + ":"]
    for c in d["criteria"]["table"]:
        verdict = {True: "pass", False: "FAIL", None: "n/a"}[c["passed"]]
        value = "-" if c["value"] is None else f"{c['value']:.3f}"
        lines.append(f"  {c['name']:<32} {value:>8} <= {c['limit']:g} {c['unit']:<4} {verdict:<5} {c['note']}")
    return "\n".join(lines)
