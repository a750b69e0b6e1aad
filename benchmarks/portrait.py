"""Benchmark: a phase portrait of 10^4 initial states over 100 s, four ways.

    python benchmarks/portrait.py [--n 10000] [--t1 100] [--rtol 1e-6] [--scipy-n 40] [--devices 2] [--json]
    python benchmarks/portrait.py --memory 100000      # peak memory of remus_jax for N = 10^5

(a) remus_jax.phase_portrait (its default method "lanes": Tsit5 with a step size per
trajectory, all trajectories advanced together in a structure-of-arrays layout, each
finished in closed form once inside the linear ball of a stable equilibrium, chunks of
8192 split across --devices CPU devices; also timed on one device, without the linear
tails, and with
method="one_system", the chunk as one diffrax system with max-norm step control, and
with dtype="float32"); (b) a loop of scipy.integrate.solve_ivp (RK45) over a subset, extrapolated; (c) a
plain jax.jit(jax.vmap(lambda y0: diffrax.diffeqsolve(...))); (d) the whole batch as one
diffrax system written out in the benchmark (what (a) does, without its checks). Same tolerances
(rtol, atol = rtol / 100) everywhere. Every method's error is measured against tight
references: scipy DOP853 (rtol 1e-13) on the scipy subset, and diffrax Dopri8 (rtol 1e-12)
on every state. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
if "--devices" in sys.argv:  # before JAX starts its backend
    jax.config.update("jax_num_cpu_devices", int(sys.argv[sys.argv.index("--devices") + 1]))

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optimistix as optx  # noqa: E402
import scipy.integrate  # noqa: E402

import remus_jax as rj  # noqa: E402


def best_of(k, fn):
    """The last result of `fn()` and its shortest wall time over `k` calls (the machine is noisy)."""
    walls = []
    for _ in range(k):
        t0 = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
    return out, min(walls)


def timed(fn, *args):
    out = fn(*args)
    jax.block_until_ready(out)
    t0 = time.perf_counter()
    out = fn(*args)
    jax.block_until_ready(out)
    return out, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--t1", type=float, default=100.0)
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--scipy-n", type=int, default=40)
    ap.add_argument("--memory", type=int, default=0, help="only measure peak memory of remus_jax for this N")
    ap.add_argument("--devices", type=int, default=1, help="CPU devices for remus_jax (also timed on one)")
    ap.add_argument("--repeat", type=int, default=3, help="remus_jax timings: the best of this many calls")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    rtol, atol = args.rtol, args.rtol / 100

    v = rj.preset("cfd")
    T = float(rj.thrust_for_speed(v, 1.5))
    if args.memory:
        y0 = rj.sample_box(args.memory, 1.5, seed=0)
        t0 = time.perf_counter()
        p = rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol)
        wall = time.perf_counter() - t0
        peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        t0 = time.perf_counter()
        rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol)
        again = time.perf_counter() - t0
        print(json.dumps({"n": args.memory, "devices": len(jax.devices()), "peak_rss_mib": peak_mib,
                          "wall_s": wall, "wall_s_compiled": again, "trajectories_per_s_compiled": args.memory / again,
                          "failed": p.failed}))
        return

    y0 = rj.sample_box(args.n, 1.5, seed=0)

    # (a) the package
    t0 = time.perf_counter()
    rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol)
    first_a = time.perf_counter() - t0
    pa, wall_a = best_of(args.repeat, lambda: rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol))
    compile_a = first_a - wall_a  # the first call compiles, then runs (an estimate)
    log(f"remus_jax on {len(jax.devices())} device(s): {args.n / wall_a:.0f} trajectories/s (first call {compile_a:.2f} s)")
    one = jax.devices()[:1]
    rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol, devices=one)
    p1, wall_a1 = best_of(args.repeat, lambda: rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol, devices=one))
    log(f"remus_jax on 1 device: {args.n / wall_a1:.0f} trajectories/s")
    rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol, linear_tail=False)
    pnt, wall_nt = best_of(args.repeat, lambda: rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol,
                                                                  linear_tail=False))
    log(f"remus_jax without linear tails on {len(jax.devices())} device(s): {args.n / wall_nt:.0f} trajectories/s")
    rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol, method="one_system")
    pos, wall_os = best_of(args.repeat, lambda: rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol,
                                                                  method="one_system"))
    log(f"remus_jax method=one_system on {len(jax.devices())} device(s): {args.n / wall_os:.0f} trajectories/s")
    rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol, dtype="float32")
    p32, wall_32 = best_of(args.repeat, lambda: rj.phase_portrait(v, T, y0, t1=args.t1, rtol=rtol, atol=atol,
                                                                  dtype="float32"))
    log(f"remus_jax float32 on {len(jax.devices())} device(s): {args.n / wall_32:.0f} trajectories/s, "
        f"max |final - float64 final| {np.max(np.abs(p32.final - pa.final)):.1e}")

    # (c) plain vmap over diffeqsolve
    term = diffrax.ODETerm(lambda t, y, a: rj.relative_rates(y, v, T))

    @jax.jit
    def naive(y0):
        return jax.vmap(lambda y: diffrax.diffeqsolve(
            term, diffrax.Tsit5(), 0.0, args.t1, None, y,
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol), max_steps=100_000,
        ).ys[-1])(y0)

    t0 = time.perf_counter()
    jax.block_until_ready(naive(jnp.asarray(y0)))
    compile_c = time.perf_counter() - t0
    yc, wall_c = timed(naive, jnp.asarray(y0))
    log(f"plain vmap: {args.n / wall_c:.0f} trajectories/s")

    # A tight reference for every state (Dopri8, rtol 1e-12, atol 1e-14, vmapped): the
    # error of each method over the whole batch, not only the scipy subset.
    @jax.jit
    def tight(y0):
        return jax.vmap(lambda y: diffrax.diffeqsolve(
            term, diffrax.Dopri8(), 0.0, args.t1, None, y,
            stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-14), max_steps=100_000,
        ).ys[-1])(y0)

    yt = np.asarray(tight(jnp.asarray(y0)))
    err_all = {name: float(np.max(np.abs(np.asarray(f) - yt))) for name, f in [
        ("remus_jax", pa.final), ("remus_jax_no_tail", pnt.final), ("remus_jax_float32", p32.final),
        ("jax_vmap_naive", yc)]}
    log("max |final - tight reference| over all states: " + ", ".join(f"{k} {e:.1e}" for k, e in err_all.items()))

    # (d) one system, structure of arrays, max-norm step control
    c = rj.reduced_coefficients(v)

    def soa(t, y, a):
        nu = jnp.stack(y, axis=-1)
        d = rj.eq11(nu, c, T)
        return (d[:, 0], d[:, 1], d[:, 2])

    @jax.jit
    def one_system(y0):
        return diffrax.diffeqsolve(
            diffrax.ODETerm(soa), diffrax.Tsit5(), 0.0, args.t1, None, tuple(y0.T),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol, norm=optx.max_norm), max_steps=1_000_000,
        ).ys

    yd, wall_d = timed(one_system, jnp.asarray(y0))
    yd = np.stack([np.asarray(x)[-1] for x in yd], axis=-1)
    log(f"one system: {args.n / wall_d:.0f} trajectories/s")

    # (b) scipy loop over a subset
    n_s = min(args.scipy_n, args.n)
    t0 = time.perf_counter()
    ys = []
    cf = {k: float(getattr(c, k)) for k in ("A", "D", "alpha", "inv_m11", "G", "H", "K", "M", "I", "J", "L", "N")}
    for y in y0[:n_s]:
        sol = scipy.integrate.solve_ivp(lambda t, x: _rates_np(x, cf, T), (0.0, args.t1), y,
                                        method="RK45", rtol=rtol, atol=atol)
        ys.append(sol.y[:, -1])
    wall_b = (time.perf_counter() - t0) * args.n / n_s
    log(f"scipy loop: {args.n / wall_b:.0f} trajectories/s (extrapolated from {n_s})")
    # A tight reference on the same subset (DOP853, rtol 1e-13): the error of each method.
    ref = np.array([scipy.integrate.solve_ivp(lambda t, x: _rates_np(x, cf, T), (0.0, args.t1), y,
                                              method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1] for y in y0[:n_s]])
    err = {name: float(np.max(np.abs(np.asarray(f)[:n_s] - ref))) for name, f in [
        ("remus_jax", pa.final), ("remus_jax_no_tail", pnt.final), ("remus_jax_float32", p32.final),
        ("jax_vmap_naive", yc), ("scipy_loop", np.array(ys))]}
    log("max |final - reference| on the scipy subset: " + ", ".join(f"{k} {e:.1e}" for k, e in err.items()))

    out = {
        "n": args.n, "t1": args.t1, "rtol": rtol, "atol": atol,
        "trajectories_per_s": {
            "remus_jax": args.n / wall_a, "remus_jax_1_device": args.n / wall_a1,
            "remus_jax_no_tail": args.n / wall_nt,
            "remus_jax_one_system": args.n / wall_os, "remus_jax_float32": args.n / wall_32,
            "scipy_loop": args.n / wall_b,
            "jax_vmap_naive": args.n / wall_c, "one_system_max_norm": args.n / wall_d,
        },
        "compile_s": compile_a, "compile_naive_s": compile_c,
        "max_abs_diff": float(np.max(np.abs(pa.final - np.asarray(yc)))),
        "max_abs_diff_one_system": float(np.max(np.abs(pa.final - yd))),
        "max_abs_diff_scipy": float(np.max(np.abs(pa.final[:n_s] - np.array(ys)))),
        "failed": pa.failed, "devices": len(jax.devices()),
        "max_abs_diff_1_device": float(np.max(np.abs(pa.final - p1.final))),
        "max_abs_diff_lanes_vs_one_system": float(np.max(np.abs(pa.final - pos.final))),
        "max_abs_diff_float32_vs_float64": float(np.max(np.abs(pa.final - p32.final))),
        "float32_same_fates": bool(np.array_equal(pa.fate, p32.fate)),
        "max_abs_err_vs_reference": err, "reference": f"scipy DOP853 rtol 1e-13 on the first {n_s} states",
        "max_abs_err_vs_tight": err_all, "tight": "diffrax Dopri8 rtol 1e-12, atol 1e-14, every state",
        "settling_s": pa.settling,
        "basin_fractions": pa.basin_fractions,
    }
    print(json.dumps(out))


def _rates_np(x, c, T):
    # The scipy loop evaluates Eq. 11 in plain Python floats with the package's Eq. 12
    # coefficients (the fairest fast right-hand side for solve_ivp).
    u, v, r = x
    return np.array([
        c["A"] * v * r + c["D"] * r * r + c["alpha"] * u * abs(u) + T * c["inv_m11"],
        c["G"] * u * v + c["H"] * u * r + c["K"] * v * abs(v) + c["M"] * r * abs(r),
        c["I"] * u * v + c["J"] * u * r + c["L"] * v * abs(v) + c["N"] * r * abs(r),
    ])


if __name__ == "__main__":
    main()
