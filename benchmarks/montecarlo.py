"""Benchmark: a Monte Carlo of 10^5 samples over a 300 s horizon, and its device scaling.

    python benchmarks/montecarlo.py [--samples 100000] [--horizon 300] [--devices 1 2] [--scipy-n 20] [--json]

For each device count (a fresh process each: the CPU device count is fixed when JAX
starts) `remus_jax.run_montecarlo` runs the nominal CFD vehicle in Rayleigh(0.5 m/s)
currents of uniform direction with the default disturbance (rtol 1e-8, atol 1e-10,
groups of 2048, chunks of 8192), after one chunk to compile. Then a loop of
scipy.integrate.solve_ivp (RK45, same tolerances) on the reference model of the tests
integrates the first `--scipy-n` samples, extrapolated, and its final positions are
compared with remus_jax's. Prints one JSON line with samples per second.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def worker(args) -> dict:
    import jax

    jax.config.update("jax_num_cpu_devices", args.worker)
    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import remus_jax as rj

    v = rj.preset("cfd")
    T = float(rj.thrust_for_speed(v, 1.5))
    kw = dict(horizon=args.horizon, group=2048, chunk=8192, seed=0)
    t0 = time.perf_counter()
    rj.run_montecarlo(v, T, 8192, **dict(kw, seed=99))  # compile (and warm) on one chunk
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = rj.run_montecarlo(v, T, args.samples, **kw)
    wall = time.perf_counter() - t0
    n = args.scipy_n
    return {"devices": len(jax.devices()), "samples": args.samples, "wall_s": wall, "samples_per_s": args.samples / wall,
            "first_call_s": compile_s, "failed": int(np.sum(r.status != 0)),
            "head": {"final_x": r.final_x[:n].tolist(), "final_y": r.final_y[:n].tolist(),
                     "disturbance": r.disturbance[:n].tolist(), "current_speed": r.current_speed[:n].tolist(),
                     "current_direction": r.current_direction[:n].tolist()}}


def scipy_loop(head, horizon, n):
    import math

    import numpy as np
    import scipy.integrate

    sys.path.insert(0, str(HERE.parent / "tests"))
    import reference

    p = reference.totals("cfd")
    T = 3.91 * 1.5**2
    finals = []
    t0 = time.perf_counter()
    for i in range(n):
        dv, dr, dpsi = head["disturbance"][i]
        s, d = head["current_speed"][i], head["current_direction"][i]
        sol = scipy.integrate.solve_ivp(lambda t, y: reference.full_rates(y, p, T, s, d), (0.0, horizon),
                                        [1.5, dv, dr, 0.0, 0.0, dpsi], method="RK45", rtol=1e-8, atol=1e-10)
        finals.append(sol.y[3:5, -1])
    wall = time.perf_counter() - t0
    finals = np.array(finals)
    diff = np.max(np.abs(finals - np.array([head["final_x"][:n], head["final_y"][:n]]).T))
    return {"samples": n, "wall_s": wall, "samples_per_s": n / wall, "max_abs_diff_m": float(diff),
            "note": "" if math.isfinite(diff) else "non-finite"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--horizon", type=float, default=300.0)
    ap.add_argument("--devices", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--scipy-n", type=int, default=20)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--worker", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args)))
        return
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    runs = {}
    for k in args.devices:
        log(f"remus_jax on {k} CPU device(s): {args.samples} samples over {args.horizon:g} s ...")
        p = subprocess.run([sys.executable, __file__, "--worker", str(k), "--samples", str(args.samples),
                            "--horizon", str(args.horizon), "--scipy-n", str(args.scipy_n)],
                           capture_output=True, text=True, env=dict(os.environ))
        if p.returncode:
            raise SystemExit(p.stderr[-3000:])
        runs[k] = json.loads(p.stdout.strip().splitlines()[-1])
        log(f"  {runs[k]['wall_s']:.1f} s, {runs[k]['samples_per_s']:.0f} samples/s (first call {runs[k]['first_call_s']:.1f} s)")
    head = runs[args.devices[0]]["head"]
    log(f"scipy solve_ivp loop over {args.scipy_n} samples ...")
    sp = scipy_loop(head, args.horizon, args.scipy_n)
    log(f"  {sp['samples_per_s']:.1f} samples/s; max |final position difference| {sp['max_abs_diff_m']:.2e} m")
    base = runs[args.devices[0]]["samples_per_s"]
    out = {
        "samples": args.samples, "horizon": args.horizon,
        "samples_per_s": {f"remus_jax_{k}_devices": runs[k]["samples_per_s"] for k in args.devices} | {"scipy_loop": sp["samples_per_s"]},
        "wall_s": {f"remus_jax_{k}_devices": runs[k]["wall_s"] for k in args.devices},
        "first_call_s": {f"remus_jax_{k}_devices": runs[k]["first_call_s"] for k in args.devices},
        "scaling": {f"{k}_devices": runs[k]["samples_per_s"] / base for k in args.devices},
        "failed": {f"remus_jax_{k}_devices": runs[k]["failed"] for k in args.devices},
        "identical_across_devices": all(runs[k]["head"] == head for k in args.devices),
        "max_abs_diff_vs_scipy_m": sp["max_abs_diff_m"], "cpu_count": os.cpu_count(),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
