"""Reproducing the paper's results, one function per result (used by `remus-jax reproduce`
and by the scripts in experiments/).

Each result function takes an output folder, computes with the public API only, writes
its figures (PNG and SVG) and returns a JSON-able dict with `statements`: the paper's
claim beside the computed value and a verdict (agree / differ, with the reason), and
`captions`: one line per figure saying what it shows. The runner caches each result in
`DIR/cache/NAME.json`, so a rerun redoes only what is missing.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path
from typing import Callable

import numpy as np

from . import (
    DEFAULT_SPEED,
    Current,
    ParameterError,
    DEFAULT_BOX,
    find_equilibria,
    jacobian_x0,
    phase_portrait,
    plotting,
    preset,
    sample_box,
    simulate,
    stability_criteria,
    stack_vehicles,
    straight_equilibrium,
    thrust_for_speed,
)
from . import bifurcation_diagram, critical_scale, optimise_rudder, robust_rudder, stability_map
from . import (
    imo_criteria,
    manoeuvre_history,
    pullout_test,
    scale_rudder,
    spiral_curve,
    turning_test,
    zigzag_test,
)

__all__ = ["RESULTS", "CACHE", "run_all", "write_report", "publish", "portrait_times", "stable_manifold_sheet"]

_FORMATS = ("png", "svg")
_CURRENT_SPEED = 0.5  # m/s; the paper does not state the speed used for Fig. 12
#: The folder (inside the output folder) of the per-result JSON files a rerun reuses.
CACHE = "cache"


def _statement(claim, computed, verdict, reason=""):
    return {"paper": claim, "computed": computed, "verdict": verdict, "reason": reason}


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


def portrait_times(t1: float, n: int = 600) -> np.ndarray:
    """Save times for drawing trajectories over [0, t1]: geometric from 0.01 s (the fast
    sway-yaw transients last about a second) merged with a uniform grid (the slow spirals
    into the turning equilibria), about `n` times in all, strictly increasing from 0."""
    if not (np.isfinite(t1) and t1 > 0):
        raise ParameterError("t1", "must be > 0 (s)", t1)
    if int(n) < 4:
        raise ParameterError("n", "must be >= 4", n)
    early = np.geomspace(min(0.01, t1 / 10), t1, int(n) // 2)
    return np.unique(np.concatenate([[0.0], early, np.linspace(0.0, t1, int(n) - int(n) // 2)]))


def stable_manifold_sheet(vehicle, thrust, box, *, seeds: int = 31, eps: float = 1e-5, t_back: float = 8.0,
                          n_s: int = 48) -> np.ndarray:
    """Points spread over the stable manifold Ws of the saddle x0 inside `box`, to draw it as
    a surface.

    `remus_jax.stable_manifold` starts on a small circle around x0, so its backward
    trajectories, stretched far more along the fast stable direction e1 than along the
    slow one (the surge), cover only a strip of Ws near u = U0. Ws also holds the
    straight-running line v = r = 0 (every straight run settles to U0), and along that
    line its tangent is e1 of x0 (the sway-yaw block of the Jacobian at (u, 0, 0) is u/U0
    times that of Eq. 14, so it has the same eigenvectors). Starting at
    (U0 + d, 0, 0) +- eps e1 for `seeds` offsets d in [-0.2, 0.19] U0 and integrating
    backwards (`simulate`, which contracts any error across Ws) traces Ws over the box;
    each path is resampled at `n_s` even steps of its distance along e1.

    **Arguments:** `vehicle`, `thrust` (one vehicle whose x0 is a saddle); `box`
    ((min, max) of u, v, r in m/s and rad/s).

    **Returns:** points (m, 3) on Ws inside `box`.
    """
    b = np.asarray(box, dtype=float)
    jac = np.asarray(jacobian_x0(vehicle, thrust))
    w, vecs = np.linalg.eig(jac)
    if np.sum(w.real > 0) != 1 or np.sum(w.real < 0) != 2 or np.any(np.abs(w.imag) > 0):
        raise ParameterError("vehicle", "x0 must be a saddle with a 2-D stable manifold (one unstable eigenvalue)")
    e1 = np.real(vecs[:, int(np.argmin(w.real))])
    e1 = e1 / np.linalg.norm(e1)
    U0 = float(np.asarray(straight_equilibrium(vehicle, thrust))[0])
    d = np.linspace(-0.2, 0.19, int(seeds)) * U0
    axis = np.stack([U0 + d, np.zeros_like(d), np.zeros_like(d)], axis=1)
    starts = np.concatenate([axis + eps * e1, axis - eps * e1])
    ts = np.linspace(0.0, -float(t_back), 400)
    ys = np.array(simulate(vehicle, thrust, starts, ts, max_steps=4096).ys)
    inside = np.isfinite(ys).all(axis=-1) & np.all((ys >= b[:, 0]) & (ys <= b[:, 1]), axis=-1)
    sign = np.repeat([1.0, -1.0], len(d))
    along = np.einsum("ktj,j->kt", ys[..., 1:], e1[1:]) / np.dot(e1[1:], e1[1:]) * sign[:, None]
    reach = float(np.min(np.abs(b[1:]).max(axis=1) / np.maximum(np.abs(e1[1:]), 1e-12)))  # leaves the box there
    grid = np.linspace(0.0, reach, int(n_s))
    points = []
    for k in range(len(starts)):
        # The path until it first leaves the box, where its distance along e1 grows.
        stop = np.argmin(inside[k]) if not inside[k].all() else len(ts)
        s, y = along[k, :stop], ys[k, :stop]
        if len(s) < 2:
            continue
        keep = np.r_[True, np.diff(np.maximum.accumulate(s)) > 0]
        s, y = s[keep], y[keep]
        g = grid[(grid >= s[0]) & (grid <= s[-1])]
        points.append(np.stack([np.interp(g, s, y[:, i]) for i in range(3)], axis=1))
    return np.concatenate(points) if points else np.zeros((0, 3))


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
    sheet = stable_manifold_sheet(v, T, box)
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
    from . import ground_velocity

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


def minimal_change(out: Path) -> dict:
    """Beyond the paper: the smallest combined change of area and arm, at two margins."""
    v = preset("cfd")
    designs = {str(m): optimise_rudder(v, m).to_dict() for m in (0.0, 0.05)}
    a = np.linspace(0.25, 4.0, 121)
    grid = stability_map(v, a, a)
    best = optimise_rudder(v, 0.05)
    near = np.linspace(-0.045, 0.045, 61)  # the inset's map around the design
    na, nk = float(best.area_scale) + near, float(best.arm_scale) + near
    detail = (na, nk, stability_map(v, na, nk))
    figs = plotting.save(plotting.plot_stability_map(a, a, grid, margin=0.05, result=best, detail=detail),
                         out / "stability_map", formats=_FORMATS)
    d0 = designs["0.0"]
    captions = {"stability_map": (
        f"The straight-line stability margin over the rudder area and arm scales (blue: stable). The least change "
        f"with margin 0.05 is area x{float(best.area_scale):.3f}, arm x{float(best.arm_scale):.3f} (star), where the "
        "smallest circle of change around the nominal rudder touches the dashed margin contour; the inset shows "
        "the KKT Newton path: the start's projection onto that contour, then the Newton solution.")}
    return {"designs": designs, "figures": figs, "captions": captions, "statements": [_statement(
        "(beyond the paper) the paper sweeps one factor at a time",
        f"changing both: area x{d0['area_scale']:.4f} and arm x{d0['arm_scale']:.4f} reach the boundary "
        f"(objective {d0['objective']:.4f}, vs {(critical_scale(v, 'arm') - 1) ** 2:.4f} for the arm alone)",
        "new result")]}


def robust_design(out: Path) -> dict:
    """Beyond the paper: one rudder change stable for both coefficient sets."""
    r = robust_rudder(stack_vehicles([preset("cfd"), preset("prestero")]), 0.05).to_dict()
    return {"design": r, "statements": [_statement(
        "(beyond the paper) one design for both the CFD and the Prestero coefficients",
        f"area x{r['area_scale']:.4f}, arm x{r['arm_scale']:.4f}, worst margin {r['margin_achieved']:.4f}",
        "new result" if r["feasible"] else "infeasible")]}


def _designs():
    """The CFD preset, its thrust for U0, the least change at margin 0.05 (`optimise_rudder`)
    and the three designs set side by side: the nominal rudder, the arm x2.2 and that change."""
    v = preset("cfd")
    best = optimise_rudder(v, 0.05)
    opt = f"area x{best.area_scale:.3f}, arm x{best.arm_scale:.3f}"
    designs = {"nominal": v, "arm x2.2": scale_rudder(v, arm_scale=2.2),
               opt: scale_rudder(v, area_scale=best.area_scale, arm_scale=best.arm_scale)}
    return v, thrust_for_speed(v, DEFAULT_SPEED), best, opt, designs


def montecarlo_designs(out: Path, samples: int = 4096) -> dict:
    """Beyond the paper: Monte Carlo of currents, the nominal rudder against straight-line-stable ones."""
    from . import run_montecarlo

    v, T, best, opt, vehicles = _designs()
    kw = dict(speed="rayleigh:0.5", direction="uniform:0,360", disturbance="default", horizon=300.0, seed=0,
              group=2048, chunk=4096, keep_tracks=100)
    runs = {k: run_montecarlo(veh, T, samples, **kw) for k, veh in vehicles.items()}
    figs = plotting.save(plotting.plot_track_fans(runs), out / "montecarlo_tracks", formats=_FORMATS)
    figs += plotting.save(plotting.plot_montecarlo_histograms(runs), out / "montecarlo_histograms", formats=_FORMATS)
    figs += plotting.save(plotting.plot_deviation_profile(runs), out / "montecarlo_deviation", formats=_FORMATS)
    summaries = {k: r.summary() for k, r in runs.items()}

    def frac(name, test):
        r = runs[name]
        return float(np.mean(test(np.abs(r.heading_change[r.status == 0]))))

    turning = frac("nominal", lambda a: a > 2 * math.pi)
    never_around = {k: frac(k, lambda a: a < math.pi / 2) for k in ("arm x2.2", opt)}
    median_turn = {k: math.degrees(float(np.median(np.abs(runs[k].heading_change)))) for k in runs}
    sn = summaries["nominal"]
    statements = [_statement(
        "the uncontrolled nominal vehicle settles into a (drifting) turning circle",
        f"{turning:.1%} of {samples} samples in Rayleigh(0.5 m/s) currents of any direction turn more than a "
        f"full circle in 300 s; they end on average {sn['distance_from_start']['mean']:.0f} m from the start, "
        f"carried by the current, but within {sn['water_distance']['mean']:.1f} m (mean) of it relative to the "
        f"water (vector mean of the final positions ({sn['final_x']['mean']:.1f}, {sn['final_y']['mean']:.1f}) m)",
        "agree" if turning > 0.95 else "differ")]
    for k in ("arm x2.2", opt):
        s = summaries[k]
        statements.append(_statement(
            f"{k}: a straight-line-stable rudder runs straight (at a crab angle in a current)",
            f"{never_around[k]:.1%} never turn by 90 deg (median heading change {median_turn[k]:.1f} deg); "
            f"mean final x {s['final_x']['mean']:.1f} m of 450 m run; distance from the best straight line "
            f"{s['line_deviation']['mean']:.2f} m (nominal {sn['line_deviation']['mean']:.2f} m)",
            "agree" if never_around[k] > 0.95 else "differ",
            "" if k == "arm x2.2" else "a margin of 0.05 per body length lets the disturbance turn the vehicle "
            "by tens of degrees before the yaw rate dies out: stable, but slow to settle"))
    # Position over ground = the path through the water + the current times t, so the
    # current alone carries a sample |Uc sin(beta)| t sideways; the rest is the heading.
    drift, own = {}, {}
    for k, r in runs.items():
        ok = r.status == 0
        by_current = np.asarray(r.current_speed) * np.sin(np.asarray(r.current_direction)) * r.horizon
        drift[k] = float(np.median(np.abs(by_current[ok])))
        own[k] = float(np.median(np.abs(np.asarray(r.final_y) - by_current)[ok]))
    share = "; ".join(f"{k}: {drift[k]:.0f} m and {own[k]:.0f} m (mostly the "
                      f"{'current' if drift[k] > own[k] else 'heading'})" for k in ("arm x2.2", opt))
    note = ("No heading control acts (the rudder stays at zero): a stable rudder stops the turning but does not "
            "steer back, so each track runs on at the heading the disturbance left it while the current carries it "
            "sideways. Medians of the final sideways offset the current alone gives (|Uc sin(beta)| t) and of the "
            f"rest (the path through the water): {share}.")
    captions = {
        "montecarlo_tracks": (f"The first 100 of {samples} tracks per design over 300 s, coloured by the direction "
                              f"the current flows towards (Rayleigh(0.5 m/s) speed), all panels on one scale. The "
                              f"nominal rudder circles and drifts with the current. {note}"),
        "montecarlo_histograms": ("Per design, over all samples: the largest distance from the best straight line "
                                  "(small for a track that runs straight), the largest |y|, and the final x. " + note),
        "montecarlo_deviation": ("|y(t)| per design: the median and 5-95 % band, the other designs' medians in "
                                 "grey. " + note),
    }
    return {"samples": samples, "optimised_design": best.to_dict(), "summaries": summaries,
            "median_heading_change_deg": median_turn, "median_final_y_by_current_m": drift,
            "median_final_y_through_water_m": own, "figures": figs, "captions": captions, "statements": statements}


def manoeuvres(out: Path) -> dict:
    """Beyond the paper: what straight-line stability costs in turning. The spiral curve (by
    continuation), the turning circle, the 10/10 zig-zag, the pull-out and the IMO criteria of
    the nominal rudder beside the arm x2.2 and the minimal change at margin 0.05."""
    v, T, _, opt, designs = _designs()
    md = float(v.rudder.max_deflection)
    # One design at a time: each compiled program serves all three (and the spiral
    # curve's march is the one fig14's bifurcation diagrams compiled).
    curves = {k: spiral_curve(d, T) for k, d in designs.items()}
    turns = {k: turning_test(d, T, md) for k, d in designs.items()}
    zigzags = {k: zigzag_test(d, T, math.radians(10.0)) for k, d in designs.items()}
    pulls = {k: pullout_test(d, T, md) for k, d in designs.items()}
    imo = {k: imo_criteria(turns[k], zigzags[k]) for k in designs}
    tracks = [(k, tc, manoeuvre_history(tc, 201, t1=2.2 * tc.time_180)[:2]) for k, tc in turns.items()]
    figs = plotting.save(plotting.plot_spiral_curves(curves), out / "manoeuvre_spiral", formats=_FORMATS)
    figs += plotting.save(plotting.plot_turning_circles(tracks), out / "manoeuvre_turning", formats=_FORMATS)
    figs += plotting.save(plotting.plot_zigzag(zigzags["nominal"], manoeuvre_history(zigzags["nominal"], 201)),
                          out / "manoeuvre_zigzag", formats=_FORMATS)

    nominal, stable = curves["nominal"], [curves["arm x2.2"], curves[opt]]
    folds = nominal.folds
    mirror = len(folds) == 2 and abs(folds[0].rudder + folds[1].rudder) < 1e-12
    loop_ok = (nominal.ok and mirror and all(f.converged for f in folds)
               and abs(nominal.loop_width_deg - (folds[1].rudder_deg - folds[0].rudder_deg)) < 1e-9)
    single = all(c.ok and not c.folds and c.loop_width_deg == 0.0 and c.stable.all() for c in stable)
    # The pull-out's residual turn against the stable turning equilibria at zero rudder.
    zero_turns = {k: [e.r for e in find_equilibria(d, T) if e.stable and e.turning_circle is not None]
                  for k, d in designs.items()}
    pull_ok = all(p.ok for p in pulls.values()) and all(
        (not zero_turns[k] and p.residual_r == 0.0) or any(abs(p.residual_r - r) < 1e-9 for r in zero_turns[k])
        for k, p in pulls.items())
    all_ok = all(t.ok for t in turns.values()) and all(z.ok for z in zigzags.values())

    def metres(x, L):
        return f"{x:.2f} m ({x / L:.2f} L)"

    def imo_text(lines):
        verdict = {True: "pass", False: "FAIL"}
        return "; ".join(f"{c.name} {c.value:.2f} {c.unit} {verdict[c.passed]}" if c.passed is not None
                         else f"{c.name}: {c.note}" for c in lines)

    turning_text = "; ".join(
        f"{k}: advance {metres(t.advance, t.length)}, transfer {metres(t.transfer, t.length)}, tactical diameter "
        f"{metres(t.tactical_diameter, t.length)}" for k, t in turns.items())
    zigzag_text = "; ".join(
        f"{k}: overshoots {math.degrees(z.first_overshoot):.1f} and {math.degrees(z.second_overshoot):.1f} deg, "
        f"period {z.period:.2f} s" for k, z in zigzags.items())
    statements = [
        _statement(
            "(a consequence of the saddle x0 between two stable turns) the nominal vehicle's steady-turn curve folds: "
            "a spiral test traces a hysteresis loop",
            f"spiral curve by continuation: folds at {folds[0].rudder_deg:+.4f} and {folds[-1].rudder_deg:+.4f} deg "
            f"(r = {folds[0].r:+.4f}, {folds[-1].r:+.4f} rad/s), loop width {nominal.loop_width_deg:.4f} deg; "
            "three steady turns between them (two stable)" if folds else "no fold",
            "agree" if loop_ok else "differ", "the paper's rudders are fixed: the rudder term is docs/theory.md's"),
        _statement(
            "(a consequence of Fig. 14) beyond the pitchfork the vehicle is straight-line stable: one steady turn "
            "per rudder angle, no loop",
            "; ".join(f"{k}: {len(c.folds)} folds, loop {c.loop_width_deg:g} deg, "
                      f"{'every' if c.stable.all() else 'not every'} steady turn stable"
                      for k, c in curves.items() if k != "nominal"),
            "agree" if single else "differ"),
        _statement(
            "the uncontrolled vehicle settles into a turning circle (pull-out: a steady turn at 13.6 deg, then the "
            "rudder back to 0)",
            "; ".join(f"{k}: residual yaw rate {p.residual_r:+.6f} rad/s "
                      f"({'runs straight' if p.straight else 'keeps turning'})" for k, p in pulls.items())
            + f" (the stable turns at zero rudder: {', '.join(f'{r:+.6f}' for r in zero_turns['nominal'])} rad/s)",
            "agree" if pull_ok else "differ"),
        _statement("(beyond the paper) what stability costs in turning: turning circles at 13.6 deg from x0",
                   turning_text, "new result" if all_ok else "differ"),
        _statement("(beyond the paper) the 10/10 zig-zag", zigzag_text, "new result" if all_ok else "differ"),
    ]
    statements += [_statement(f"(ship standards, by analogy) IMO MSC.137(76): {k}", imo_text(lines), "new result")
                   for k, lines in imo.items()]
    tc, zz = turns["nominal"], zigzags["nominal"]
    captions = {
        "manoeuvre_spiral": (
            f"Spiral curves by continuation (rj.spiral_curve): the steady yaw rate against the rudder angle over "
            f"+-{math.degrees(md):g} deg for the nominal rudder and two straight-line-stable designs. The nominal "
            f"curve folds at {folds[0].rudder_deg:+.2f} and {folds[-1].rudder_deg:+.2f} deg (crosses): between them "
            f"two stable turns coexist (shaded, the spiral test's hysteresis loop of {nominal.loop_width_deg:.2f} deg) "
            "beside the saddles through x0 (dashed). The stable designs' curves are single-valued, and flatter: less "
            "yaw rate for the same rudder."),
        "manoeuvre_turning": (
            f"Turning circles from straight running at x0 ({DEFAULT_SPEED} m/s), rudder {math.degrees(md):g} deg as a "
            f"step at t = 0 (rj.turning_test): tracks (m), x along the original heading, y across it; circles at 90 "
            f"deg of heading change (advance, transfer), squares at 180 deg (tactical diameter). The nominal tactical "
            f"diameter is {tc.tactical_diameter:.2f} m ({tc.tactical_diameter_L:.2f} L), against "
            f"{turns['arm x2.2'].tactical_diameter:.2f} m with the arm x2.2: stability costs turning."),
        "manoeuvre_zigzag": (
            f"The 10/10 zig-zag of the nominal vehicle (rj.zigzag_test, the rudder as a step): heading (solid) and "
            f"rudder angle (dashed, positive to port) in degrees against time (s); dotted: the +-10 deg reversal "
            f"levels. The overshoots grow, {math.degrees(zz.first_overshoot):.1f} then "
            f"{math.degrees(zz.second_overshoot):.1f} deg: no straight-line stability."),
    }
    return {"designs": {k: {"area_scale": float(d.rudder.area / v.rudder.area), "arm_scale": float(d.rudder.arm / v.rudder.arm)}
                        for k, d in designs.items()},
            "spiral": {k: c.to_dict() for k, c in curves.items()},
            "turning_circle": {k: t.to_dict() for k, t in turns.items()},
            "zigzag": {k: z.to_dict() for k, z in zigzags.items()},
            "pullout": {k: p.to_dict() for k, p in pulls.items()},
            "criteria": {k: [c.to_dict() for c in lines] for k, lines in imo.items()},
            "figures": figs, "captions": captions, "statements": statements}


def trade_off_front(out: Path, n: int = 4) -> dict:
    """Beyond the paper: the trade-off of stability against turning (CFD preset), the least
    change at `n` margins from 0 to 0.3 for the area alone, the arm alone and both."""
    from . import design_front, stability_margin, steady_turning_diameter

    v = preset("cfd")
    margins = np.linspace(0.0, 0.3, int(n))
    front = design_front(v, margins)
    nominal = float(steady_turning_diameter(v).diameter_over_length)
    nominal_margin = float(stability_margin(v))
    figs = plotting.save(plotting.plot_design_front(front, nominal_diameter=nominal, nominal_margin=nominal_margin),
                         out / "trade_off_front", formats=_FORMATS)
    d = np.asarray(front.turning_diameter)
    ok = bool(np.all(np.asarray(front.feasible)) and np.all(np.asarray(front.turning_status) == 0))
    area, arm, both = (front.families.index(f) for f in ("area", "arm", "combined"))

    def span(f):
        return f"{d[f, 0]:.2f}-{d[f, -1]:.2f} L"

    tighter = ok and bool(np.all(d[area] < d[arm]))
    where = "" if tighter else f"not at margins {margins[~(d[area] < d[arm])].tolist()}"
    front_ok = ok and bool(np.all(np.diff(d, axis=1) >= 0))
    dc = front.to_dict()
    captions = {"trade_off_front": (
        f"Stability against turning (CFD preset): for each margin from 0 to {margins[-1]:g} the least rudder change, "
        f"enlarging the rudders alone (squares), moving them aft alone (triangles) or both (circles), against the "
        f"steady turning diameter at full rudder ({dc['turning_rudder_deg']:.1f} deg); colour: the change "
        f"(a - 1)^2 + (k - 1)^2. The dotted line is the nominal rudder's diameter, {nominal:.2f} L (margin "
        f"{nominal_margin:.2f}, unstable).")}
    statements = [
        _statement("moving the rudders aft for straight-line stability costs manoeuvrability (so they would move back "
                   "when it is preferred: Fig. 13)",
                   f"the arm alone at margin 0 (x{float(front.arm_scale[arm, 0]):.4f}) turns at {d[arm, 0]:.2f} L "
                   f"against {nominal:.2f} L nominal at full rudder",
                   "agree" if ok and d[arm, 0] > nominal else "differ"),
        _statement("(beyond the paper) at the same margin, enlarging the rudders keeps the turning diameter smaller "
                   "than moving them aft",
                   f"margins 0-{margins[-1]:g}: area alone {span(area)}, arm alone {span(arm)}, both (least change) "
                   f"{span(both)}", "new result" if tighter else "differ", where),
        _statement("(beyond the paper) along each family of least-change designs the diameter grows with the margin",
                   "diameters non-decreasing along all three families" if front_ok else "not monotone",
                   "new result" if front_ok else "differ"),
    ]
    return {"front": dc, "nominal_turning_diameter": nominal, "nominal_margin": nominal_margin, "figures": figs,
            "captions": captions, "statements": statements}



def codesign_stability(out: Path, samples: int = 16, steps: int = 20, horizon: float = 40.0) -> dict:
    """Beyond the paper: does straight-line stability pay under an autopilot, and how much?

    Integral line-of-sight path following of the CFD vehicle in `samples` Rayleigh(0.3
    m/s) currents of any direction (with the Monte Carlo's initial disturbances) over
    `horizon` s; the cost J = mean <e^2> + 100 m^2/rad^2 mean <delta^2> (docs/codesign.md)
    minimised by `remus_jax.codesign` in `steps` Adam steps per run: the gains alone for the
    nominal rudder, the gains alone for the passive-stable rudder of margin 0.05, and the
    rudder and gains together. Small sizes (reproduce runs in CI): `remus-jax codesign`
    runs the same at larger ones.
    """
    import optax

    from . import LineOfSight, codesign, parse_distribution, sample_currents, sample_disturbances

    v = preset("cfd")
    T = thrust_for_speed(v, DEFAULT_SPEED)
    currents = sample_currents(0, samples, parse_distribution("rayleigh:0.3", "speed"),
                               parse_distribution("uniform:0,360", "direction"))
    disturbances = sample_disturbances(0, samples, DEFAULT_SPEED)
    r = codesign(v, T, LineOfSight(ki=0.3), currents, t1=horizon, weight=100.0, steps=steps,
                 optimiser=optax.adam(0.15), disturbances=disturbances)
    d = r.to_dict()
    figs = plotting.save(plotting.plot_codesign_history(r), out / "codesign_history", formats=_FORMATS)
    g, p, c = (d["runs"][k] for k in ("gains_only", "passive_stable", "codesign"))

    def parts(run):
        x = run["cost"]
        return (f"J = {x['cost']:.4g} (mean squared cross-track {x['tracking']:.4g} m^2, rudder "
                f"{math.degrees(math.sqrt(x['effort'])):.2f} deg RMS)")

    saving = d["answer"]["saving_passive_vs_gains_only"]
    setting = (f"{samples} currents, {horizon:g} s, {steps} Adam steps per run; every failed sample "
               f"left out and counted: {g['cost']['failed']}, {p['cost']['failed']}, {c['cost']['failed']}")
    statements = [
        _statement(
            "(beyond the paper) does straight-line stability pay under an autopilot, and how much?",
            f"with the gains tuned for each: the nominal rudder (margin {g['stability_margin']:+.2f}) {parts(g)}; "
            f"the passive-stable rudder (area x{p['params']['area_scale']:.3f}, arm x{p['params']['arm_scale']:.3f}, "
            f"margin {p['stability_margin']:+.2f}) {parts(p)}: {abs(saving):.0%} "
            f"{'less' if saving > 0 else 'more'} ({setting})",
            "new result", "the cost prices the rudder angle, not the rudder's size: the model has no rudder drag"),
        _statement(
            "(beyond the paper) the rudder and the gains designed together",
            f"area x{c['params']['area_scale']:.3f}, arm x{c['params']['arm_scale']:.3f}, {parts(c)}, "
            f"{d['answer']['codesign_vs_gains_only']:.0%} below the nominal rudder's tuned gains; stability margin "
            f"{c['stability_margin']:+.3f}: straight-line {'stable' if c['straight_line_stable'] else 'unstable'}",
            "new result"),
    ]
    captions = {"codesign_history": (
        f"The expected closed-loop cost at each Adam step ({samples} sampled currents, {horizon:g} s of integral "
        "line-of-sight path following): the gains alone for the nominal rudder, the gains alone for the "
        "passive-stable rudder (margin 0.05), and the rudder and the gains together; dots mark the designs "
        "returned.")}
    return {"result": d, "figures": figs, "captions": captions, "statements": statements}


#: The results in the order they run: name -> function(out_dir) -> dict.
RESULTS: dict[str, Callable[[Path], dict]] = {
    "table5_verdicts": table5_verdicts,
    "eq15_criteria": eq15_criteria,
    "fig11": fig11,
    "fig12_eq17_eq18": fig12_eq17_eq18,
    "fig14": fig14,
    "minimal_change": minimal_change,
    "manoeuvres": manoeuvres,
    "robust_design": robust_design,
    "trade_off_front": trade_off_front,
    "montecarlo_designs": montecarlo_designs,
    "codesign_stability": codesign_stability,
}


def run_all(out, *, only=None, progress: Callable[[str], None] | None = None, force: bool = False) -> dict:
    """Run every result (or those named in `only`) into folder `out`; cached results are reused.

    Writes `out/cache/NAME.json` per result (atomically; `CACHE` names the folder), then
    `out/results.json` and `out/report.md` (`write_report`) over every result in the
    folder. Returns them.
    """
    out = Path(out)
    names = list(RESULTS) if only is None else list(only)
    unknown = [n for n in names if n not in RESULTS]
    if unknown:
        raise ParameterError("only", f"unknown result(s) {', '.join(unknown)}; known: {', '.join(RESULTS)}")
    cache = out / CACHE
    cache.mkdir(parents=True, exist_ok=True)
    combined = {}
    for i, name in enumerate(names, 1):
        path = cache / f"{name}.json"
        if path.exists() and not force:
            try:
                combined[name] = json.loads(path.read_text())
                if progress:
                    progress(f"[{i}/{len(names)}] {name}: cached")
                continue
            except json.JSONDecodeError:
                pass  # a write cut short: redo it
        if progress:
            progress(f"[{i}/{len(names)}] {name} ...")
        start = time.perf_counter()
        result = RESULTS[name](out)
        result["wall_s"] = time.perf_counter() - start
        _write_json(path, result)
        combined[name] = result
    # The report and results.json cover every result in the folder, not only this run's.
    for name in RESULTS:
        path = cache / f"{name}.json"
        if name not in combined and path.exists():
            try:
                combined[name] = json.loads(path.read_text())
            except json.JSONDecodeError:
                continue
    combined = {name: combined[name] for name in RESULTS if name in combined}
    _write_json(out / "results.json", combined)
    write_report(combined, out / "report.md")
    return combined


def _write_text(path: Path, text: str) -> None:
    """`text` into `path` through a temporary file renamed at the end: an interrupted run
    never leaves a half-written file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _write_json(path: Path, obj) -> None:
    """`obj` as strict JSON (NaN and +-inf, such as an inf rudder rate, as null), atomically."""
    _write_text(path, json.dumps(json.loads(json.dumps(obj), parse_constant=lambda _: None), indent=2,
                                 allow_nan=False))


def _summary(results: dict) -> str:
    """One line: how many statements agree (and how many of those the paper rounds), differ, are new."""
    rows = [s for res in results.values() for s in res.get("statements", [])]
    count = {}
    for s in rows:
        count[s["verdict"]] = count.get(s["verdict"], 0) + 1
    rounded = sum(1 for s in rows if s["verdict"] == "agree" and s["reason"].startswith("agrees (the paper rounds)"))
    parts = [f"{count.pop('agree', 0)} agree" + (f" ({rounded} where the paper rounds)" if rounded else ""),
             f"{count.pop('differ', 0)} differ"]
    if "new result" in count:
        parts.append(f"{count.pop('new result')} new results beyond the paper")
    parts += [f"{n} {verdict}" for verdict, n in count.items()]
    return f"**Summary:** {len(rows)} statements over {len(results)} results: " + ", ".join(parts) + "."


def write_report(results: dict, path, *, figure_dir: str = "", title: str | None = None,
                 note: str | None = None) -> Path:
    """A Markdown report: a summary line, then each statement of the paper beside the
    computed value and a verdict, then the figures, each with its caption.

    **Arguments:** `results` (name -> result dict, as `run_all` returns); `path` the file
    to write; `figure_dir` a prefix of the figures' links (e.g. "figures/"); `title`,
    `note` replace the heading and add a line under it.

    **Returns:** the path written.
    """
    lines = [f"# {title or 'Li & Su (ISOPE 2015), reproduced with remus_jax'}", ""]
    if note:
        lines += [note, ""]
    lines += [
        _summary(results),
        "",
        "Each row sets a statement of the paper beside what remus_jax computes. Coefficients:",
        "Table 5 (CFD or Prestero column) with Table 6 and a22 = 35.5 kg (the extracted",
        "Table 6 prints -17.9, the Yuv value in the wrong row); U0 = 1.5 m/s.",
        "",
        "| result | the paper | computed | verdict | why they differ / note |",
        "| --- | --- | --- | --- | --- |",
    ]

    def cell(text):
        return str(text).replace("|", "\\|")  # a bar inside a cell would split the column

    for name, res in results.items():
        for s in res.get("statements", []):
            row = (name, s["paper"], s["computed"], s["verdict"], s["reason"])
            lines.append("| " + " | ".join(cell(x) for x in row) + " |")
    shown = []
    for res in results.values():
        pngs = {Path(f).stem: Path(f).name for f in res.get("figures", []) if f.endswith(".png")}
        captions = res.get("captions")
        if captions is None:
            shown += [(stem, name, None) for stem, name in pngs.items()]
        else:  # the captioned figures; copies under other names are not shown twice
            shown += [(stem, pngs[stem], text) for stem, text in captions.items() if stem in pngs]
    if shown:
        lines += ["", "## Figures"]
        for stem, name, text in shown:
            lines += ["", f"![{stem}]({figure_dir}{name})"]
            if text:
                lines += ["", f"*{stem}:* {text}"]
    p = Path(path)
    _write_text(p, "\n".join(lines) + "\n")
    return p


def publish(out, docs="docs") -> list[str]:
    """Copy the PNG figures of a `remus-jax reproduce --out OUT` folder into `DOCS/figures/`
    and write `DOCS/validation.md`, the report with its figures linked there.

    **Returns:** the paths written.
    """
    out, docs = Path(out), Path(docs)
    results = json.loads((out / "results.json").read_text())
    (docs / "figures").mkdir(parents=True, exist_ok=True)
    written = []
    for res in results.values():
        for f in res.get("figures", []):
            if f.endswith(".png"):
                target = docs / "figures" / Path(f).name
                shutil.copyfile(out / Path(f).name, target)
                written.append(str(target))
    note = ("Generated by `remus-jax reproduce --out results` and `remus_jax.reproduce.publish(\"results\")` "
            "(docs/reproduce.md): the report of `results/report.md` with its figures in docs/figures/.")
    written.append(str(write_report(results, docs / "validation.md", figure_dir="figures/", title="Validation report",
                                    note=note)))
    return written


def experiment_main(name: str, argv=None) -> None:
    """The command line of one script in experiments/: `python experiments/NAME.py [--out DIR]`.

    Enables float64, recomputes result `name` into DIR (default `reproduce_out`) and
    updates DIR/report.md and DIR/results.json.
    """
    import argparse

    import jax

    jax.config.update("jax_enable_x64", True)
    doc = (RESULTS[name].__doc__ or name).strip().splitlines()[0]
    ap = argparse.ArgumentParser(prog=f"experiments/{name}.py", description=doc)
    ap.add_argument("--out", default="reproduce_out", help="output folder (default: reproduce_out)")
    args = ap.parse_args(argv)
    results = run_all(args.out, only=[name], progress=print, force=True)
    for s in results[name]["statements"]:
        print(f"[{s['verdict']}] {s['paper']} -> {s['computed']}")
