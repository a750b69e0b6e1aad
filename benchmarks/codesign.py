"""Benchmark: one co-design gradient over sampled currents (the goal: 1,024 in under 10 s on 2 cores).

    python benchmarks/codesign.py [--n 1024] [--t1 60] [--repeat 3]

The gradient of the expected closed-loop cost `rj.closed_loop_cost` (integral line of
sight on the CFD vehicle, Rayleigh(0.3 m/s) currents of any direction with the Monte
Carlo's initial disturbances, `--t1` s, weight 100 m^2/rad^2) with respect to all seven
co-design parameters (rudder area and arm scales, kp, ki, kd, lookahead, LOS integral
gain), through diffrax's checkpointed adjoint: `jax.jit(jax.value_and_grad(...))`, the
first call (compilation and a run) and then `--repeat` calls, all kept; the cost alone
(`jax.jit` of the forward pass) is timed the same way for the ratio. The machine's load
average before and after is recorded: on a shared machine the timings are only as good
as it was quiet.

Writes docs/benchmarks/codesign.json (`--out DIR`), with `--json` also prints it.
`python benchmarks/render.py` puts it in the docs.
"""

from __future__ import annotations

import argparse
import os
import sys

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import remus_jax as rj  # noqa: E402
from _common import add_output_args, emit, payload, repeat_timing  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1024, help="sampled currents")
    ap.add_argument("--t1", type=float, default=60.0, help="horizon (s)")
    ap.add_argument("--repeat", type=int, default=3, help="timed calls after the first")
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    load_before = os.getloadavg()

    v = rj.preset("cfd")
    T = rj.thrust_for_speed(v, 1.5)
    currents = rj.sample_currents(0, args.n, rj.Rayleigh(0.3), rj.Uniform(0, 360))
    disturbances = rj.sample_disturbances(0, args.n, 1.5)
    los = rj.LineOfSight(ki=0.3)
    params = {k: jax.numpy.asarray(x) for k, x in rj.codesign_parameters(v, los).items()}
    method = rj.Vmap(rtol=1e-6, atol=1e-8, max_steps=4096)  # closed_loop_cost's default, stated

    def cost(p):
        return rj.closed_loop_cost(p, v, T, los, currents, t1=args.t1, weight=100.0, disturbances=disturbances,
                                   method=method)

    value_and_grad = jax.jit(jax.value_and_grad(lambda p: cost(p).cost))
    forward = jax.jit(lambda p: cost(p).cost)
    timings = {}
    (J, g), timings["value_and_grad"] = repeat_timing(lambda: value_and_grad(params), args.repeat, items=args.n)
    t = timings["value_and_grad"]
    log(f"value and gradient over {args.n} currents: median {t['median_s']:.2f} s after a "
        f"{t['first_call_s']:.1f} s first call")
    _, timings["cost_only"] = repeat_timing(lambda: forward(params), args.repeat, items=args.n)
    log(f"cost alone: median {timings['cost_only']['median_s']:.2f} s")
    failed = int(cost(params).failed)
    load_after = os.getloadavg()
    results = {
        "goal_s": 10.0,
        "meets_goal": bool(t["median_s"] < 10.0),
        "gradient_over_cost_time": t["median_s"] / timings["cost_only"]["median_s"],
        "cost": float(J),
        "gradient": {k: float(x) for k, x in g.items()},
        "failed_samples": failed,
        "load_average_before": list(load_before),
        "load_average_after": list(load_after),
    }
    log(f"load average (1, 5, 15 min) before {load_before}, after {load_after}")
    sizes = {"n": args.n, "t1": args.t1, "parameters": len(params), "repeat": args.repeat, "rtol": method.rtol,
             "atol": method.atol, "devices": 1}
    doc = payload("codesign", sizes=sizes, timings=timings, results=results)
    emit("codesign", doc, args, log)
    return 0 if np.isfinite(float(J)) else 1


if __name__ == "__main__":
    sys.exit(main())
