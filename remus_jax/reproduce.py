"""Reproducing the paper's results, one function per result (used by `remus-jax reproduce`
and by the scripts in experiments/).

Each result function takes an output folder, computes with the public API only, writes
its figures (PNG and SVG) and returns a JSON-able dict with `statements`: the paper's
claim beside the computed value and a verdict (agree / differ, with the reason). The
runner caches each result in `DIR/results/NAME.json`, so a rerun redoes only what is
missing.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Callable

import numpy as np

from . import (
    DEFAULT_SPEED,
    Current,
    ParameterError,
    find_equilibria,
    phase_portrait,
    plotting,
    preset,
    sample_box,
    simulate,
    stability_criteria,
    stable_manifold,
    stack_vehicles,
    thrust_for_speed,
)
from . import critical_scale, optimise_rudder, robust_rudder, rudder_sweep, stability_map

__all__ = ["RESULTS", "run_all", "write_report"]

_FORMATS = ("png", "svg")
_CURRENT_SPEED = 0.5  # m/s; the paper does not state the speed used for Fig. 12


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


def fig11(out: Path, n: int = 2000) -> dict:
    """The calm-water phase portrait (CFD preset)."""
    v = preset("cfd")
    T = thrust_for_speed(v, DEFAULT_SPEED)
    p = phase_portrait(v, T, sample_box(n, DEFAULT_SPEED, seed=0))
    box = np.array([[0.0, 2.0], [-0.5, 0.5], [-0.5, 0.5]]) * DEFAULT_SPEED
    manifold, _ = stable_manifold(v, T, n=96, box=box)
    trajs = np.asarray(simulate(v, T, p.initial[:100], np.linspace(0, p.t1, 300)).ys)
    figs = plotting.save(plotting.plot_portrait(p, trajectories=trajs, manifold=manifold), out / "fig11_portrait", formats=_FORMATS)
    figs += plotting.save(plotting.plot_portrait_3d(p, trajectories=trajs, manifold=manifold), out / "fig11_portrait_3d", formats=_FORMATS)
    f = p.basin_fractions
    return {"basin_fractions": f, "failed": p.failed, "figures": figs, "statements": [_statement(
        "without control every initial state ends in one of the two turning circles; Ws of the saddle divides the basins",
        f"{n} random states over {p.t1:g} s: port {f['port turn']:.1%}, starboard {f['starboard turn']:.1%}, none {f['none']:.1%}",
        "agree" if f["none"] == 0 and p.failed == 0 else "differ")]}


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
    show_ts = np.linspace(0, 90, 1500)
    starts = sample_box(6, DEFAULT_SPEED, seed=3)
    traj = np.asarray(simulate(v, T, np.concatenate([starts, np.zeros((6, 3))], axis=1), show_ts, current=cur).ys)
    figs = plotting.save(plotting.plot_current(show_ts, traj, cur, find_equilibria(v, T)), out / "fig12_current", formats=_FORMATS)
    rel = lambda a, b: abs(a - b) / abs(b)  # noqa: E731
    return {
        "current_speed": _CURRENT_SPEED, "radius_eq17": R, "radius_simulated": radius, "period": P,
        "drift_per_turn_simulated": drift, "drift_per_turn_eq18": _CURRENT_SPEED * P,
        "limit_cycle_radius_simulated": cycle, "figures": figs,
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


def fig14(out: Path, points: int = 300) -> dict:
    """Bifurcation against the rudder arm factor and the area factor (CFD preset)."""
    v = preset("cfd")
    T = thrust_for_speed(v, DEFAULT_SPEED)
    res, figs = {}, []
    for which in ("arm", "area"):
        s = rudder_sweep(v, T, np.linspace(0.5, 3.0, points), which)
        res[which] = s.critical
        figs += plotting.save(plotting.plot_bifurcation(s), out / f"fig14_{which}", formats=_FORMATS)
    return {"critical_arm_scale": res["arm"], "critical_area_scale": res["area"], "figures": figs, "statements": [
        _statement("moving the rudders aft by a factor kappa larger than about 2 gives straight-line stability (pitchfork)",
                   f"critical arm factor {res['arm']:.4f}", "differ",
                   "a little under 2 with the paper's own Table 5/6 values: the paper rounds; the claim holds"),
        _statement("enlarging the rudders needs at least about twice the area",
                   f"critical area factor {res['area']:.4f}", "differ",
                   "a little under 2 with the paper's own Table 5/6 values: the paper rounds; the claim holds"),
    ]}


def minimal_change(out: Path) -> dict:
    """Beyond the paper: the smallest combined change of area and arm, at two margins."""
    v = preset("cfd")
    designs = {str(m): optimise_rudder(v, m).to_dict() for m in (0.0, 0.05)}
    a = np.linspace(0.25, 4.0, 121)
    grid = stability_map(v, a, a)
    best = optimise_rudder(v, 0.05)
    figs = plotting.save(plotting.plot_stability_map(a, a, grid, margin=0.05, result=best), out / "stability_map", formats=_FORMATS)
    d0 = designs["0.0"]
    return {"designs": designs, "figures": figs, "statements": [_statement(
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


def montecarlo_designs(out: Path, samples: int = 4096) -> dict:
    """Beyond the paper: Monte Carlo of currents, the nominal rudder against straight-line-stable ones."""
    from . import run_montecarlo, scale_rudder

    v = preset("cfd")
    T = thrust_for_speed(v, DEFAULT_SPEED)
    best = optimise_rudder(v, 0.05)
    opt = f"area x{best.area_scale:.3f}, arm x{best.arm_scale:.3f}"
    vehicles = {"nominal": v, "arm x2.2": scale_rudder(v, arm_scale=2.2),
                opt: scale_rudder(v, area_scale=best.area_scale, arm_scale=best.arm_scale)}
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
        f"full circle in 300 s; mean final position ({sn['final_x']['mean']:.1f}, {sn['final_y']['mean']:.1f}) m",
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
    return {"samples": samples, "optimised_design": best.to_dict(), "summaries": summaries,
            "median_heading_change_deg": median_turn, "figures": figs, "statements": statements}


#: The results in the order they run: name -> function(out_dir) -> dict.
RESULTS: dict[str, Callable[[Path], dict]] = {
    "table5_verdicts": table5_verdicts,
    "eq15_criteria": eq15_criteria,
    "fig11": fig11,
    "fig12_eq17_eq18": fig12_eq17_eq18,
    "fig14": fig14,
    "minimal_change": minimal_change,
    "robust_design": robust_design,
    "montecarlo_designs": montecarlo_designs,
}


def run_all(out, *, only=None, progress: Callable[[str], None] | None = None, force: bool = False) -> dict:
    """Run every result (or those named in `only`) into folder `out`; cached results are reused.

    Writes `out/results/NAME.json` per result (atomically), then `out/results.json` and
    `out/report.md` (`write_report`) over every result in the folder. Returns them.
    """
    out = Path(out)
    names = list(RESULTS) if only is None else list(only)
    unknown = [n for n in names if n not in RESULTS]
    if unknown:
        raise ParameterError("only", f"unknown result(s) {', '.join(unknown)}; known: {', '.join(RESULTS)}")
    cache = out / "results"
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
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(result, indent=2))
        tmp.replace(path)  # atomic: an interrupted run never leaves a half-written result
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
    (out / "results.json").write_text(json.dumps(combined, indent=2))
    write_report(combined, out / "report.md")
    return combined


def write_report(results: dict, path) -> Path:
    """A Markdown report: each statement of the paper beside the computed value and a verdict."""
    lines = [
        "# Li & Su (ISOPE 2015), reproduced with remus_jax",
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
    figs = [f for res in results.values() for f in res.get("figures", []) if f.endswith(".png")]
    if figs:
        lines += ["", "## Figures", ""]
        lines += [f"![{Path(f).stem}]({Path(f).name})" for f in figs]
    p = Path(path)
    p.write_text("\n".join(lines) + "\n")
    return p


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
