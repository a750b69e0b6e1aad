"""Benchmark: a Monte Carlo under control in a gridded tidal field against the same run in
a uniform current (issue 24's goal: at most 2 times the time), in one process.

    python benchmarks/montecarlo_current.py [--samples 100000] [--horizon 300] [--devices 1] [--repeat 1]

Both runs are `remus_jax.run_montecarlo(..., controller=...)` of the nominal CFD vehicle at
1.5 m/s under `remus-jax montecarlo --autopilot los`'s defaults (integral line of sight,
sigma 0.4 m/s, with the PID heading autopilot), the default disturbance, Lanes (rtol
1e-8, atol 1e-10), groups of 512 and chunks of 8192:

- **uniform**: a steady uniform current of 0.3 m/s (the tide's semi-major axis) towards a
  direction uniform on [0, 360) degrees;
- **field**: the example tide of `remus-jax current-example --kind tidal` (an M2 ellipse
  of 0.3 m/s by 0.075 m/s on an 11 x 11 x 51 grid over 4 km and 12.5 h), read back as a
  `GriddedCurrent` (multilinear in time and space, with its Eq. 2 terms), each sample
  at its own time offset (its tidal phase) uniform on [0, 45000 s - horizon] (the
  file's 12.5 h less the horizon: one M2 period, 12.42 h, and a little).

Each is run once on one chunk (compilation), then `--repeat` times alternately, every
wall time (and the process's CPU time) kept; the ratio is of the medians. Writes docs/benchmarks/montecarlo_current.json
(`--out DIR`), with `--json` also prints it. `python benchmarks/render.py` puts it in the
docs.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from _common import add_output_args, device_info, emit, metadata, payload, summarise

SETTINGS = {"uniform": "fixed:0.3 towards uniform:0,360", "field": "remus-jax current-example --kind tidal",
            "time_offset": "uniform:0,45000-horizon s", "rtol": 1e-8, "atol": 1e-10,
            "controller": "LineOfSight(ki=0.4) with HeadingAutopilot()"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--horizon", type=float, default=300.0)
    ap.add_argument("--devices", type=int, default=1, help="CPU devices (the run's chunks are split across them)")
    ap.add_argument("--chunk", type=int, default=8192)
    ap.add_argument("--repeat", type=int, default=1)
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    load = os.getloadavg()

    import jax

    jax.config.update("jax_num_cpu_devices", args.devices)
    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import remus_jax as rj
    from remus_jax import currents

    v = rj.preset("cfd")
    T = float(rj.thrust_for_speed(v, 1.5))
    field = currents.GriddedCurrent.from_dataset(currents.example_dataset("tidal"))
    # each sample's phase: its run within the file's 12.5 h (0 to 45000 s), so none leaves it
    latest = float(field.time[-1]) - args.horizon
    common = dict(horizon=args.horizon, chunk=args.chunk, controller=rj.LineOfSight(ki=0.4),
                  method=rj.Lanes(rtol=SETTINGS["rtol"], atol=SETTINGS["atol"], max_steps=100_000))
    runs = {
        "uniform": lambda n, seed: rj.run_montecarlo(v, T, n, speed=0.3, direction=rj.Uniform(0.0, 360.0), seed=seed,
                                                     **common),
        "field": lambda n, seed: rj.run_montecarlo(v, T, n, speed=0.0, current_field=field, seed=seed,
                                                   field_variation={"time_offset": rj.Uniform(0.0, latest)}, **common),
    }
    first, walls, cpus, last = {}, {k: [] for k in runs}, {k: [] for k in runs}, {}
    for name, run in runs.items():
        log(f"{name}: compiling on one chunk ...")
        t0 = time.perf_counter()
        run(min(args.samples, args.chunk), 99)
        first[name] = time.perf_counter() - t0
    for i in range(args.repeat):
        for name, run in runs.items():
            t0, c0 = time.perf_counter(), time.process_time()
            last[name] = run(args.samples, 0)
            walls[name].append(time.perf_counter() - t0)
            cpus[name].append(time.process_time() - c0)  # this process's CPU time: less moved by other jobs
            log(f"{name}: run {i + 1}: {walls[name][-1]:.1f} s")
    timings = {name: summarise(walls[name], items=args.samples, devices=args.devices, first_call_s=first[name])
               for name in runs}
    for name in runs:
        timings[name]["cpu_s"] = cpus[name]
    ratio = timings["field"]["median_s"] / timings["uniform"]["median_s"]
    cpu_ratio = float(np.median(cpus["field"]) / np.median(cpus["uniform"]))
    log(f"field / uniform: {ratio:.2f} (goal <= 2); in CPU time {cpu_ratio:.2f}")
    results = {
        "field_over_uniform": ratio,
        "field_over_uniform_cpu": cpu_ratio,
        "goal_at_most": 2.0,
        "failed": {name: int(np.sum(r.status != 0)) for name, r in last.items()},
        "status_counts": {name: r.summary()["status_counts"] for name, r in last.items()},
        "cross_track_rms_mean_m": {name: r.summary()["cross_track_rms"]["mean"] for name, r in last.items()},
    }
    meta = metadata(devices=device_info())
    meta["load_average_at_start"] = [round(x, 2) for x in load]  # the machine is shared: its load then
    meta["note"] = ("one process, the two runs alternated; the machine was shared with other jobs (its load above, "
                    "at the start and the end): the wall-time ratio moves with their load, the ratio of this "
                    "process's CPU times (field_over_uniform_cpu) less")
    meta["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    sizes = {"samples": args.samples, "horizon": args.horizon, "devices": args.devices, "chunk": args.chunk,
             "group": last["field"].config["group"], "repeat": args.repeat} | SETTINGS
    emit("montecarlo_current", payload("montecarlo_current", sizes=sizes, timings=timings, results=results, meta=meta),
         args, log)


if __name__ == "__main__":
    main()
