"""Benchmark: rudder design, one problem and a batch of 10^4, against a loop of scipy SLSQP.

    python benchmarks/design.py [--n 10000] [--scipy-n 300] [--devices 2] [--json]

The batch is 10^4 design problems (minimal relative change, margin 0) over random +-10%
perturbations of the CFD preset's hydrodynamic coefficients. remus_jax solves them in one
vmapped, jitted call (its default KKT Newton solver, and for comparison the augmented
Lagrangian alone); scipy SLSQP (on an independent numpy model) solves a subset one by
one and its rate is extrapolated. The designs are compared on that subset.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import scipy.optimize  # noqa: E402

import remus_jax as rj  # noqa: E402

# The independent numpy model of the tests (it imports nothing from remus_jax).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reference import scale_params as scaled  # noqa: E402
from reference import sway_yaw_matrix  # noqa: E402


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
    ap.add_argument("--devices", type=int, default=1,
                    help="CPU devices to split the batch across (>1 has been seen to hang on CPU; see remus_jax.sharding)")
    ap.add_argument("--json", action="store_true", help="print only the JSON result")
    args = ap.parse_args(argv)
    jax.config.update("jax_num_cpu_devices", args.devices)  # before JAX starts its backend
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print

    v = rj.preset("cfd")
    # One problem: compile, then time repeated calls.
    t0 = time.perf_counter()
    rj.optimise_rudder(v, args.margin).area_scale.block_until_ready()
    compile_one = time.perf_counter() - t0
    reps = 50
    t0 = time.perf_counter()
    for _ in range(reps):
        rj.optimise_rudder(v, args.margin).area_scale.block_until_ready()
    one_s = (time.perf_counter() - t0) / reps
    log(f"one design: {one_s * 1e3:.3f} ms after {compile_one:.2f} s compile")

    batch = rj.perturbed_vehicles(v, jax.random.key(0), args.n, percent=10.0)
    devices = jax.devices()[: args.devices] if args.devices > 1 else None
    t0 = time.perf_counter()
    rj.optimise_rudder_batch(batch, args.margin, devices=devices).area_scale.block_until_ready()
    compile_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = rj.optimise_rudder_batch(batch, args.margin, devices=devices)
    res.area_scale.block_until_ready()
    batch_s = time.perf_counter() - t0
    log(f"batch of {args.n}: {batch_s:.3f} s ({args.n / batch_s:.0f} designs/s), first call {compile_batch:.2f} s")
    fallbacks = int(np.sum(np.asarray(res.method)))
    # The general solver alone (the fallback of the default), for comparison.
    rj.optimise_rudder_batch(batch, args.margin, devices=devices, method="augmented_lagrangian").area_scale.block_until_ready()
    t0 = time.perf_counter()
    res_al = rj.optimise_rudder_batch(batch, args.margin, devices=devices, method="augmented_lagrangian")
    res_al.area_scale.block_until_ready()
    al_s = time.perf_counter() - t0
    al_diff = float(max(np.max(np.abs(np.asarray(res.area_scale - res_al.area_scale))),
                        np.max(np.abs(np.asarray(res.arm_scale - res_al.arm_scale)))))
    log(f"augmented Lagrangian alone: {al_s:.3f} s ({args.n / al_s:.0f} designs/s); max |diff| {al_diff:.1e}")

    # scipy loop over the first scipy_n problems, on the same perturbed coefficients.
    hull_fields = rj.INERTIA_FIELDS + rj.HYDRO_FIELDS
    tot = {k: np.asarray(getattr(batch, k)) for k in rj.HYDRO_FIELDS}
    tot.update({k: np.asarray(getattr(batch.hull, k)) for k in rj.INERTIA_FIELDS})
    n_s = min(args.scipy_n, args.n)
    xs, ok = [], []
    t0 = time.perf_counter()
    for i in range(n_s):
        x, success = slsqp({k: float(tot[k][i]) for k in hull_fields}, args.margin)
        xs.append(x)
        ok.append(success)
    scipy_each = (time.perf_counter() - t0) / n_s
    xs = np.array(xs)
    ours = np.stack([np.asarray(res.area_scale[:n_s]), np.asarray(res.arm_scale[:n_s])], axis=1)
    diff = float(np.max(np.abs(ours - xs)[np.array(ok)]))
    log(f"scipy SLSQP: {scipy_each * 1e3:.2f} ms per problem ({n_s} solved), max |design diff| {diff:.2e}")

    out = {
        "n": args.n,
        "margin": args.margin,
        "one_design_ms": one_s * 1e3,
        "one_design_compile_s": compile_one,
        "batch_s": batch_s,
        "batch_first_call_s": compile_batch,
        "designs_per_s": {"remus_jax_batch": args.n / batch_s, "remus_jax_one": 1 / one_s, "scipy_slsqp_loop": 1 / scipy_each,
                          "remus_jax_batch_augmented_lagrangian": args.n / al_s},
        "batch_fallbacks_to_augmented_lagrangian": fallbacks,
        "max_abs_diff_kkt_vs_augmented_lagrangian": al_diff,
        "speedup_batch_vs_scipy": (args.n / batch_s) * scipy_each,
        "scipy_solved": n_s,
        "scipy_success_fraction": float(np.mean(ok)),
        "batch_converged_fraction": float(np.mean(np.asarray(res.converged))),
        "max_abs_design_diff": diff,
        "devices": [str(d) for d in jax.devices()],
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
