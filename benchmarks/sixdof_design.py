"""Benchmark: a batch of stern-plane design problems (`remus_jax.sixdof.optimise_planes`,
docs/sixdof.md, "Stern-plane design") against a loop of scipy SLSQP over the same
problems.

    python benchmarks/sixdof_design.py [--n 10000] [--scipy-n 20] [--n-speeds 4] [--max-speed 2.0]
                                       [--repeat 3] [--seed 0]

The problems: the CFD preset's neutral 6-DOF vehicle (`preset("cfd", dof=6,
neutral=True)`), the least stern-plane change giving the heave-pitch block a largest
real part <= -margin at each of `--n-speeds` speeds from 0.5 to `--max-speed` m/s, the
margins a seeded uniform draw in [0.02, 0.08] 1/s (one per problem). (a) The package: one
call of `optimise_planes` on the batch of `--n` margins (sequential quadratic programming,
the max-margin solve where a design does not verify), on the default device; timed as a
first call (compilation and a run) and then `--repeat` calls, all kept. (b) The
reference: `tests/sixdof_reference.py` `minimal_plane_change` (scipy SLSQP, ftol 1e-12,
finite-difference gradients, numpy trims and eigenvalues) in one process over
`--scipy-n` of the problems spread over the batch; its time per problem times `--n` is
the loop's time for the batch (the JSON says so: `scipy_loop.scaled_from`). The designs
of those problems are compared (largest difference of the scales). Writes
docs/benchmarks/sixdof_design.json (`--out DIR`); with `--json` also prints it.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import remus_jax as rj  # noqa: E402
from remus_jax import sixdof as s6  # noqa: E402
from _common import add_output_args, emit, metadata, payload, repeat_timing, summarise  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import sixdof_reference as ref  # noqa: E402

MIN_SPEED = 0.5
MARGINS = (0.02, 0.08)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=10_000, help="design problems in the batch")
    ap.add_argument("--scipy-n", type=int, default=20, help="problems of the batch in the SLSQP loop")
    ap.add_argument("--n-speeds", type=int, default=4, help="speeds of the grid")
    ap.add_argument("--max-speed", type=float, default=2.0, help="the grid's highest speed (m/s)")
    ap.add_argument("--repeat", type=int, default=3, help="timed calls after the first")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--note", default="", help="a remark kept in the JSON (say, that the machine was shared)")
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = (lambda *a: print(*a, file=sys.stderr, flush=True)) if args.json else print
    load = os.getloadavg()
    n, m = args.n, min(args.scipy_n, args.n)
    margins = np.random.default_rng(args.seed).uniform(*MARGINS, n)
    vehicle = rj.preset("cfd", dof=6, neutral=True)
    grid = dict(max_speed=args.max_speed, min_speed=MIN_SPEED, n_speeds=args.n_speeds)

    log(f"optimise_planes: a batch of {n} problems")
    design, batch = repeat_timing(lambda: s6.optimise_planes(vehicle, margins, **grid), args.repeat, items=n)
    status = np.asarray(design.status)

    picks = np.unique(np.linspace(0, n - 1, m).round().astype(int))
    log(f"scipy SLSQP loop: {picks.size} problems")
    p = ref.params("cfd", neutral=True)
    t0 = time.perf_counter()
    refs = [ref.minimal_plane_change(p, float(margins[i]), args.max_speed, U_min=MIN_SPEED, n=args.n_speeds)
            for i in picks]
    wall = time.perf_counter() - t0
    per = wall / picks.size
    ours = np.stack([np.asarray(design.area_scale)[picks], np.asarray(design.arm_scale)[picks]], axis=1)
    theirs = np.array([[r["area"], r["arm"]] for r in refs])
    scipy_batch = per * n
    timings = {
        "optimise_planes": batch,
        "scipy_loop": summarise([wall], items=int(picks.size), devices=1) | {
            "time_per_problem_s": per, "batch_s": scipy_batch,
            "scaled_from": f"{picks.size} problems timed, their time times {n / picks.size:g} for the batch"},
    }
    results = {
        "speedup_vs_scipy_loop": scipy_batch / batch["median_s"],
        "speedup_first_call_vs_scipy_loop": scipy_batch / batch["first_call_s"],
        "status_counts": {rj.Status(int(s)).name: int(c) for s, c in zip(*np.unique(status, return_counts=True))},
        "sqp_iterations_max": int(np.max(design.iterations)),
        "sqp_iterations_median": float(np.median(design.iterations)),
        "max_scale_difference_vs_slsqp": float(np.max(np.abs(ours - theirs))),
        "slsqp_success": int(sum(r["success"] for r in refs)),
        "area_scale_range": [float(np.min(design.area_scale)), float(np.max(design.area_scale))],
        "arm_scale_range": [float(np.min(design.arm_scale)), float(np.max(design.arm_scale))],
    }
    meta = metadata()
    meta["load_average_at_start"] = [round(x, 2) for x in load]  # the machine is shared: its load then
    meta["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    if args.note:
        meta["note"] = args.note
    doc = payload("sixdof_design", sizes={"n": n, "scipy_n": int(picks.size), "n_speeds": args.n_speeds,
                                          "min_speed": MIN_SPEED, "max_speed": args.max_speed,
                                          "margins": list(MARGINS), "repeat": args.repeat, "seed": args.seed,
                                          "devices": 1}, timings=timings, results=results, meta=meta)
    log(f"batch {batch['median_s']:.3g} s (first call {batch['first_call_s']:.3g} s); SLSQP {per:.3g} s a problem; "
        f"{results['speedup_vs_scipy_loop']:.3g}x")
    emit("sixdof_design", doc, args, log)


if __name__ == "__main__":
    main()
