"""Benchmark: one identification (docs/identification.md) by `rj.identify` against scipy's
`least_squares` with finite-difference Jacobians on the same problem, and a batch of
seeded fits in one call against a loop of single fits.

    python benchmarks/identify.py [--duration 60] [--rate 10] [--segment 10] [--repeat 3] [--scipy-repeat 1]
                                  [--seed 0] [--coverage 0] [--batch 1024] [--loop 16]

The run: a digital zig-zag of the true vehicle (the CFD preset with Yuv, Nuv, Yur, Nur
changed by +15, -12, +12, -15 %) at 13.6 deg switched at +-20 deg of heading, `--duration`
s at `--rate` Hz, in a current of 0.3 m/s towards 60 deg, made by the independent scipy
reference of tests/identify_reference.py with seeded noise at a REMUS's navigation accuracy
(0.05 m, 0.2 deg, 0.01 m/s, 0.2 deg/s). The fit: the four coefficients and the current
from the CFD preset and the default start, multiple shooting with `--segment` s segments.

(a) `rj.identify` (Levenberg-Marquardt, optimistix's steps, the Jacobian by forward-mode AD
through the fixed-step Tsit5 integration of its default `step`, 0.1 s): a first call
(compilation and a run), then `--repeat` warm calls.
(b) `scipy.optimize.least_squares` (its "lm", MINPACK, with 2-point finite differences)
on the same residuals (the package's own residual function at the same `step`, jitted,
called with numpy arrays) from the same start, to the same tolerance on the parameters (`xtol`, `ftol` the
package's `tol`): `--scipy-repeat` calls after one warm-up of the residual function. The
two solutions' coefficients are compared (`agree`: within 1 % of a standard error), and
the ratio of the warm medians recorded. (c) With `--coverage N`, N more fits of the same
run with the noise seeded 1 .. N (warm, one after another): the fraction of the
coefficients within 2 (and 3) stated standard errors of the truth, about 95 % (99.7 %)
when the errors are right. (d) With `--batch N` (0: skipped), the run with the noise seeded
1 .. N fitted in one call (`rj.identify(..., batch=True)`): a first call (compilation and a
run), then one warm call; and a loop of single fits (warm) of the first `--loop` of them,
its time scaled by N / loop to the batch's size; the batch's fits against the loop's
(`max_difference_vs_loop_in_std`), and the coverage over the batch. The load average at the
start is recorded. Writes docs/benchmarks/identify.json (`--out DIR`), with `--json` also
prints it.
"""

import argparse
import math
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import scipy.optimize  # noqa: E402

import remus_jax as rj  # noqa: E402
from remus_jax._identify import _fit  # noqa: E402
from _common import add_output_args, emit, payload, repeat_timing, summarise  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import identify_reference as ref  # noqa: E402

FIT = ("Yuv", "Nuv", "Yur", "Nur")
CURRENT = (0.3 * math.cos(math.radians(60.0)), 0.3 * math.sin(math.radians(60.0)))
TOL = rj.identify.__kwdefaults__["tol"]


