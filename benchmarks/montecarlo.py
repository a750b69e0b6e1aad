"""Benchmark: a Monte Carlo of 10^5 samples over a 300 s horizon, and its device scaling.

    python benchmarks/montecarlo.py [--samples 100000] [--horizon 300] [--devices 1 2] [--scipy-n 20] [--repeat 3]

For each device count (a fresh process each: the CPU device count is fixed when JAX
starts) `remus_jax.run_montecarlo` runs the nominal CFD vehicle in Rayleigh(0.5 m/s)
currents of uniform direction with the default disturbance (rtol 1e-8, atol 1e-10,
groups of `--group`, chunks of `--chunk`), after one chunk to compile, `--repeat` times,
every wall time kept. Then a loop of scipy.integrate.solve_ivp (RK45, same tolerances)
on the reference model of the tests integrates the first `--scipy-n` samples, in one
process, `--repeat` times, and its final positions are compared with remus_jax's.

Writes docs/benchmarks/montecarlo.json (`--out DIR`), with `--json` also prints it.
`python benchmarks/render.py` puts it in the docs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from _common import (add_output_args, device_ratios, emit, metadata, payload, run_device_workers, summarise,
                     time_montecarlo)

HERE = Path(__file__).resolve().parent
# The run's settings, in one place (remus_jax.run_montecarlo's keywords).
SETTINGS = {"speed": "rayleigh:0.5", "direction": "uniform:0,360", "rtol": 1e-8, "atol": 1e-10}
# The integration method by name (remus_jax.tables.METHODS), at SETTINGS' tolerances.
METHOD = "lanes"


def worker(args) -> dict:
    import jax

    jax.config.update("jax_num_cpu_devices", args.worker)
    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import remus_jax as rj
    from _common import device_info
    from remus_jax.cli._distributions import parse_distribution  # SETTINGS keeps the text (the record's form)

    v = rj.preset("cfd")
    T = float(rj.thrust_for_speed(v, 1.5))
    kw = dict(speed=parse_distribution(SETTINGS["speed"], "speed"),
              direction=parse_distribution(SETTINGS["direction"], "direction"), horizon=args.horizon, group=args.group,
              chunk=args.chunk, method=rj.tables.METHODS[args.method](rtol=SETTINGS["rtol"], atol=SETTINGS["atol"],
                                                               max_steps=100_000))
    r, timing = time_montecarlo(lambda n, seed: rj.run_montecarlo(v, T, n, **kw, seed=seed), args.samples,
                                args.chunk, args.repeat, len(jax.devices()))
    n = args.scipy_n
    return {"device_info": device_info(), "timing": timing, "failed": int(np.sum(r.status != 0)),
            "head": {"final_x": r.final_x[:n].tolist(), "final_y": r.final_y[:n].tolist(),
                     "disturbance": r.disturbance[:n].tolist(), "current_speed": r.current_speed[:n].tolist(),
                     "current_direction": r.current_direction[:n].tolist()}}


def scipy_loop(head, horizon, n, repeat):
    import numpy as np
    import scipy.integrate

    sys.path.insert(0, str(HERE.parent / "tests"))
    import reference

    p = reference.totals("cfd")
    T = 3.91 * 1.5**2
    walls = []
    for _ in range(repeat):
        finals = []
        t0 = time.perf_counter()
        for i in range(n):
            dv, dr, dpsi = head["disturbance"][i]
            s, d = head["current_speed"][i], head["current_direction"][i]
            sol = scipy.integrate.solve_ivp(lambda t, y: reference.full_rates(y, p, T, s, d), (0.0, horizon),
                                            [1.5, dv, dr, 0.0, 0.0, dpsi], method="RK45",
                                            rtol=SETTINGS["rtol"], atol=SETTINGS["atol"])
            finals.append(sol.y[3:5, -1])
        walls.append(time.perf_counter() - t0)
    diff = np.max(np.abs(np.array(finals) - np.array([head["final_x"][:n], head["final_y"][:n]]).T))
    return summarise(walls, items=n, devices=1), float(diff)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--horizon", type=float, default=300.0)
    ap.add_argument("--devices", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--group", type=int, default=2048, help="samples integrated as one system")
    ap.add_argument("--chunk", type=int, default=8192, help="samples per chunk (a multiple of --group)")
    ap.add_argument("--scipy-n", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3, help="timed runs for each device count and of the scipy loop")
    ap.add_argument("--method", choices=("lanes", "one_system"), default=METHOD,
                    help="remus_jax's integration method (lanes: per-sample steps and closed-form tails)")
    add_output_args(ap)
    ap.add_argument("--worker", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args)))
        return
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    runs = run_device_workers(__file__, args.devices,
                              ["--samples", str(args.samples), "--horizon", str(args.horizon), "--scipy-n",
                               str(args.scipy_n), "--repeat", str(args.repeat), "--group", str(args.group), "--chunk",
                               str(args.chunk), "--method", args.method], log,
                              f"{args.samples} samples over {args.horizon:g} s, {args.repeat} runs")
    head = runs[args.devices[0]]["head"]
    log(f"scipy solve_ivp loop over {args.scipy_n} samples ...")
    sp, diff = scipy_loop(head, args.horizon, args.scipy_n, args.repeat)
    log(f"  {sp['per_s']['median']:.1f} samples/s; max |final position difference| {diff:.2e} m")

    timings = {f"remus_jax_{k}_devices": runs[k]["timing"] for k in args.devices}
    timings["scipy_loop"] = sp
    ratios = device_ratios(runs, sp)
    info = runs[max(args.devices)]["device_info"]
    meta = metadata(devices=dict(info, counts_run=list(args.devices)))
    results = {
        "ratios": ratios,
        "failed": {f"remus_jax_{k}_devices": runs[k]["failed"] for k in args.devices},
        "identical_across_devices": all(runs[k]["head"] == head for k in args.devices),
        "max_abs_diff_vs_scipy_m": diff,
    }
    sizes = {"samples": args.samples, "horizon": args.horizon, "devices": list(args.devices), "group": args.group,
             "chunk": args.chunk, "scipy_n": args.scipy_n, "repeat": args.repeat, "method": args.method} | SETTINGS
    emit("montecarlo", payload("montecarlo", sizes=sizes, timings=timings, results=results, meta=meta), args, log)


if __name__ == "__main__":
    main()
