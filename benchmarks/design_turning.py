"""Benchmark: turning-constrained rudder design, a batch of 10^4 problems in one compiled
call, against a loop of scipy SLSQP with the same constraints.

    python benchmarks/design_turning.py [--n 10000] [--scipy-n 100] [--repeat 3] [--margin 0.05] [--diameter 4.5]

The batch is `--n` design problems (minimal relative change with margin `--margin` and the
steady turning diameter at full rudder at most `--diameter` body lengths) over random
+-10% perturbations of the CFD preset's hydrodynamic coefficients. remus_jax solves them
in one call of `optimise_rudder` (its default KKT Newton solver, with the steady
turn solved jointly with the KKT conditions, each design verified by the nested
steady-turn solve). scipy SLSQP solves a subset one by one in one process, on the
independent numpy model of the tests (tests/reference.py: Eq. 10 with the fin force),
the steady turn by `fsolve` and the constraints' Jacobians by central differences; the
designs are compared on that subset. Every timing is a first call (compilation and a
run) and then `--repeat` calls, all kept.

Writes docs/benchmarks/design_turning.json (`--out DIR`), with `--json` also prints it.
`python benchmarks/render.py` puts it in the docs.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import scipy.optimize  # noqa: E402

import remus_jax as rj  # noqa: E402
from _common import add_output_args, emit, payload, repeat_timing, summarise  # noqa: E402

# The independent numpy model of the tests (it imports nothing from remus_jax).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reference import RUDDER, fin_rates, scale_params, sway_yaw_matrix  # noqa: E402

FULL = math.radians(13.6)  # the nominal rudder's maximum deflection
L = 1.33


def diameter(p, a, k, U0=1.5):
    """The steady turning diameter (body lengths) at full rudder of the totals `p` with the
    rudder scaled by (a, k): fsolve on Eq. 10 with the fin force, from a port turn."""
    q = scale_params(p, a, k)
    rud = dict(RUDDER, area=RUDDER["area"] * a, arm=RUDDER["arm"] * k)
    T = -q["Xuu"] * U0**2
    nu = scipy.optimize.fsolve(lambda y: fin_rates(y, q, T, FULL, rud), [0.6 * U0, 0.15 * U0, -0.25 * U0],
                               xtol=1e-13, full_output=True)[0]
    return 2 * math.hypot(nu[0], nu[1]) / abs(nu[2]) / L


def slsqp(p, margin, D):
    def cons(x):
        J = sway_yaw_matrix(scale_params(p, x[0], x[1]))
        t, d = np.trace(J), np.linalg.det(J)
        return np.array([-(t + 2 * margin), d + margin * t + margin**2, D - diameter(p, x[0], x[1])])

    def jac(x, h=1e-6):
        return np.array([(cons(x + h * e) - cons(x - h * e)) / (2 * h) for e in np.eye(2)]).T

    res = scipy.optimize.minimize(
        lambda x: (x[0] - 1) ** 2 + (x[1] - 1) ** 2, [1.0, 1.0], jac=lambda x: 2 * (x - 1), method="SLSQP",
        bounds=((0.25, 4.0), (0.25, 4.0)), constraints=[{"type": "ineq", "fun": cons, "jac": jac}],
        options=dict(ftol=1e-14, maxiter=500))
    return res.x, res.success


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=10_000, help="design problems in the batch")
    ap.add_argument("--scipy-n", type=int, default=100, help="problems solved by the scipy loop")
    ap.add_argument("--margin", type=float, default=0.05)
    ap.add_argument("--diameter", type=float, default=4.5, help="the largest steady turning diameter (body lengths)")
    ap.add_argument("--repeat", type=int, default=3, help="timed calls of the batch and of the scipy loop")
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    k = args.repeat

    v = rj.preset("cfd")
    batch = rj.perturbed_vehicles(v, jax.random.key(0), args.n, percent=10.0)
    timings = {}
    res, timings["remus_jax_batch"] = repeat_timing(
        lambda: rj.optimise_rudder(batch, args.margin, max_turning_diameter=args.diameter), k, items=args.n)
    t = timings["remus_jax_batch"]
    log(f"remus_jax: median {t['median_s']:.3f} s for {args.n} ({t['per_s']['median']:.0f} designs/s), "
        f"first call {t['first_call_s']:.1f} s")

    tot = {f: np.asarray(getattr(batch, f)) for f in rj.tables.HYDRO_FIELDS}
    tot.update({f: np.asarray(getattr(batch.hull, f)) for f in rj.tables.INERTIA_FIELDS})
    n_s = min(args.scipy_n, args.n)
    problems = [{f: float(tot[f][i]) for f in rj.tables.INERTIA_FIELDS + rj.tables.HYDRO_FIELDS} for i in range(n_s)]
    walls = []
    for _ in range(k):
        t0 = time.perf_counter()
        sols = [slsqp(p, args.margin, args.diameter) for p in problems]
        walls.append(time.perf_counter() - t0)
    timings["scipy_slsqp_loop"] = summarise(walls, items=n_s, devices=1)
    xs = np.array([x for x, _ in sols])
    ok = np.array([s for _, s in sols])
    ours = np.stack([np.asarray(res.area_scale[:n_s]), np.asarray(res.arm_scale[:n_s])], axis=1)
    diff = float(np.max(np.abs(ours - xs)[ok])) if np.any(ok) else math.nan
    log(f"scipy SLSQP: median {timings['scipy_slsqp_loop']['median_s'] / n_s * 1e3:.1f} ms per problem "
        f"({n_s} solved, {int(np.sum(ok))} successful), max |design diff| {diff:.2e}")

    active = np.asarray(res.active)
    turning = rj.tables.DESIGN_CONSTRAINTS.index("turning_diameter")
    results = {
        "ratios": {"remus_jax_batch_vs_scipy_slsqp_loop":
                   timings["remus_jax_batch"]["per_s"]["median"] / timings["scipy_slsqp_loop"]["per_s"]["median"]},
        "batch_methods": {name: int(np.sum(np.asarray(res.method) == i))
                          for i, name in enumerate(rj.tables.DESIGN_METHODS + ("max_margin",))},
        "batch_converged_fraction": float(np.mean(np.asarray(res.converged))),
        "batch_turning_active_fraction": float(np.mean(active[:, turning])),
        "max_turning_diameter_achieved": float(np.max(np.asarray(res.turning_diameter))),
        "scipy_success_fraction": float(np.mean(ok)),
        "max_abs_design_diff": diff,
    }
    doc = payload("design_turning", sizes={"n": args.n, "scipy_n": n_s, "margin": args.margin,
                                           "max_turning_diameter": args.diameter, "repeat": k, "devices": 1},
                  timings=timings, results=results)
    emit("design_turning", doc, args, log)


if __name__ == "__main__":
    main()