def _coverage(z) -> dict:
    """The fraction of the finite |z-scores| below 2 and 3."""
    z = np.abs(np.asarray(z, dtype=float))
    ok = z[np.isfinite(z)]
    return {"within_2_std": float(np.mean(ok < 2)), "within_3_std": float(np.mean(ok < 3))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=60.0, help="length of the run (s)")
    ap.add_argument("--rate", type=float, default=10.0, help="samples per second")
    ap.add_argument("--segment", type=float, default=10.0, help="shooting segment (s)")
    ap.add_argument("--seed", type=int, default=0, help="the noise's seed")
    ap.add_argument("--repeat", type=int, default=3, help="warm calls of rj.identify")
    ap.add_argument("--scipy-repeat", type=int, default=1, help="calls of scipy least_squares")
    ap.add_argument("--coverage", type=int, default=0, help="seeded fits for the coverage of the stated errors")
    ap.add_argument("--batch", type=int, default=1024, help="seeded fits in one batched call (0: none)")
    ap.add_argument("--loop", type=int, default=16, help="single fits of the loop the batch is compared with")
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = (lambda *a: print(*a, file=sys.stderr, flush=True)) if args.json else print
    load = os.getloadavg()
    truth = ref.true_params()
    clean = ref.zigzag(truth, duration=args.duration, rate=args.rate, current=CURRENT)
    run = ref.noisy(clean, args.seed)
    vehicle = rj.preset("cfd")
    log(f"a {args.duration:g} s zig-zag at {args.rate:g} Hz, {len(FIT)} coefficients and the current; "
        f"load average {load[0]:.1f}")

    def package():
        return rj.identify(vehicle, run, FIT, current=True, segment=args.segment)

    fit, t_pkg = repeat_timing(package, args.repeat, items=1)
    log(f"rj.identify: first call {t_pkg['first_call_s']:.1f} s, warm median {t_pkg['median_s']:.2f} s, "
        f"{int(fit.iterations)} iterations, {rj.Status(int(fit.status)).name}")

    setup, data, _ = _fit.prepare(vehicle, run, FIT, current=True, heading_bias=False, noise=None,
                                  segment=args.segment, speed=None, thrust=None, rtol=1e-8, atol=1e-10,
                                  max_steps=100_000, step=_fit.STEP)
    res = jax.jit(lambda z: _fit.residuals(z, (setup, data)))
    n = _fit.n_identified(setup) + 6 * int(data.s0.shape[0])
    z0 = np.zeros(n)
    np.asarray(res(z0))  # compile the residual once, outside the timing
    evals = [0]

    def fun(z):
        evals[0] += 1
        return np.asarray(res(z))

    walls, sol = [], None
    for _ in range(args.scipy_repeat):
        evals[0] = 0
        t0 = time.perf_counter()
        sol = scipy.optimize.least_squares(fun, z0, jac="2-point", method="lm", xtol=TOL, ftol=TOL, gtol=1e-12)
        walls.append(time.perf_counter() - t0)
    t_scipy = summarise(walls, items=1, devices=1)
    coeffs_scipy = np.asarray(_fit._unpack(jax.numpy.asarray(sol.x), setup, data)[0])
    log(f"scipy least_squares (lm, 2-point): median {t_scipy['median_s']:.2f} s, {evals[0]} residual evaluations, "
        f"status {sol.status}")
    diff = np.abs(coeffs_scipy - fit.value) / fit.std
    agree = bool(np.all(diff < 0.01))
    speedup = t_scipy["median_s"] / t_pkg["median_s"]
    log(f"the coefficients agree within {float(np.max(diff)):.2g} standard errors; rj.identify is {speedup:.1f} "
        "times faster warm")
    true = np.array([truth[k] for k in FIT])
    z_scores = []
    for seed in range(1, args.coverage + 1):
        f = rj.identify(vehicle, ref.noisy(clean, seed), FIT, current=True, segment=args.segment)
        z_scores.append(((f.value - true) / f.std).tolist() if f.converged else [math.nan] * len(FIT))
    z = np.asarray(z_scores, dtype=float).reshape(-1, len(FIT))
    coverage = None if not z_scores else {"fits": len(z_scores), "converged": int(np.sum(np.isfinite(z[:, 0]))),
                                          **_coverage(z), "z_scores": z_scores}
    if coverage:
        log(f"coverage over {coverage['fits']} seeds: {100 * coverage['within_2_std']:.0f} % within 2 standard "
            f"errors, {100 * coverage['within_3_std']:.0f} % within 3")
    timings = {"identify": t_pkg, "scipy_least_squares": t_scipy}
    batch = None
    if args.batch > 0:
        runs = [ref.noisy(clean, seed) for seed in range(1, args.batch + 1)]

        def batched():
            return rj.identify(vehicle, runs, FIT, current=True, segment=args.segment, batch=True)

        fits, t_batch = repeat_timing(batched, 1, items=args.batch, devices=len(jax.devices()))
        log(f"rj.identify(batch=True) of {args.batch} fits: first call {t_batch['first_call_s']:.1f} s, warm "
            f"{t_batch['median_s']:.2f} s")
        m = min(args.loop, args.batch)
        loop_walls, singles = [], []
        for i in range(m):
            t0 = time.perf_counter()
            singles.append(rj.identify(vehicle, runs[i], FIT, current=True, segment=args.segment))
            loop_walls.append(time.perf_counter() - t0)
        t_loop = summarise([sum(loop_walls)], items=m, devices=1)
        scaled = t_loop["median_s"] * args.batch / m
        vs_loop = float(max(np.max(np.abs(fits[i].value - s.value) / s.std) for i, s in enumerate(singles)))
        ok = np.asarray(fits.converged)
        zb = np.where(ok[:, None], (np.asarray(fits.value) - true) / np.asarray(fits.std), np.nan)
        batch = {"fits": args.batch, "converged": int(np.sum(ok)), "loop_fits": m, "loop_scaled_s": scaled,
                 "speedup_vs_loop": scaled / t_batch["median_s"], "max_difference_vs_loop_in_std": vs_loop,
                 "median_iterations": float(np.median(np.asarray(fits.iterations))), **_coverage(zb)}
        timings.update({"identify_batch": t_batch, "identify_loop": t_loop})
        log(f"a loop of {m} single fits: {t_loop['median_s']:.1f} s, {scaled:.0f} s scaled to {args.batch}: the batch "
            f"is {batch['speedup_vs_loop']:.1f} times faster; the fits agree within {vs_loop:.2g} standard errors; "
            f"{100 * batch['within_2_std']:.1f} % within 2 standard errors, {100 * batch['within_3_std']:.1f} % "
            "within 3")
    results = {
        "coefficients": {k: {"value": float(v), "std": float(s), "true": float(t), "scipy": float(c)}
                         for k, v, s, t, c in zip(FIT, fit.value, fit.std, true, coeffs_scipy)},
        "current": fit.current, "true_current": {"speed": 0.3, "direction_deg": 60.0},
        "iterations": int(fit.iterations), "converged": fit.converged, "tol": TOL,
        "scipy": {"status": int(sol.status), "residual_evaluations": int(evals[0]), "cost": float(sol.cost)},
        "agree": agree, "max_difference_in_std": float(np.max(diff)), "speedup_warm": speedup,
        "coverage": coverage, "batch": batch, "load_average": [round(x, 2) for x in load],
        "machine": (f"shared: load average {load[0]:.1f} on {os.cpu_count()} cores at the start (other jobs ran "
                    "alongside; the timings are slower than on a quiet machine, the ratios measured in one run)")
        if load[0] > 0.5 * (os.cpu_count() or 1) else "quiet",
    }
    sizes = {"duration_s": args.duration, "rate_hz": args.rate, "segment_s": args.segment,
             "samples": int(run["t"].size), "parameters": n, "residuals": int(np.asarray(res(z0)).size),
             "batch": args.batch}
    emit("identify", payload("identify", sizes=sizes, timings=timings, results=results), args, log)


if __name__ == "__main__":
    main()
