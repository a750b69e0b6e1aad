"""The paper's results: Table 5's verdicts, Eq. 15, Fig. 11 (with Ws), Fig. 12 with Eq. 17
and 18, and Fig. 14. Each computes with the public API only and returns its values,
figures, captions and statements."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np

from .. import (
    Current,
    bifurcation_diagram,
    critical_scale,
    find_equilibria,
    phase_portrait,
    plotting,
    preset,
    sample_box,
    simulate,
    stability_criteria,
    stable_manifold,
    thrust_for_speed,
)
from .._portrait import portrait_times
from .._stability import jacobian_x0
from ..tables import DEFAULT_BOX, DEFAULT_SPEED
from ._common import _FORMATS, _statement

_CURRENT_SPEED = 0.5  # m/s; the paper does not state the speed used for Fig. 12


def table5_verdicts(out: Path) -> dict:
    """Both presets: x0 is a saddle; two mirror stable turning equilibria."""
    rows, statements = {}, []
    for name in ("cfd", "prestero"):
        v = preset(name)
        eqs = find_equilibria(v, thrust_for_speed(v, DEFAULT_SPEED))
        x0 = [e for e in eqs if e.v == 0 and e.r == 0][0]
        turns = [e for e in eqs if e.stable and e.turning_circle is not None]
        mirror = len(turns) == 2 and math.isclose(turns[0].v, -turns[1].v, rel_tol=1e-10)
        rows[name] = {"x0_kind": x0.kind, "x0_eigenvalues": [[z.real, z.imag] for z in x0.eigenvalues],
                      "stable_turns": [e.to_dict() for e in turns]}
        statements.append(_statement(
            f"{name}: the straight-running equilibrium x0 is a saddle (unstable)",
            f"x0 is a {x0.kind}; eigenvalues " + ", ".join(f"{z.real:+.4f}" for z in x0.eigenvalues) + " 1/s",
            "agree" if x0.kind == "saddle" else "differ"))
        statements.append(_statement(
            f"{name}: the vehicle settles into one of two (mirror) turning circles",
            f"{len(turns)} stable turning equilibria, mirror pair: {mirror}",
            "agree" if mirror else "differ"))
    return {"presets": rows, "statements": statements}


def eq15_criteria(out: Path) -> dict:
    """The two quantities of Eq. 15 for both presets."""
    values, statements = {}, []
    for name in ("cfd", "prestero"):
        c = stability_criteria(preset(name))
        values[name] = {"G_plus_J": float(c.G_plus_J), "GJ_minus_HI": float(c.GJ_minus_HI)}
        statements.append(_statement(
            f"{name}: Eq. 15 fails (no straight-line stability)",
            f"G + J = {float(c.G_plus_J):+.4f}, G J - H I = {float(c.GJ_minus_HI):+.4f} (needs > 0)",
            "agree" if not bool(c.stable) else "differ"))
    return {"criteria": values, "statements": statements}


def _divides_basins(vehicle, thrust, points, delta):
    """The fraction of `points` whose neighbours `delta` (m/s) either side along the
    unstable eigenvector of x0 reach different equilibria: 1 if the points lie on the
    basin boundary to within `delta`."""
    w, vecs = np.linalg.eig(np.asarray(jacobian_x0(vehicle, thrust)))
    wu = np.real(vecs[:, int(np.argmax(w.real))])
    plus = phase_portrait(vehicle, thrust, points + delta * wu)
    minus = phase_portrait(vehicle, thrust, points - delta * wu)
    split = (plus.fate != minus.fate) & (plus.fate >= 0) & (minus.fate >= 0)
    return float(np.mean(split))


def _copy_figures(paths, stem):
    """Copies of figure files under another stem (the README's names for the same figure)."""
    out = []
    for p in map(Path, paths):
        target = p.with_name(stem + p.suffix)
        shutil.copyfile(p, target)
        out.append(str(target))
    return out


def fig11(out: Path, n: int = 10_000, drawn: int = 100) -> dict:
    """The calm-water phase portrait (CFD preset), its stable manifold Ws and settling times."""
    v = preset("cfd")
    T = thrust_for_speed(v, DEFAULT_SPEED)
    p = phase_portrait(v, T, sample_box(n, DEFAULT_SPEED, seed=0))
    box = np.array(DEFAULT_BOX) * DEFAULT_SPEED
    sheet = stable_manifold(v, T, box)
    check = sheet[:: max(1, len(sheet) // 400)]
    delta = 0.005 * DEFAULT_SPEED
    divides = _divides_basins(v, T, check, delta)
    drawn = min(int(drawn), n)
    ts = portrait_times(p.t1)
    trajs = np.asarray(simulate(v, T, p.initial[:drawn], ts).ys)
    flat = plotting.save(plotting.plot_portrait(p, trajectories=trajs, manifold=sheet), out / "fig11_portrait",
                         formats=_FORMATS)
    solid = plotting.save(plotting.plot_portrait_3d(p, trajectories=trajs, manifold=sheet), out / "fig11_portrait_3d",
                          formats=_FORMATS)
    settle = plotting.save(plotting.plot_settling(p), out / "settling", formats=_FORMATS)
    figs = flat + solid + _copy_figures(flat, "portrait") + _copy_figures(solid, "portrait_3d") + settle
    f = p.basin_fractions
    sets = {k: s for k, s in p.settling.items() if s is not None}
    t_done = p.t_settled[np.isfinite(p.t_settled)] if p.t_settled is not None else np.array([])
    fates = ", ".join(f"{k} {f[k]:.1%}" for k in p.labels if f[k] > 0)
    captions = {
        "fig11_portrait": (
            f"Fig. 11, three projections: {n} random initial states, coloured by the turning circle they reach "
            f"within {p.t1:g} s ({fates}); {drawn} of their trajectories, saved densely early; the saddle x0 (open) "
            "and the two stable turning equilibria (filled). Seen edge-on in the v-r panel, Ws of x0 is the line "
            "dividing the two basins."),
        "fig11_portrait_3d": (
            f"Fig. 11 in 3-D: the same {drawn} trajectories and the stable manifold Ws of x0 as a surface, traced "
            "backwards from the straight-running line; it divides the two basins."),
        "settling": (
            f"When the {n} trajectories of Fig. 11 came close enough to their turning equilibrium for the linear "
            f"tail to finish them: median {np.median(t_done):.1f} s, at most {np.max(t_done):.1f} s of the "
            f"{p.t1:g} s horizon." if t_done.size else "No trajectory settled."),
    }
    statements = [
        _statement(
            "without control every initial state ends in one of the two turning circles",
            f"{n} random states over {p.t1:g} s: port {f['port turn']:.1%}, starboard {f['starboard turn']:.1%}, "
            f"none {f['none']:.1%}, failed {f['failed']:.1%}",
            "agree" if f["none"] == 0 and p.failed == 0 else "differ"),
        _statement(
            "Ws of the saddle divides the basins",
            f"{len(check)} points of Ws: the states {delta:g} m/s either side of it (along x0's unstable direction) "
            f"reach opposite turning circles for {divides:.1%}",
            "agree" if divides == 1.0 else "differ"),
    ]
    if t_done.size:
        statements.append(_statement(
            "(beyond the paper) how long the transients last",
            f"{t_done.size} of {n} trajectories settle near their turning equilibrium after a median "
            f"{np.median(t_done):.1f} s (at most {np.max(t_done):.1f} s)",
            "new result"))
    return {"basin_fractions": f, "failed": p.failed, "settling": sets, "ws_divides_basins": divides,
            "figures": figs, "captions": captions, "statements": statements}


def fig12_eq17_eq18(out: Path) -> dict:
    """In a steady uniform current: limit cycles in (u, v), drifting turning circles (Eq. 17, 18)."""
    v = preset("cfd")
    T = thrust_for_speed(v, DEFAULT_SPEED)
    eq = [e for e in find_equilibria(v, T) if e.stable and e.turning_circle and e.r > 0][0]
    R, P = eq.turning_circle.radius, eq.turning_circle.period
    cur = Current(speed=_CURRENT_SPEED, direction=0.0)
    ts = 150.0 + np.linspace(0.0, P, 257)
    y0 = np.array([eq.u + 0.05, eq.v, eq.r, 0.0, 0.0, 0.0])
    ys = np.asarray(simulate(v, T, y0, np.concatenate([[0.0], ts]), current=cur, rtol=1e-12, atol=1e-12).ys)[1:]
    drift = float(np.hypot(*(ys[-1, 3:5] - ys[0, 3:5])))
    water = ys[:-1, 3:5] - _CURRENT_SPEED * (ts[:-1, None] - ts[0]) * np.array([1.0, 0.0])
    radius = float(np.mean(np.hypot(*(water - water.mean(axis=0)).T)))
    from .. import ground_velocity

    g = np.asarray(ground_velocity(ys[:, :3], ys[:, 5], cur))
    cycle = float(np.mean(np.hypot(g[:, 0] - eq.u, g[:, 1] - eq.v)))
    show_ts = portrait_times(60.0, 1500)  # three turns after the transient: the path panel stays readable
    starts = sample_box(6, DEFAULT_SPEED, seed=3)
    traj = np.asarray(simulate(v, T, np.concatenate([starts, np.zeros((6, 3))], axis=1), show_ts, current=cur).ys)
    figs = plotting.save(plotting.plot_current(show_ts, traj, cur, find_equilibria(v, T)), out / "fig12_current", formats=_FORMATS)
    rel = lambda a, b: abs(a - b) / abs(b)  # noqa: E731
    captions = {"fig12_current": (
        f"Fig. 12: six trajectories in a steady uniform current of {_CURRENT_SPEED} m/s towards +x. Left: the body "
        f"velocities over ground circle each stable turning equilibrium at radius Uc (dashed), the limit cycles of "
        f"Eq. 18. Right: the paths, turning circles of radius {R:.2f} m (Eq. 17) that drift {_CURRENT_SPEED * P:.2f} m "
        f"per turn of {P:.1f} s.")}
    return {
        "current_speed": _CURRENT_SPEED, "radius_eq17": R, "radius_simulated": radius, "period": P,
        "drift_per_turn_simulated": drift, "drift_per_turn_eq18": _CURRENT_SPEED * P,
        "limit_cycle_radius_simulated": cycle, "figures": figs, "captions": captions,
        "statements": [
            _statement("Eq. 17: the steady path is a circle of radius sqrt(us^2 + vs^2)/|rs|",
                       f"simulated {radius:.6f} m vs Eq. 17 {R:.6f} m (rel. diff {rel(radius, R):.1e})",
                       "agree" if rel(radius, R) < 1e-6 else "differ"),
            _statement("Eq. 18 / Fig. 12: in a current the equilibria become limit cycles of radius Uc in (u, v)",
                       f"Uc = {_CURRENT_SPEED} m/s: simulated cycle radius {cycle:.6f} m/s",
                       "agree" if rel(cycle, _CURRENT_SPEED) < 1e-6 else "differ",
                       "the paper does not state its current speed; 0.5 m/s is used here"),
            _statement("the turning circle drifts with the current (Uc times the period per turn)",
                       f"simulated {drift:.6f} m per turn vs Uc P = {_CURRENT_SPEED * P:.6f} m",
                       "agree" if rel(drift, _CURRENT_SPEED * P) < 1e-6 else "differ"),
        ],
    }


def fig14(out: Path) -> dict:
    """Bifurcation against the rudder arm scale and the area scale (CFD preset), by continuation."""
    v = preset("cfd")
    T = thrust_for_speed(v, DEFAULT_SPEED)
    res, figs, pitchfork = {}, [], {}
    for which in ("arm", "area"):
        d = bifurcation_diagram(v, T, which, (0.5, 3.0))
        res[which] = d.critical
        # A pitchfork: x0 stable exactly beyond the critical scale, and below it two mirror
        # stable turns over the whole range, which merge into x0 there (each starts at that
        # branch point, where F_x is singular: not counted as stable).
        straight, *turns = d.branches
        beyond = straight.scale > d.critical
        mirror = len(turns) == 2 and np.allclose(turns[0].state[:, 1:], -turns[1].state[:, 1:], atol=1e-9)
        pitchfork[which] = bool(
            d.ok and d.critical is not None and np.all(straight.stable == beyond) and mirror
            and all(np.all(b.scale <= d.critical + 1e-9) and np.all(b.stable[1:]) and b.scale.min() == 0.5 for b in turns)
            and abs(d.critical - critical_scale(v, which)) < 1e-8)
        figs += plotting.save(plotting.plot_bifurcation(d), out / f"fig14_{which}", formats=_FORMATS)

    def verdict(which):
        # The paper says "about 2"; it rounds the factor to one significant figure.
        return "agree" if pitchfork[which] and round(res[which]) == 2 else "differ"

    def reason(which):
        if verdict(which) == "differ":
            return "no pitchfork at a factor that rounds to 2"
        return (f"agrees (the paper rounds): {res[which]:.4f} is its 'about 2' with its own Table 5/6 values; "
                "stable exactly beyond it")

    captions = {
        "fig14_arm": (f"Fig. 14: the forward equilibria against the rudder arm scale, by continuation "
                      f"(rj.bifurcation_diagram). Below the critical scale {res['arm']:.4f} (dotted) x0 is unstable "
                      "between two stable turns; beyond it they merge into x0, now stable: a pitchfork. The dashed "
                      "line is the nominal rudder."),
        "fig14_area": (f"As fig14_arm against the rudder area scale: critical scale {res['area']:.4f}."),
    }
    return {"critical_arm_scale": res["arm"], "critical_area_scale": res["area"], "figures": figs,
            "captions": captions, "statements": [
        _statement("moving the rudders aft by a factor kappa larger than about 2 gives straight-line stability (pitchfork)",
                   f"critical arm scale {res['arm']:.4f}", verdict("arm"), reason("arm")),
        _statement("enlarging the rudders needs at least about twice the area",
                   f"critical area scale {res['area']:.4f}", verdict("area"), reason("area")),
    ]}
