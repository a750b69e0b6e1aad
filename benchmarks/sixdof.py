"""Benchmark: a batch of 6-DOF turning circles (12 states, docs/sixdof.md) against a loop
of scipy over the same model, with the 3-DOF batch of the same size beside it.

    python benchmarks/sixdof.py [--devices D] [--n 10000] [--t1 10] [--rudder-deg 13.6] [--chunk 1024]
                                [--compare-n 1000] [--scipy-n 20] [--check-n 5] [--repeat 3] [--simulate6]

The batch: `--n` runs of the CFD preset's 6-DOF vehicle (`preset("cfd", dof=6)`, thrust
-X_uu U0^2 for 1.5 m/s) with the rudder held at `--rudder-deg` (its maximum deflection)
and the stern planes at 0, each from straight running at 1.5 m/s perturbed (a seeded
draw: u within 5 %, v, w within 0.05 m/s, p, q, r within 0.02 rad/s, roll and pitch
within 2 deg), integrated for `--t1` s: long enough for 180 deg of heading change (the
nominal run's time to 180 deg is measured by the tight scipy reference and recorded,
with the range of heading changes of the batch).

(a) The package's `Lanes` (rtol `--rtol`, atol rtol/100), the batch split across the
`--devices` CPU devices (default: one per core) as remus_jax splits its own batches
(`remus_jax._sharding.device_map`: equal chunks of at most `--chunk` runs, as many
a device, each device integrating its chunks one after another): each chunk through the lanes
loop of the `SixDofField` (`lanes_final`, which is what `Lanes.solve` runs, asked to
return its step counter too). (b) The 3-DOF batch of the same size (`preset("cfd")`,
the same starts' u, v, r, the same rudder and horizon) through `Lanes` split the same
way. The lane-steps (Tsit5 steps tried, accepted or rejected, summed over the runs)
over the median wall time and the device count give lane-steps per second per core
for both. (c) `Lanes`, `Vmap` and `OneSystem` (`method.solve`, same tolerances) side
by side on the batch's first `--compare-n` runs, on the same devices; with
`--simulate6` also the public `simulate6` (`Lanes`, chunks of `--chunk`) on the whole
batch, on one device and split across the devices (its `devices=`).
(d) A loop of `scipy.integrate.solve_ivp` (RK45, same tolerances) in one process over
`--scipy-n` runs spread over the first `--compare-n`, on the independent numpy model
of tests/sixdof_reference.py (its `rhs` as it is, `numpy.linalg.solve` of the mass
matrix at every call; its cost a call is recorded), timed `--scipy-repeat` times. The
final states of `--check-n` of those runs from every method are compared with a tight
scipy reference (DOP853, rtol = atol = 1e-12) on the same model, and the verdict
recorded (`AGREE_FACTOR`).

Every package timing is a first call (compilation and a run) and then `--repeat`
calls, all kept. The load average of the machine at the start is recorded. Progress
goes to stderr with `--json`. Writes docs/benchmarks/sixdof.json (`--out DIR`), with
`--json` also prints it. `python benchmarks/render.py` puts it in the docs.
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
DEVICES = int(sys.argv[sys.argv.index("--devices") + 1]) if "--devices" in sys.argv else os.cpu_count() or 1
jax.config.update("jax_num_cpu_devices", DEVICES)  # before JAX starts its backend

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import scipy.integrate  # noqa: E402

import remus_jax as rj  # noqa: E402
from remus_jax import sixdof as s6  # noqa: E402
from remus_jax._integrate._field import ModelField  # noqa: E402
from remus_jax._integrate._lanes import lanes_final  # noqa: E402
from remus_jax._model import compile_model  # noqa: E402
from remus_jax._sharding import device_map, gather, put  # noqa: E402
from _common import add_output_args, emit, metadata, payload, repeat_timing, summarise  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import sixdof_reference as ref  # noqa: E402

U0 = 1.5
#: The seeded perturbation of straight running: half-widths of the uniform draws of
#: (u / U0 - 1, v, w, p, q, r, phi, theta), SI units.
SPREAD = (0.05, 0.05, 0.05, 0.02, 0.02, 0.02, math.radians(2.0), math.radians(2.0))
#: A final state agrees with the tight reference when every component is within this
#: many times (atol + rtol |y|): the tolerances bound each step's local error, and the
#: global error over a few hundred steps is a modest multiple of it.
AGREE_FACTOR = 1000.0


def starts(n: int, seed: int = 0) -> np.ndarray:
    """(n, 12) perturbed straight-running states (the module docstring's draw)."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(-1.0, 1.0, (n, len(SPREAD))) * np.asarray(SPREAD)
    y0 = np.zeros((n, 12))
    y0[:, 0] = U0 * (1.0 + d[:, 0])
    y0[:, 1:6] = d[:, 1:6]
    y0[:, 9:11] = d[:, 6:8]
    return y0


def _solve_share(consts, item, *, method, t1):
    """One device's share of the batch: `method.solve` of the field in `consts`; for
    `Lanes`, its loop (`lanes_final`, what `Lanes.solve` calls) with the step counter
    returned too (`record=1`). **Returns:** (final, status, steps tried or -1)."""
    field, bound = consts
    if isinstance(method, rj.Lanes):
        out = lanes_final(field, item, 0.0, t1, None, bound, method.rtol, method.atol, method.max_steps, None, 1,
                          compaction=method.compaction)
        return out[0], out[1], out[4][1]
    sol = method.solve(field, item, 0.0, t1, None, bound=bound)
    return sol.final, sol.status, jnp.full(sol.status.shape, -1, jnp.int32)


def split_solver(method, field, y0, t1, bound, devices, chunk):
    """`run()` -> (final, status, steps) of the batch `y0` split across `devices` as
    remus_jax splits its batches: into equal chunks of at most `chunk` runs (padded with
    copies of the last state), as many a device, each device integrating its chunks one
    after another."""
    k = len(devices)
    n = y0.shape[0]
    items = -(-max(-(-n // chunk), 1) // k) * k
    size = -(-n // (8 * items)) * 8
    padded = np.concatenate([y0, np.repeat(y0[-1:], items * size - n, axis=0)]).reshape(items, size, y0.shape[1])
    solve, mesh = device_map(functools.partial(_solve_share, method=method, t1=float(t1)), tuple(devices))
    consts = put((field, jnp.asarray(bound)), mesh, split=False)
    batch = put(padded, mesh, split=True)

    def run():
        final, status, steps = gather(solve(consts, batch))
        return final.reshape(-1, y0.shape[1])[:n], status.reshape(-1)[:n], steps.reshape(-1)[:n]

    return run


def scipy_run(p, y0, t1, dr, method="RK45", rtol=1e-8, atol=1e-10):
    """One run of the reference model with scipy: (final state, rhs evaluations)."""
    s = scipy.integrate.solve_ivp(ref.rhs, (0.0, t1), y0, method=method, rtol=rtol, atol=atol, args=(p, dr, 0.0))
    if s.status != 0:
        raise RuntimeError(f"scipy failed: {s.message}")
    return s.y[:, -1], s.nfev


def time_to_half_turn(p, dr, t_max=120.0) -> float:
    """When the nominal run (straight at U0, no perturbation) has turned 180 deg, by the
    tight reference with a terminal event (s)."""
    y0 = np.zeros(12)
    y0[0] = U0
    ev = lambda t, y, *a: abs(y[11]) - math.pi  # noqa: E731
    ev.terminal = True
    s = scipy.integrate.solve_ivp(ref.rhs, (0.0, t_max), y0, method="DOP853", rtol=1e-12, atol=1e-12,
                                  args=(p, dr, 0.0), events=ev)
    return float(s.t_events[0][0]) if s.t_events[0].size else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--devices", type=int, default=DEVICES, help="CPU devices to split the batch across "
                    "(default: one per core)")
    ap.add_argument("--n", type=int, default=10_000, help="runs in the batch")
    ap.add_argument("--t1", type=float, default=10.0, help="horizon (s)")
    ap.add_argument("--rudder-deg", type=float, default=13.6, help="rudder angle (deg)")
    ap.add_argument("--chunk", type=int, default=1024,
                    help="most runs a chunk (the batch is split into equal chunks, as many a device)")
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--scipy-n", type=int, default=20, help="runs of the batch in the scipy loop")
    ap.add_argument("--scipy-repeat", type=int, default=1, help="timed passes of the scipy loop")
    ap.add_argument("--check-n", type=int, default=5, help="runs compared with the tight reference")
    ap.add_argument("--repeat", type=int, default=3, help="timed calls of each package method after its first")
    ap.add_argument("--compare-n", type=int, default=1000,
                    help="runs (the batch's first) timed with Lanes, Vmap and OneSystem side by side (0: none)")
    ap.add_argument("--simulate6", action="store_true",
                    help="also time the public simulate6 (Lanes, one device) on the whole batch")
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = (lambda *a: print(*a, file=sys.stderr, flush=True)) if args.json else print
    load = os.getloadavg()
    rtol, atol, k, n, t1 = args.rtol, args.rtol / 100, args.repeat, args.n, args.t1
    dr = math.radians(args.rudder_deg)
    devs = jax.devices()
    D = len(devs)
    log(f"{n:,} 6-DOF runs over {t1:g} s, rudder {args.rudder_deg:g} deg, on {D} CPU device(s); "
        f"load average {load[0]:.1f}")

    vehicle6 = rj.preset("cfd", dof=6)
    model6 = s6.compile_model6(vehicle6, speed=U0)
    vehicle3 = rj.preset("cfd")
    T = float(model6.thrust)
    model3 = compile_model(vehicle3, T)
    y0 = starts(n)
    y0_3 = y0[:, [0, 1, 5, 6, 7, 11]]  # (u, v, r, x, y, psi)
    bound = 100.0 * U0
    field6 = s6.SixDofField(model6, rj.CalmWater(), dr)
    field3 = ModelField(model3, rj.CalmWater(), dr)
    timings, finals, loads = {}, {}, {}

    def record(name, fn, devices, items=n):
        loads[name] = round(os.getloadavg()[0], 2)  # the machine is shared: its load as each timing starts
        out, timings[name] = repeat_timing(fn, k, items=items, devices=devices)
        t = timings[name]
        log(f"{name} on {devices} device(s): median {t['median_s']:.2f} s, {t['per_s']['median']:.0f} runs/s "
            f"[{t['per_s']['min']:.0f}-{t['per_s']['max']:.0f}], first call {t['first_call_s']:.1f} s")
        return out

    # (a) the 6-DOF batch through the package's Lanes, split across the devices
    lanes = rj.Lanes(rtol=rtol, atol=atol)
    split = functools.partial(split_solver, t1=t1, bound=bound, devices=devs, chunk=args.chunk)
    finals["lanes"] = record("sixdof_lanes", split(lanes, field6, y0), D)
    # (b) the 3-DOF batch, the same way
    final3, status3, steps3 = record("threedof_lanes", split(lanes, field3, y0_3), D)
    steps6 = int(np.sum(finals["lanes"][2], dtype=np.int64))
    steps3 = int(np.sum(steps3, dtype=np.int64))
    # Vmap and OneSystem beside Lanes on the first --compare-n runs, the same devices
    m = min(args.compare_n, n)
    compared = {}
    if m:
        sub = y0[:m]
        compared["lanes"] = split(lanes, field6, sub)
        compared["vmap"] = split(rj.Vmap(rtol=rtol, atol=atol), field6, sub)
        compared["one_system"] = split(rj.OneSystem(rtol=rtol, atol=atol), field6, sub)
        for key, run in compared.items():
            finals[f"{key}_{m}"] = record(f"sixdof_{key}_{m}", run, D, items=m)
    if args.simulate6:
        sim = record("sixdof_simulate6_1_device",
                     lambda: s6.simulate6(vehicle6, t1, y0, speed=U0, rudder=dr, method=lanes, chunk=args.chunk,
                                          devices=devs[:1]), 1)
        finals["simulate6"] = (sim.final, sim.status)
        sim = record("sixdof_simulate6",
                     lambda: s6.simulate6(vehicle6, t1, y0, speed=U0, rudder=dr, method=lanes, chunk=args.chunk,
                                          devices=devs), D)
        finals["simulate6_devices"] = (sim.final, sim.status)

    def per_core(name, steps):
        return steps / timings[name]["median_s"] / timings[name]["devices"]

    lane_rate = {"sixdof_lanes": per_core("sixdof_lanes", steps6), "threedof_lanes": per_core("threedof_lanes", steps3)}
    log(f"lane-steps/s per core: 6-DOF {lane_rate['sixdof_lanes']:.3g} ({steps6 / n:.0f} steps a run), "
        f"3-DOF {lane_rate['threedof_lanes']:.3g} ({steps3 / n:.0f} steps a run)")

    # (c) the scipy loop on the reference model, runs spread over the batch
    p = ref.params("cfd")
    # Spread over the runs every method integrated (the draws are independent, so the
    # first --compare-n are as varied as the whole batch).
    span = m or n
    picks = np.unique(np.linspace(0, span - 1, min(args.scipy_n, span)).round().astype(int))
    walls, nfev = [], 0
    loads["scipy_loop"] = round(os.getloadavg()[0], 2)
    for i in range(args.scipy_repeat):
        log(f"scipy loop, pass {i + 1} of {args.scipy_repeat}: {picks.size} runs ...")
        t0 = time.perf_counter()
        runs = [scipy_run(p, y0[j], t1, dr, rtol=rtol, atol=atol) for j in picks]
        walls.append(time.perf_counter() - t0)
    sc = np.array([r[0] for r in runs])
    nfev = int(sum(r[1] for r in runs))
    timings["scipy_loop"] = summarise(walls, items=picks.size, devices=1)
    t_rhs = time.perf_counter()
    for _ in range(1000):
        ref.rhs(0.0, y0[0], p, dr, 0.0)
    rhs_us = (time.perf_counter() - t_rhs) * 1e3
    log(f"scipy_loop: {timings['scipy_loop']['median_s'] / picks.size * 1e3:.0f} ms a run "
        f"({nfev / picks.size:.0f} rhs calls of {rhs_us:.0f} us)")

    # Agreement: the first --check-n of the scipy runs against the tight reference.
    check = picks[: args.check_n]
    tight = np.array([scipy_run(p, y0[j], t1, dr, method="DOP853", rtol=1e-12, atol=1e-12)[0] for j in check])
    scale = atol + rtol * np.abs(tight)

    def agreement(got):
        diff = np.abs(got - tight)
        return {"max_abs_err": float(np.max(diff)), "max_err_over_tolerance": float(np.max(diff / scale))}

    errors = {key: agreement(f[0][check]) for key, f in finals.items()}
    errors["scipy_loop"] = agreement(sc[: check.size])
    agree = all(e["max_err_over_tolerance"] <= AGREE_FACTOR for e in errors.values())
    log("largest error over (atol + rtol |y|) against the tight reference: "
        + ", ".join(f"{a} {e['max_err_over_tolerance']:.3g}" for a, e in errors.items())
        + f" -> {'agree' if agree else 'DISAGREE'} (within {AGREE_FACTOR:g})")

    def rate(name):
        return timings[name]["per_s"]["median"]

    ratios = {"sixdof_lanes_vs_scipy_loop": rate("sixdof_lanes") / rate("scipy_loop"),
              "sixdof_lanes_vs_threedof_lanes": rate("sixdof_lanes") / rate("threedof_lanes"),
              "sixdof_lane_steps_vs_threedof": lane_rate["sixdof_lanes"] / lane_rate["threedof_lanes"]}
    for key in compared:
        ratios[f"sixdof_{key}_{m}_vs_scipy_loop"] = rate(f"sixdof_{key}_{m}") / rate("scipy_loop")
        if key != "lanes":
            ratios[f"sixdof_lanes_{m}_vs_{key}_{m}"] = rate(f"sixdof_lanes_{m}") / rate(f"sixdof_{key}_{m}")
    if args.simulate6:
        ratios["sixdof_simulate6_1_device_vs_scipy_loop"] = rate("sixdof_simulate6_1_device") / rate("scipy_loop")
        ratios["sixdof_simulate6_vs_scipy_loop"] = rate("sixdof_simulate6") / rate("scipy_loop")
    log(", ".join(f"{a} {r:.3g}x" for a, r in ratios.items()))
    status6 = finals["lanes"][1]
    t_half = time_to_half_turn(p, dr)
    heading = np.abs(finals["lanes"][0][:, 11] - y0[:, 11])
    results = {
        "ratios": ratios,
        "lane_steps": {"sixdof": steps6, "threedof": steps3},
        "lane_steps_per_s_per_core": lane_rate,
        "agreement": {
            "reference": f"scipy DOP853 rtol = atol = 1e-12 on the model of tests/sixdof_reference.py, the first "
                         f"{check.size} runs of the scipy loop",
            "errors": errors, "factor": AGREE_FACTOR, "agree": bool(agree)},
        "scipy": {"rhs": "tests/sixdof_reference.py rhs (numpy, numpy.linalg.solve of the mass matrix each call)",
                  "method": "RK45", "rhs_calls_per_run": nfev / picks.size, "rhs_call_us": rhs_us,
                  "time_per_run_s": timings["scipy_loop"]["median_s"] / picks.size},
        "nominal_time_to_180_deg_s": t_half,
        "heading_change_deg_range": [float(np.degrees(heading.min())), float(np.degrees(heading.max()))],
        "status_counts": {rj.Status(int(s)).name: int(c) for s, c in zip(*np.unique(status6, return_counts=True))},
        "threedof_failed": int(np.sum(status3 != rj.Status.success)),
        "load_average_1_min_at_each_timing": loads,
    }
    meta = metadata()
    meta["load_average_at_start"] = [round(x, 2) for x in load]  # the machine is shared: its load then
    doc = payload("sixdof", sizes={"n": n, "t1": t1, "rudder_deg": args.rudder_deg, "rtol": rtol, "atol": atol,
                                   "chunk": args.chunk, "compare_n": m, "scipy_n": int(picks.size),
                                   "check_n": int(check.size),
                                   "scipy_repeat": args.scipy_repeat, "repeat": k,
                                   "devices": D}, timings=timings, results=results, meta=meta)
    emit("sixdof", doc, args, log)


if __name__ == "__main__":
    main()
