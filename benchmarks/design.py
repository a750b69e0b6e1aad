"""Benchmark: rudder design, one problem and a batch of 10^4, against a loop of scipy SLSQP.

    python benchmarks/design.py [--n 10000] [--scipy-n 300] [--repeat 5] [--devices 1]

The batch is 10^4 design problems (minimal relative change, margin 0) over random +-10%
perturbations of the CFD preset's hydrodynamic coefficients. remus_jax solves them in one
vmapped, jitted call (its default KKT Newton solver, and for comparison the augmented
Lagrangian alone; the methods are in METHODS below); scipy SLSQP (on an independent
numpy model) solves a subset one by one, in one process. The designs are compared on
that subset. Every timing is a first call (compilation and a run) and then `--repeat`
calls, all kept; one design is timed `--one-reps` times.

Writes docs/benchmarks/design.json (`--out DIR`), with `--json` also prints it.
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

# The independent numpy model of the tests (it imports nothing from remus_jax).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reference import scale_params as scaled  # noqa: E402
from reference import sway_yaw_matrix  # noqa: E402

# The design solvers timed, as values (`solver=`).
METHODS = {
    "remus_jax_batch": {},  # the default: KKTNewton(), augmented Lagrangian as the fallback
    "remus_jax_batch_augmented_lagrangian": {"solver": rj.AugmentedLagrangian()},
}


def slsqp(p, margin):
    def cons(x):
        J = sway_yaw_matrix(scaled(p, x[0], x[1]))
        t, d = np.trace(J), np.linalg.det(J)
        return np.array([-(t + 2 * margin), d + margin * t + margin**2])

    res = scipy.optimize.minimize(
        lambda x: (x[0] - 1) ** 2 + (x[1] - 1) ** 2, [1.0, 1.0], method="SLSQP",
        bounds=((0.25, 4.0), (0.25, 4.0)), constraints=[{"type": "ineq", "fun": cons}],
        options=dict(ftol=1e-12, maxiter=500),
    )
    return res.x, res.success


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=10_000, help="design problems in the batch")
    ap.add_argument("--scipy-n", type=int, default=300, help="problems solved by the scipy loop")
    ap.add_argument("--margin", type=float, default=0.0)
    ap.add_argument("--repeat", type=int, default=5, help="timed calls of each batch method and of the scipy loop")
    ap.add_argument("--one-reps", type=int, default=50, help="timed calls of one design")
    ap.add_argument("--devices", type=int, default=1,
                    help="CPU devices to split the batch across (>1 has been seen to hang on CPU; see remus_jax.sharding)")
    add_output_args(ap)
    args = ap.parse_args(argv)
    jax.config.update("jax_num_cpu_devices", args.devices)  # before JAX starts its backend
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    D, k = args.devices, args.repeat

    v = rj.preset("cfd")
    timings = {}
    _, timings["remus_jax_one"] = repeat_timing(lambda: rj.optimise_rudder(v, args.margin).area_scale,
                                                args.one_reps, items=1, devices=1)
    log(f"one design: median {timings['remus_jax_one']['median_s'] * 1e3:.3f} ms "
        f"after a {timings['remus_jax_one']['first_call_s']:.2f} s first call")

    batch = rj.perturbed_vehicles(v, jax.random.key(0), args.n, percent=10.0)
    devices = jax.devices()[:D] if D > 1 else None
    res = {}
    for name, kw in METHODS.items():
        res[name], timings[name] = repeat_timing(
            lambda: rj.optimise_rudder(batch, args.margin, devices=devices, **kw), k, items=args.n, devices=D)
        t = timings[name]
        log(f"{name}: median {t['median_s']:.3f} s for {args.n} ({t['per_s']['median']:.0f} designs/s), "
            f"first call {t['first_call_s']:.2f} s")
    kkt, al = res["remus_jax_batch"], res["remus_jax_batch_augmented_lagrangian"]
    al_diff = float(max(np.max(np.abs(np.asarray(kkt.area_scale - al.area_scale))),
                        np.max(np.abs(np.asarray(kkt.arm_scale - al.arm_scale)))))

    # scipy loop over the first scipy_n problems, on the same perturbed coefficients.
    hull_fields = rj.tables.INERTIA_FIELDS + rj.tables.HYDRO_FIELDS
    tot = {f: np.asarray(getattr(batch, f)) for f in rj.tables.HYDRO_FIELDS}
    tot.update({f: np.asarray(getattr(batch.hull, f)) for f in rj.tables.INERTIA_FIELDS})
    n_s = min(args.scipy_n, args.n)
    problems = [{f: float(tot[f][i]) for f in hull_fields} for i in range(n_s)]
    walls = []
    for _ in range(k):
        t0 = time.perf_counter()
        sols = [slsqp(p, args.margin) for p in problems]
        walls.append(time.perf_counter() - t0)
    timings["scipy_slsqp_loop"] = summarise(walls, items=n_s, devices=1)
    xs = np.array([x for x, _ in sols])
    ok = np.array([s for _, s in sols])
    ours = np.stack([np.asarray(kkt.area_scale[:n_s]), np.asarray(kkt.arm_scale[:n_s])], axis=1)
    diff = float(np.max(np.abs(ours - xs)[ok]))
    log(f"scipy SLSQP: median {timings['scipy_slsqp_loop']['median_s'] / n_s * 1e3:.2f} ms per problem "
        f"({n_s} solved), max |design diff| {diff:.2e}")

    def ratio(a, b):
        assert timings[a]["devices"] == timings[b]["devices"], (a, b)  # like with like
        return timings[a]["per_s"]["median"] / timings[b]["per_s"]["median"]

    results = {
        "ratios": {"remus_jax_batch_vs_augmented_lagrangian": ratio("remus_jax_batch", "remus_jax_batch_augmented_lagrangian")}
        # scipy runs in one process: compared only with remus_jax on one device.
        | ({"remus_jax_batch_vs_scipy_slsqp_loop": ratio("remus_jax_batch", "scipy_slsqp_loop")} if D == 1 else {}),
        "batch_fallbacks_to_augmented_lagrangian": int(np.sum(np.asarray(kkt.method))),
        "max_abs_diff_kkt_vs_augmented_lagrangian": al_diff,
        "scipy_success_fraction": float(np.mean(ok)),
        "batch_converged_fraction": float(np.mean(np.asarray(kkt.converged))),
        "max_abs_design_diff": diff,
    }
    doc = payload("design", sizes={"n": args.n, "scipy_n": n_s, "margin": args.margin, "repeat": k,
                                   "one_reps": args.one_reps, "devices": D}, timings=timings, results=results)
    emit("design", doc, args, log)


if __name__ == "__main__":
    main()
