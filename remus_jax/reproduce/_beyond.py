"""Results beyond the paper: the minimal combined rudder change, a robust design, the
manoeuvres of three designs, the trade-off front, Monte Carlo of currents and the co-design
of the rudder and the gains."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import (
    critical_scale,
    find_equilibria,
    imo_criteria,
    manoeuvre_history,
    optimise_rudder,
    plotting,
    preset,
    pullout_test,
    scale_rudder,
    spiral_curve,
    stability_map,
    stack_vehicles,
    thrust_for_speed,
    turning_test,
    zigzag_test,
)
from ..tables import DEFAULT_SPEED
from ._common import _FORMATS, _statement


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
    r = optimise_rudder(stack_vehicles([preset("cfd"), preset("prestero")]), 0.05, robust=True).to_dict()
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
    from .. import Rayleigh, Uniform, run_montecarlo

    v, T, best, opt, vehicles = _designs()
    kw = dict(speed=Rayleigh(0.5), direction=Uniform(0, 360), disturbance="default", horizon=300.0, seed=0,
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
    from .. import design_front, stability_margin, steady_turning_diameter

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

    from .. import LineOfSight, Rayleigh, Uniform, codesign, sample_currents, sample_disturbances

    v = preset("cfd")
    T = thrust_for_speed(v, DEFAULT_SPEED)
    currents = sample_currents(0, samples, Rayleigh(0.3), Uniform(0, 360))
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
