"""Benchmark: a Monte Carlo under control of 10^5 samples over a 300 s horizon, and its
device scaling.

    python benchmarks/montecarlo_control.py [--samples 100000] [--horizon 300] [--devices 1 2] [--scipy-n 5] [--repeat 2]

For each device count (a fresh process each: the CPU device count is fixed when JAX
starts) `remus_jax.run_montecarlo(..., controller=...)` runs the nominal CFD vehicle
under `remus-jax montecarlo --autopilot los`'s defaults (integral line of sight, sigma
0.4 m/s, lookahead 6 m, with the PID heading autopilot kp 2, ki 0.2 /s, kd 1.5 s) in
Rayleigh(0.5 m/s) currents of uniform direction with the default disturbance (Lanes,
rtol 1e-8, atol 1e-10, groups of `--group`, chunks of `--chunk`), after one chunk to
compile, `--repeat` times, every wall time kept. Then scipy.integrate.solve_ivp (DOP853,
rtol 1e-11) integrates the first `--scipy-n` samples' closed loop, written again on the
tests' reference model (tests/test_montecarlo_control.py), in one process, `--repeat`
times, and its final positions are compared with remus_jax's.

Writes docs/benchmarks/montecarlo_control.json (`--out DIR`), with `--json` also prints
it. `python benchmarks/render.py` puts it in the docs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from _common import (add_output_args, device_ratios, emit, metadata, payload, run_device_workers, summarise,
                     time_montecarlo)

HERE = Path(__file__).resolve().parent
# The run's settings, in one place (remus_jax.run_montecarlo's keywords; the controller
# is the CLI's default for --autopilot los).
SETTINGS = {"speed": "rayleigh:0.5", "direction": "uniform:0,360", "rtol": 1e-8, "atol": 1e-10,
            "controller": "LineOfSight(ki=0.4) with HeadingAutopilot()"}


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
              chunk=args.chunk, controller=rj.LineOfSight(ki=0.4),
              method=rj.Lanes(rtol=SETTINGS["rtol"], atol=SETTINGS["atol"], max_steps=100_000))
    r, timing = time_montecarlo(lambda n, seed: rj.run_montecarlo(v, T, n, **kw, seed=seed), args.samples,
                                args.chunk, args.repeat, len(jax.devices()))
    s = r.summary()
    n = args.scipy_n
    ok = r.status == 0
    # The current across the track: no controller holds a track across a current as fast
    # as the vehicle (1.5 m/s), so the corridor's verdict is also given below 0.9 U0.
    across = np.abs(r.current_speed * np.sin(r.current_direction))
    outside = ok & ~r.in_corridor
    holdable = ok & (across < 0.9 * 1.5)
    return {"device_info": device_info(), "timing": timing, "failed": s["failed"], "thrust": T,
            "group": r.config["group"],
            "control": {"corridor_half_width": s["corridor_half_width"],
                        "corridor_fraction": s["corridor_fraction"]["mean"],
                        "cross_track_max_largest_m": s["cross_track_max"]["max"],
                        "cross_track_max_q95_m": s["cross_track_max"]["quantiles"]["0.95"],
                        "cross_track_rms_mean_m": s["cross_track_rms"]["mean"],
                        "rudder_rms_deg_mean": s["rudder_rms_deg"]["mean"],
                        "saturation_time_fraction_mean": s["saturation_time_fraction"]["mean"],
                        "outside_corridor": int(np.sum(outside)),
                        "outside_corridor_least_cross_current_m_s": float(np.min(across[outside]))
                        if np.any(outside) else None,
                        "cross_current_below_0_9_U0_fraction": float(np.mean(holdable[ok])),
                        "cross_current_below_0_9_U0_cross_track_max_largest_m": float(np.max(r.cross_track[holdable])),
                        "fastest_current_m_s": float(np.max(r.current_speed))},
            "head": {"final_x": r.final_x[:n].tolist(), "final_y": r.final_y[:n].tolist(),
                     "disturbance": r.disturbance[:n].tolist(), "current_speed": r.current_speed[:n].tolist(),
                     "current_direction": r.current_direction[:n].tolist()}}


def scipy_loop(head, horizon, n, repeat, thrust):
    import numpy as np

    import jax

    jax.config.update("jax_enable_x64", True)  # the test module builds an autopilot when imported
    sys.path.insert(0, str(HERE.parent / "tests"))
    from test_montecarlo_control import scipy_closed_loop

    limit, ts = math.radians(13.6), np.array([0.0, horizon])  # the CFD preset's rudder; no rate limit
    walls = []
    for _ in range(repeat):
        finals = []
        t0 = time.perf_counter()
        for i in range(n):
            dv, dr, dpsi = head["disturbance"][i]
            s, d = head["current_speed"][i], head["current_direction"][i]
            sol = scipy_closed_loop([1.5, dv, dr, 0.0, 0.0, dpsi], ts, lambda t, s=s, d=d: (s * math.cos(d),
                                                                                           s * math.sin(d)),
                                    thrust, limit=limit, rate=math.inf)
            finals.append(sol[-1, 3:5])
        walls.append(time.perf_counter() - t0)
    diff = np.max(np.abs(np.array(finals) - np.array([head["final_x"][:n], head["final_y"][:n]]).T))
    return summarise(walls, items=n, devices=1), float(diff)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--horizon", type=float, default=300.0)
    ap.add_argument("--devices", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--group", type=int, default=None,
                    help="samples integrated together (default: run_montecarlo's under control, 512)")
    ap.add_argument("--chunk", type=int, default=8192, help="samples per chunk (a multiple of --group)")
    ap.add_argument("--scipy-n", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=2, help="timed runs for each device count and of the scipy loop")
    add_output_args(ap)
    ap.add_argument("--worker", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args)))
        return
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    load = os.getloadavg()
    runs = run_device_workers(__file__, args.devices,
                              ["--samples", str(args.samples), "--horizon", str(args.horizon), "--scipy-n",
                               str(args.scipy_n), "--repeat", str(args.repeat), "--chunk", str(args.chunk)]
                              + ([] if args.group is None else ["--group", str(args.group)]), log,
                              f"{args.samples} samples over {args.horizon:g} s under control, {args.repeat} runs")
    first = runs[args.devices[0]]
    head = first["head"]
    log(f"scipy solve_ivp closed loop over {args.scipy_n} samples ...")
    sp, diff = scipy_loop(head, args.horizon, args.scipy_n, args.repeat, first["thrust"])
    log(f"  {sp['per_s']['median']:.2f} samples/s; max |final position difference| {diff:.2e} m")

    timings = {f"remus_jax_{k}_devices": runs[k]["timing"] for k in args.devices}
    timings["scipy_loop"] = sp
    ratios = device_ratios(runs, sp)
    info = runs[max(args.devices)]["device_info"]
    meta = metadata(devices=dict(info, counts_run=list(args.devices)))
    meta["load_average_at_start"] = [round(x, 2) for x in load]  # the machine is shared: its load then
    results = {
        "ratios": ratios,
        "failed": {f"remus_jax_{k}_devices": runs[k]["failed"] for k in args.devices},
        "identical_across_devices": all(runs[k]["head"] == head for k in args.devices),
        "max_abs_diff_vs_scipy_m": diff,
        "control": first["control"],
    }
    sizes = {"samples": args.samples, "horizon": args.horizon, "devices": list(args.devices),
             "group": first["group"],
             "chunk": args.chunk, "scipy_n": args.scipy_n, "repeat": args.repeat} | SETTINGS
    emit("montecarlo_control", payload("montecarlo_control", sizes=sizes, timings=timings, results=results, meta=meta),
         args, log)


if __name__ == "__main__":
    main()
