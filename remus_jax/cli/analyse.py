"""`remus-jax analyse` (or `remus-jax analyze`): what `rj.analyse` returns, as JSON or a table."""

from __future__ import annotations

from . import _common
from ._common import vehicle6  # noqa: F401  (here before it moved to _common: importers keep working)


def add_parser(subparsers) -> None:
    p = _common.add_command(
        subparsers, "analyse", vehicle={},
        aliases=["analyze"],  # the American spelling runs the same command
        help="equilibria and straight-line stability of a vehicle (Eq. 13-17)",
        description="Straight-running equilibrium x0, its Jacobian eigenvalues (Eq. 14), the criteria "
        "of Eq. 15, every equilibrium of the horizontal-plane system found by Newton's method from "
        "many starting points, and the steady turning circles (Eq. 17); with a current, how far each "
        "stable turning circle drifts per turn and the crab angle of a stable straight run.",
    )
    six = _common.add_six_dof_options(
        p, "6: also the level trim and the vertical-plane stability of the 6-DOF model (the "
        "preset's 6-DOF parts, or a vehicle file with [vertical] and [planes]). Default 3.")
    six.add_argument("--hold-speed", action="store_true",
                     help="with --dof 6: trim at the horizontal speed U0 (the thrust solved) instead of at the "
                     "fixed thrust T = -Xu|u| U0^2")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(run=run)


def six_dof(args, vehicle) -> dict:
    """The "trim" and "vertical" blocks of --dof 6 (docs/sixdof.md, "Trim",
    "Linearisation and vertical stability")."""
    import remus_jax as rj
    from remus_jax import sixdof
    from remus_jax._results import complex_pairs

    v = _common.vehicle6(args, vehicle)
    speed = None if args.thrust is not None else (_common.default_speed() if args.speed is None else args.speed)
    try:
        st = sixdof.vertical_stability(v, speed, hold_speed=args.hold_speed, thrust=args.thrust)
    except rj.ParameterError as e:
        raise _common.no_trim(args, v, e) from None
    tr = st.trim.to_dict()
    hopf = sixdof.hopf_speed(v, hold_speed=args.hold_speed, sensitivities=False)
    return {
        "trim": {k: tr[k] for k in ("stern_plane_deg", "pitch_deg", "thrust", "speed", "roll_deg")},
        "vertical": {"eigenvalues": complex_pairs(st.vertical_eigenvalues), "critical_speed": hopf.speed,
                     "stable": bool(st.stable)},
    }


def run(args) -> int:
    import remus_jax as rj

    _common.refuse_six_dof_options(args, (("--neutral", "neutral"), ("--hold-speed", "hold_speed")))
    if args.hold_speed and args.thrust is not None:
        raise rj.ParameterError("--thrust and --hold-speed", "cannot be combined (with --hold-speed the thrust "
                                "is solved)")
    vehicle, label, thrust = _common.start(args)
    extra = six_dof(args, vehicle) if args.dof == 6 else {}
    result = rj.analyse(vehicle, thrust, current=_common.current(args))
    out = _common.identity(args, label)
    out.update(result.to_dict())
    out["U0"] = _common.speed(args, vehicle, thrust)  # the speed asked for (1.5, not 1.4999999999999998)
    # The library's rudder block (area, arm, tail, aft_of_tail) with the command's factors.
    out["rudder"] = {"area_scale": args.area_scale, "arm_scale": args.arm_scale, **out.get("rudder", {})}
    out.update(extra)
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit(format_table(out))
    return 0


def _c(z) -> str:
    re, im = z
    return f"{re:+.6f}" if im == 0 else f"{re:+.6f}{im:+.6f}j"


def stable_turns(d: dict) -> list[str]:
    """The direction ("port", "starboard") of each stable turning circle of an analysis
    dict, in the order of its `current.drift_per_turn`."""
    return [e["turning_circle"]["direction"] for e in d["equilibria"] if e["stable"] and e["turning_circle"]]


def format_table(d: dict) -> str:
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
        for side, drift in zip(stable_turns(d), cur["drift_per_turn"]):
            lines.append(f"  the {side} turning circle drifts {drift:.4f} m per turn")
        if "straight_run_at_heading_0" in cur:
            s = cur["straight_run_at_heading_0"]
            lines.append(
                f"  straight run at heading 0: ground speed {s['ground_speed']:.4f} m/s, crab angle {s['crab_angle_deg']:+.4f} deg"
            )
    r = d.get("rudder", {})
    if "aft_of_tail" in r:
        where = ("at the tail" if abs(r["aft_of_tail"]) < 5e-4
                 else f"{r['aft_of_tail']:.3f} m aft of the tail (on an extension)" if r["aft_of_tail"] > 0
                 else f"{-r['aft_of_tail']:.3f} m forward of the tail")
        lines.append(f"rudders at xfin = {r['arm']:.4f} m, {where} (tail at {r['tail']:.3f} m)")
    if "trim" in d:
        t, v = d["trim"], d["vertical"]
        crit = ("no speed found in 0.1-3 m/s (it needs a level trim at each speed; with B != W there is none at "
                "low speed: try --neutral)" if v["critical_speed"] is None else f"{v['critical_speed']:.6f} m/s")
        lines += [
            "",
            f"6-DOF trim           stern planes {t['stern_plane_deg']:+.6f} deg, pitch {t['pitch_deg']:+.6f} deg, "
            f"roll {t['roll_deg']:+.6f} deg",
            f"                     thrust {t['thrust']:.6f} N, horizontal speed {t['speed']:.6f} m/s",
            f"vertical eigenvalues {', '.join(_c(z) for z in v['eigenvalues'])}  (1/s; u, w, q, theta, z)",
            f"heave-pitch stable   {'yes' if v['stable'] else 'no'}; loses stability at {crit}",
        ]
    return "\n".join(lines)
