"""Benchmark: the whole spiral curve by continuation against a grid of scipy root finds.

    python benchmarks/spiral.py [--grid 101] [--batch 64] [--repeat 5]

(a) `remus_jax.spiral_curve` of the nominal CFD vehicle at U0 = 1.5 m/s over +-13.6 deg:
the continuation of every steady turn through x0, both folds located to 1e-10, and the
equilibria at the two rudder bounds; (b) `remus_jax.spiral_curve` of a batch of `--batch`
designs (the CFD vehicle's hydrodynamic coefficients perturbed by +-10 %); (c) what one
does without continuation: at each of `--grid` rudder angles evenly inside the same range,
`scipy.optimize.fsolve` from a grid of 24 starts on the independent numpy Eq. 10 model
with the rudder term (tests/reference.py), deduplicated: a grid of root finds, one
process. The grid is compared with the curve (every root on the curve's cubic Hermite
interpolation between its points) and gives the folds only to within its spacing. Every
timing is a first call (compilation and a run) and then `--repeat` calls, all kept.

Writes docs/benchmarks/spiral.json (`--out DIR`), with `--json` also prints it.
`python benchmarks/render.py` puts it in the docs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import scipy.optimize  # noqa: E402

import remus_jax as rj  # noqa: E402
from _common import add_output_args, emit, payload, repeat_timing, summarise  # noqa: E402

# The independent numpy model of the tests (it imports nothing from remus_jax), and its
# reading of a branch between points: one definition, in tests/reference.py.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reference import RUDDER, fin_rates, hermite_at, totals  # noqa: E402

U0 = 1.5
STARTS = np.stack(np.meshgrid([0.8, 1.4], [-0.2, 0.0, 0.2], [-0.35, -0.1, 0.1, 0.35]), -1).reshape(-1, 3)


def scipy_grid(p, T, angles):
    """Every forward equilibrium fsolve finds from STARTS at each rudder angle."""
    out = []
    for dr in angles:
        found = []
        for start in STARTS:
            nu, _, ok, _ = scipy.optimize.fsolve(
                lambda n: fin_rates(n, p, T, dr, RUDDER) if n[0] > 0 else [1e3, 1e3, 1e3], start, xtol=1e-12,
                full_output=True)
            if ok == 1 and np.max(np.abs(fin_rates(nu, p, T, dr, RUDDER))) < 1e-10:
                if not any(np.max(np.abs(nu - f)) < 1e-7 for f in found):
                    found.append(nu)
        out.append(found)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", type=int, default=101, help="rudder angles of the scipy grid inside +-13.6 deg")
    ap.add_argument("--batch", type=int, default=64, help="designs in the batched spiral_curve call")
    ap.add_argument("--repeat", type=int, default=5, help="timed calls of each method")
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    k = args.repeat

    v = rj.preset("cfd")
    T = float(rj.thrust_for_speed(v, U0))
    md = float(v.rudder.max_deflection)
    timings = {}
    curve, timings["remus_jax_spiral_curve"] = repeat_timing(lambda: rj.spiral_curve(v, T), k, items=1)
    t = timings["remus_jax_spiral_curve"]
    log(f"spiral_curve: median {t['median_s'] * 1e3:.1f} ms, first call {t['first_call_s']:.1f} s; "
        f"{len(curve)} points, folds {[round(f.rudder_deg, 6) for f in curve.folds]} deg")

    batch = rj.perturbed_vehicles(v, jax.random.key(0), args.batch, percent=10.0)
    curves, timings["remus_jax_spiral_curve_batch"] = repeat_timing(
        lambda: rj.spiral_curve(batch, T), k, items=args.batch)
    t = timings["remus_jax_spiral_curve_batch"]
    log(f"spiral_curve of a batch: median {t['median_s']:.3f} s for {args.batch} designs "
        f"({t['per_s']['median']:.1f} curves/s), first call {t['first_call_s']:.1f} s")

    angles = np.linspace(-md, md, args.grid + 2)[1:-1]  # inside the range: the curve's ends lie on its bounds
    p = totals("cfd")
    walls = []
    for _ in range(k):
        t0 = time.perf_counter()
        roots = scipy_grid(p, T, angles)
        walls.append(time.perf_counter() - t0)
    timings["scipy_grid"] = summarise(walls, items=1, devices=1)
    log(f"scipy grid of {args.grid} angles: median {timings['scipy_grid']['median_s']:.2f} s")

    # The grid against the curve: every root on the curve, and the folds it brackets.
    diffs, missing = [], 0
    for dr, found in zip(angles, roots):
        on_curve = []
        for x in (x * U0 for m in curve.marches if m is not None for x in hermite_at(m, dr)):
            if not any(np.max(np.abs(x - c)) < 1e-9 for c in on_curve):  # x0 starts both marches from it
                on_curve.append(x)
        missing += abs(len(on_curve) - len(found))
        for nu in found:
            diffs.append(min(np.max(np.abs(nu - c)) for c in on_curve) if on_curve else np.inf)
    counts = np.array([len(f) for f in roots])
    multi = angles[counts > 1]
    grid_fold = float(np.rad2deg(multi.max())) if multi.size else None
    fold = max(f.rudder_deg for f in curve.folds)
    results = {
        "ratios": {"remus_jax_spiral_curve_vs_scipy_grid":
                   timings["remus_jax_spiral_curve"]["per_s"]["median"] / timings["scipy_grid"]["per_s"]["median"]},
        "folds_deg": [f.rudder_deg for f in curve.folds],
        "fold_sigma_min": max(f.sigma_min for f in curve.folds),
        "loop_width_deg": curve.loop_width_deg,
        "curve_points": len(curve),
        "grid_spacing_deg": float(np.rad2deg(angles[1] - angles[0])),
        "grid_fold_bracket_error_deg": None if grid_fold is None else fold - grid_fold,
        "grid_roots": int(counts.sum()),
        "grid_roots_not_matched": int(missing),
        "max_abs_diff_grid_vs_curve": float(max(diffs)),
        "batch_ok_fraction": float(np.mean([c.ok for c in curves])),
    }
    log(f"curve vs grid: max |diff| {results['max_abs_diff_grid_vs_curve']:.1e} m/s or rad/s "
        f"(Hermite interpolation), {missing} unmatched; fold {fold:.10f} deg, the grid's bracket "
        f"{results['grid_fold_bracket_error_deg']:.3f} deg short of it")
    doc = payload("spiral", sizes={"grid": args.grid, "starts_per_angle": len(STARTS), "batch": args.batch,
                                   "repeat": k}, timings=timings, results=results)
    emit("spiral", doc, args, log)


if __name__ == "__main__":
    main()
